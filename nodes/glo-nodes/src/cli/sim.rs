//! The command line of `sim_node` (and `glo node sim`): the ground truth of a GLo mission (see
//! `crate::sim`).

use std::ffi::OsString;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use crate::config::NodeArgs;
use crate::sim::{self, SimOptions, VehicleSource};
use anyhow::{bail, Context, Result};
use clap::Parser;
use glo_model::Model;
use glo_ros::dds;

#[derive(Parser)]
#[command(
    name = "sim_node",
    version,
    about = "GLo sim node: owns the ground truth of a mission (ED layout, UAV kinematics, \
             channel, metrics) and publishes it over DDS as ROS 2 topics",
    long_about = "GLo sim node: owns the ground truth of a mission.\n\n\
        Publishes /eds once, and every step /clock, /uavN/pose, /uavN/status and /gains; flies \
        each UAV towards its /uavN/setpoint under the model's constraints with the SF and TP of \
        /uavN/lora_config and the assignment of /association; publishes /metrics. By default it \
        runs in lock step (a step completes when the association and every gateway have \
        answered, so runs are exactly reproducible); --realtime paces steps at dt.\n\n\
        At the end it prints the mission summary as JSON on stdout (the same fields as \
        `glo episode --json`). Logs go to stderr (RUST_LOG)."
)]
pub(super) struct Cli {
    #[command(flatten)]
    node: NodeArgs,
    /// Pace steps at dt (real time) with the latest answers instead of lock step.
    #[arg(long)]
    realtime: bool,
    /// Lock step: seconds to wait for one step's answers before failing.
    #[arg(long, value_name = "S")]
    step_timeout_s: Option<f64>,
    /// Lock step: seconds to wait for step 0's answers, while the other nodes start (a
    /// gateway loading a policy for a large scenario takes tens of seconds); default 300 plus
    /// 3 ms per UAV-ED pair (`glo_ros::liveness::start_timeout`: 600 s at U = 20, V = 5000).
    #[arg(long, value_name = "S")]
    start_timeout_s: Option<f64>,
    /// Seconds to stay up after the last step, so that readers get the final samples.
    #[arg(long, value_name = "S", default_value_t = 0.5)]
    linger_s: f64,
    /// Write each step's latency (gains out -> last answer in), microseconds, as JSON.
    #[arg(long, value_name = "FILE.json")]
    latency_out: Option<PathBuf>,
    /// Play each UAV's autopilot over MAVLink as PX4 does (see crate::vehicle): UAV N's
    /// link at this URL with the port + N, e.g. udpout:127.0.0.1:14540 towards gateways on
    /// udpin:0.0.0.0:14540 + N. The setpoints then come over MAVLink, not /uavN/setpoint.
    #[arg(long, value_name = "URL")]
    mavlink_vehicle: Option<String>,
    /// Where the UAVs' positions come from: `model` (the model flies each UAV's move towards
    /// its setpoint), `mavlink` (each UAV's autopilot reports LOCAL_POSITION_NED on
    /// --vehicle-url) or `px4-dds` (PX4's /fmu/out/vehicle_local_position; UAV N is PX4 SITL
    /// instance N: no namespace for 0, /px4_N for N > 0) or `ros-pose` (a PoseStamped on
    /// /uavN/vehicle_pose, e.g. remapped onto MAVROS's local_position/pose; real time only).
    /// With a vehicle the channel, the
    /// association, the EE and propulsion (at the measured speed) follow where the vehicles
    /// are; leaving the area and coming closer than D_safe are reported in /metrics and the
    /// summary, never clamped; steps run in real time unless --lockstep.
    #[arg(long, value_name = "model|mavlink|px4-dds|ros-pose")]
    vehicle_source: Option<String>,
    /// --vehicle-source mavlink: UAV 0's position link (UAV N: port + N), where the
    /// autopilots send their telemetry. Default udpin:0.0.0.0:14600.
    #[arg(long, value_name = "URL")]
    vehicle_url: Option<String>,
    /// With a vehicle source: lock step on the vehicles' clocks (a lock-step SITL, or
    /// `vehicle_node --lockstep`, stamps the end of step t with (t + 1) dt) instead of real
    /// time.
    #[arg(long)]
    lockstep: bool,
    /// MAVLink 2 signing key file of the vehicles (64 hex digits or a passphrase).
    #[arg(long, value_name = "FILE")]
    mavlink_signing_key: Option<PathBuf>,
    /// Also write the summary JSON to this file.
    #[arg(long, value_name = "FILE.json")]
    summary_out: Option<PathBuf>,
}

/// `sim_node`'s `main` on `args` (the first is the program name): parses them, runs the node
/// and gives the binary's exit code (see the module documentation of `cli`).
pub fn main_from<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    super::exit_code(super::Node::Sim.status_from(args))
}

