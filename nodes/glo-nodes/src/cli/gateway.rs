//! The command line of `gateway_node --uav N` (and `glo node gateway --uav N`): one UAV's
//! gateway flying a policy (see `crate::gateway`).

use std::ffi::OsString;
use std::process::ExitCode;
use std::sync::Arc;

use crate::companion::{Companion, CompanionConfig};
use crate::config::mavlink_url_for;
use crate::config::{NodeArgs, PolicyArg};
use crate::gateway::AutopilotLink;
use crate::{gateway, mavlink_link};
use anyhow::{bail, Result};
use clap::Parser;
use glo_model::policy::builtin_agent;
use glo_model::{AgentPolicy, Model};
use glo_policy::{BackendChoice, OnnxPolicy};
use glo_ros::dds;

/// The target of this node's own log lines: the binary's name, as when this code was its `main`
/// (so that `RUST_LOG=gateway_node=debug` still selects them).
const TARGET: &str = "gateway_node";

#[derive(Parser)]
#[command(
    name = "gateway_node",
    version,
    about = "GLo gateway node: UAV N's LoRa gateway. Builds its observation from what it \
             observes over DDS, runs its policy (an exported ONNX policy, keeping its recurrent \
             state if it has one, or a built-in one) and publishes /uavN/setpoint and \
             /uavN/lora_config",
    long_about = "GLo gateway node: UAV N's LoRa gateway.\n\n\
        Subscribes to /uavN/pose, /uavN/status, /uavN/associated_eds and the other UAVs' poses, \
        builds the observation with the model's builder (the same code as training), runs the \
        policy and publishes the move's end point on /uavN/setpoint (geometry_msgs/PoseStamped, \
        frame map, ENU) and the SF and TP for its EDs on /uavN/lora_config.\n\n\
        An exported policy must fit the scenario: its model card (PATH.json) is checked \
        (observation layout and version, U, action tables, the ONNX file's sha256) and the node \
        refuses to start on a mismatch. With PATH.onnx and no scenario file, the scenario starts \
        from the card's training scenario (as `glo episode` does)."
)]
pub(super) struct Cli {
    #[command(flatten)]
    node: NodeArgs,
    /// The UAV this gateway flies (0-based).
    #[arg(long, value_name = "N")]
    uav: usize,
    /// Policy: `heuristic`, `random`, or an exported policy PATH.onnx; default from the config
    /// file's [gateway] policy, else heuristic.
    #[arg(long, value_name = "random|heuristic|PATH.onnx")]
    policy: Option<PolicyArg>,
    /// ONNX backend: auto (ONNX Runtime when its library is found, else tract), ort, tract.
    #[arg(long)]
    onnx_backend: Option<BackendChoice>,
    /// Also stream the setpoints to this UAV's autopilot over MAVLink 2, as a companion
    /// computer: udpin:0.0.0.0:14540 (PX4 SITL instance N sends to 14540 + N), udpout:HOST:PORT,
    /// tcpout:127.0.0.1:5760 (ArduPilot SITL instance N serves 5760 + 10 N). Used as given; the
    /// config file's [gateway] mavlink is UAV 0's and is offset by N.
    #[arg(long, value_name = "URL")]
    mavlink: Option<String>,
    /// The autopilot's flight stack, for its mode handshake: px4 (OFFBOARD, arm) or ardupilot
    /// (GUIDED, arm, take-off to H).
    #[arg(long, value_name = "px4|ardupilot")]
    autopilot: Option<mavlink_link::Autopilot>,
    /// SET_POSITION_TARGET_LOCAL_NED stream rate, Hz (at least 2).
    #[arg(long, value_name = "HZ", default_value_t = 10.0)]
    mavlink_rate_hz: f64,
    /// The autopilot's local origin in the map frame, `X,Y,Z` metres (default: the UAV's start
    /// position on the ground, where a PX4 sets its origin).
    #[arg(long, value_name = "X,Y,Z", value_delimiter = ',', num_args = 3)]
    mavlink_origin: Option<Vec<f64>>,
    /// MAVLink 2 signing key file (64 hex digits, or a passphrase whose SHA-256 is the key):
    /// outgoing messages are signed, unsigned or wrongly signed incoming ones refused.
    #[arg(long, value_name = "FILE")]
    mavlink_signing_key: Option<std::path::PathBuf>,
    /// Where the UAV's own position in the observation comes from: dds (/uavN/pose) or mavlink
    /// (the autopilot's LOCAL_POSITION_NED, closing the loop through the flight stack).
    #[arg(long, value_name = "dds|mavlink", default_value = "dds")]
    pose_source: String,
    /// Command this UAV's PX4 over ROS 2 (uXRCE-DDS, px4_msgs of PX4 v1.16):
    /// OffboardControlMode (position) every 100 ms, TrajectorySetpoint (NED, yaw),
    /// VehicleCommand for OFFBOARD and arming (target system N + 1), and VehicleLocalPosition
    /// and VehicleStatus read back; with no position for 1 s the gateway holds.
    #[arg(long)]
    px4_dds: bool,
    /// --px4-dds: the PX4 client's namespace (default: PX4 SITL instance N's, none for N = 0
    /// and px4_N for N > 0).
    #[arg(long, value_name = "NS")]
    px4_namespace: Option<String>,
}

/// `gateway_node`'s `main` on `args` (the first is the program name): parses them, runs the
/// node and gives the binary's exit code (see the module documentation of `cli`).
pub fn main_from<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    super::exit_code(super::Node::Gateway.status_from(args))
}

/// The node's body, once its flags are parsed.
pub(super) fn run(cli: Cli) -> Result<()> {
    let r = cli.node.resolve()?;
    let policy = r.policy(cli.policy.as_ref())?;
    let model = Arc::new(Model::new(r.scenario.load_for(&policy)?)?);
    if cli.uav >= model.n_uavs() {
        bail!(
            "--uav {} is out of range: the scenario has {} UAVs (0..{})",
            cli.uav,
            model.n_uavs(),
            model.n_uavs()
        );
    }
    let mut onnx = None;
    let agent: Box<dyn AgentPolicy> = match &policy {
        PolicyArg::Builtin(kind) => builtin_agent(*kind, &model, 0, cli.uav),
        PolicyArg::Onnx(path) => {
            let (p, check) = OnnxPolicy::load(path, &model, r.onnx_backend(cli.onnx_backend)?)
                .map_err(|e| anyhow::anyhow!("refusing to start gateway {}: {e}", cli.uav))?;
            if !check.scenario_differences.is_empty() {
                tracing::warn!(
                    target: TARGET,
                    policy = %p.name(),
                    keys = ?check.scenario_differences,
                    "the policy was trained on a scenario that differs in these keys"
                );
            }
            tracing::info!(target: TARGET, policy = %p.name(), backend = p.backend_name(), "policy loaded");
            let a = Box::new(p.agent(cli.uav));
            onnx = Some(p);
            a
        }
    };
    let url = match (&cli.mavlink, &r.file.gateway.mavlink) {
        (Some(u), _) => Some(u.clone()),
        (None, Some(base)) => Some(mavlink_url_for(base, cli.uav)?),
        _ => None,
    };
    if !matches!(cli.pose_source.as_str(), "dds" | "mavlink") {
        bail!("--pose-source `{}`: use dds or mavlink", cli.pose_source);
    }
    if cli.pose_source == "mavlink" && url.is_none() {
        bail!("--pose-source mavlink needs --mavlink URL");
    }
    let link = match url {
        Some(url) => {
            let autopilot = match (cli.autopilot, &r.file.gateway.autopilot) {
                (Some(a), _) => a,
                (None, Some(s)) => s
                    .parse()
                    .map_err(|e: String| anyhow::anyhow!("config [gateway] autopilot: {e}"))?,
                (None, None) => mavlink_link::Autopilot::Px4,
            };
            let start = model.starts[cli.uav];
            let origin = match &cli.mavlink_origin {
                Some(o) => [o[0], o[1], o[2]],
                None => [start.x, start.y, 0.0],
            };
            let key_file = cli
                .mavlink_signing_key
                .clone()
                .or_else(|| r.file.suite.mavlink_signing_key.clone());
            let key = key_file
                .as_deref()
                .map(mavlink_link::read_signing_key)
                .transpose()?;
            let system_id = u8::try_from(cli.uav + 1)
                .map_err(|_| anyhow::anyhow!("UAV {}: MAVLink system ids stop at 255", cli.uav))?;
            tracing::info!(target: TARGET, uav = cli.uav, %url, ?autopilot, system_id, signed = key.is_some(), "MAVLink link");
            Some(AutopilotLink {
                companion: Companion::start(CompanionConfig {
                    url,
                    autopilot,
                    system_id,
                    rate_hz: cli.mavlink_rate_hz,
                    origin,
                    key,
                    takeoff_alt_m: model.scenario.uav.altitude_m,
                })?,
                pose_from_autopilot: cli.pose_source == "mavlink",
            })
        }
        None => None,
    };
    let px4 =
        (cli.px4_dds || r.file.gateway.px4_dds.unwrap_or(false)).then(|| gateway::Px4Options {
            namespace: cli
                .px4_namespace
                .clone()
                .unwrap_or_else(|| glo_msgs::px4_msgs::sitl_namespace(cli.uav as u32)),
        });
    let topics = r.topics(model.steps())?;
    dds::run_node(
        r.domain_id,
        r.loopback,
        &topics.uav_namespace(cli.uav),
        "gateway",
        async |node| gateway::run(model, &topics, node, cli.uav, agent, link, px4, r.mission).await,
    )?;
    if let Some(p) = onnx {
        if p.failures() > 0 {
            bail!(
                "the policy failed at {} steps (logged above; the UAV hovered there)",
                p.failures()
            );
        }
    }
    Ok(())
}