/// The node's body, once its flags are parsed.
pub(super) fn run(cli: Cli) -> Result<()> {
    let r = cli.node.resolve()?;
    // The suite's one scenario: as the gateways resolve it (a policy card's when [gateway]
    // policy is an ONNX file and no scenario file is given).
    let model = Arc::new(Model::new(r.scenario.load_for(&r.policy(None)?)?)?);
    let timeout = cli
        .step_timeout_s
        .or(r.file.suite.step_timeout_s)
        .unwrap_or(30.0);
    let start = cli
        .start_timeout_s
        .or(r.file.suite.start_timeout_s)
        .unwrap_or_else(|| {
            glo_ros::liveness::start_timeout(model.n_uavs(), model.n_eds()).as_secs_f64()
        });
    if !(timeout.is_finite() && timeout > 0.0 && cli.linger_s.is_finite() && cli.linger_s >= 0.0) {
        bail!("--step-timeout-s must be > 0 and --linger-s >= 0");
    }
    if !(start.is_finite() && start > 0.0 && start <= 86_400.0) {
        bail!("--start-timeout-s must be in (0, 86400] s, got {start}");
    }
    let key = cli
        .mavlink_signing_key
        .clone()
        .or(r.file.suite.mavlink_signing_key.clone())
        .as_deref()
        .map(crate::mavlink_link::read_signing_key)
        .transpose()?;
    let source = match cli
        .vehicle_source
        .as_deref()
        .or(r.file.suite.vehicle_source.as_deref())
        .unwrap_or("model")
    {
        "model" => VehicleSource::Model,
        "mavlink" => {
            let base = cli
                .vehicle_url
                .clone()
                .or(r.file.suite.vehicle_url.clone())
                .unwrap_or_else(|| "udpin:0.0.0.0:14600".to_string());
            let urls = (0..model.n_uavs())
                .map(|u| crate::config::mavlink_url_for(&base, u))
                .collect::<Result<Vec<_>>>()?;
            VehicleSource::Mavlink { urls, key }
        }
        "px4-dds" => VehicleSource::Px4Dds {
            namespaces: Vec::new(),
        },
        "ros-pose" => VehicleSource::RosPose,
        other => bail!("--vehicle-source `{other}`: use model, mavlink, px4-dds or ros-pose"),
    };
    let lockstep = cli.lockstep || r.file.suite.lockstep.unwrap_or(false);
    if lockstep && source == VehicleSource::RosPose {
        bail!("--lockstep: poses from a ROS driver (MAVROS) carry ROS time, not the mission's sim time; ros-pose runs in real time");
    }
    if source != VehicleSource::Model && cli.mavlink_vehicle.is_some() {
        bail!(
            "--mavlink-vehicle plays the vehicles inside the sim (vehicle source `model`); with              --vehicle-source {} the vehicles are vehicle_node or a SITL",
            source.name()
        );
    }
    let realtime = if source == VehicleSource::Model {
        if cli.lockstep {
            bail!("--lockstep is for a vehicle source; without one the sim runs in lock step unless --realtime");
        }
        cli.realtime || r.file.suite.realtime.unwrap_or(false)
    } else {
        !lockstep
    };
    let opts = SimOptions {
        realtime,
        step_timeout: Duration::from_secs_f64(timeout),
        start_timeout: Duration::from_secs_f64(start),
        linger: Duration::from_secs_f64(cli.linger_s),
        latency_out: cli.latency_out,
        vehicles: match cli
            .mavlink_vehicle
            .or(r.file.suite.mavlink_vehicle.clone())
            .filter(|_| source == VehicleSource::Model)
        {
            Some(base) => {
                let urls = (0..model.n_uavs())
                    .map(|u| crate::config::mavlink_url_for(&base, u))
                    .collect::<Result<Vec<_>>>()?;
                Some((urls, key))
            }
            None => None,
        },
        vehicle_source: source,
        mission: r.mission,
    };
    let topics = r.topics(model.steps())?;
    let report = dds::run_node(
        r.domain_id,
        r.loopback,
        &topics.namespace,
        "sim",
        async |node| sim::run(model, &topics, node, &opts).await,
    )?;
    let json = serde_json::to_string_pretty(&report)?;
    if let Some(p) = &cli.summary_out {
        std::fs::write(p, &json).with_context(|| format!("writing {}", p.display()))?;
    }
    // Not println!, which panics when the reader is gone (glo killed): a closed stdout is an
    // error of this run, reported on stderr.
    let mut out = std::io::stdout().lock();
    writeln!(out, "{json}")
        .and_then(|()| out.flush())
        .context("writing the mission summary to stdout (is its reader gone?)")?;
    Ok(())
}
