//! The command line of `vehicle_node` (and `glo node vehicle`): a stand-in autopilot per UAV,
//! for closing the loop without a flight stack (see `crate::standin`): over MAVLink as PX4
//! (`crate::vehicle`) or over PX4's uXRCE-DDS topics (`crate::px4`), flying the setpoints with
//! the dynamics of `crate::dynamics`.

use std::ffi::OsString;
use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;

use crate::config::NodeArgs;
use crate::dynamics::DynamicsCfg;
use crate::standin::Flight;
use crate::vehicle::{Role, Vehicle};
use anyhow::{bail, Context, Result};
use clap::Parser;
use glo_model::Model;
use glo_ros::dds;

#[derive(Parser)]
#[command(
    name = "vehicle_node",
    version,
    about = "GLo stand-in autopilots: one PX4-like vehicle per UAV that follows its gateway's \
             offboard setpoints with multicopter dynamics and reports where it is",
    long_about = "GLo stand-in autopilots: one PX4-like vehicle per UAV.\n\n\
        Over MAVLink (--mavlink) each vehicle plays PX4's offboard handshake (HEARTBEAT, \
        COMMAND_ACK to DO_SET_MODE and ARM, OFFBOARD only after a second of setpoints, the \
        offboard-loss failsafe) and sends LOCAL_POSITION_NED on its link and on the telemetry \
        link (--telemetry) to the sim (`sim_node --vehicle-source mavlink`). With --px4-dds it \
        speaks PX4 v1.16's uXRCE-DDS topics instead: it reads /fmu/in/offboard_control_mode, \
        trajectory_setpoint and vehicle_command and writes /fmu/out/vehicle_local_position and \
        vehicle_status_v1, UAV N under PX4 SITL instance N's namespace (none for 0, /px4_N).\n\n\
        Each vehicle starts at its UAV's start; its local NED origin is there, on the ground. \
        --dynamics chooses how it flies: ideal (lands exactly on each setpoint), mild or rough \
        (a position loop with bounded speed and acceleration, a response lag, wind and \
        position noise), or a TOML file of those parameters. With --lockstep it flies one step \
        of dt per new setpoint stamped with the step's sim time (as a lock-step SITL), else in \
        real time. Runs until SIGINT or SIGTERM. Logs go to stderr (RUST_LOG)."
)]
pub(super) struct Cli {
    #[command(flatten)]
    node: NodeArgs,
    /// UAV 0's offboard link, towards its gateway (UAV N: port + N), e.g.
    /// udpout:127.0.0.1:14540 towards gateways on udpin:0.0.0.0:14540 + N.
    #[arg(long, value_name = "URL")]
    mavlink: Option<String>,
    /// UAV 0's telemetry link, towards the sim (UAV N: port + N), e.g.
    /// udpout:127.0.0.1:14600 towards `sim_node --vehicle-source mavlink`.
    #[arg(long, value_name = "URL")]
    telemetry: Option<String>,
    /// Speak PX4's uXRCE-DDS topics (px4_msgs v1.16) instead of MAVLink.
    #[arg(long)]
    px4_dds: bool,
    /// How the vehicles fly: ideal, mild, rough, or FILE.toml (keys of the dynamics: kind,
    /// max_speed_mps, max_accel_mps2, lag_s, position_gain, wind_mps, gust_mps,
    /// position_noise_m, seed, substep_s).
    #[arg(long, value_name = "PRESET|FILE.toml")]
    dynamics: Option<String>,
    /// Seed of the wind gusts and the position noise (a preset's; a file's own seed wins).
    #[arg(long, value_name = "S")]
    dynamics_seed: Option<u64>,
    /// Fly one step of dt per new setpoint stamped with the step's sim time, instead of real
    /// time.
    #[arg(long)]
    lockstep: bool,
    /// MAVLink 2 signing key file (64 hex digits or a passphrase).
    #[arg(long, value_name = "FILE")]
    mavlink_signing_key: Option<std::path::PathBuf>,
}

/// `vehicle_node`'s `main` on `args` (the first is the program name): parses them, runs the
/// node and gives the binary's exit code (see the module documentation of `cli`).
pub fn main_from<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    super::exit_code(super::Node::Vehicle.status_from(args))
}

/// The dynamics named by `arg`: a preset, or a TOML file.
pub fn dynamics(arg: &str, seed: u64) -> Result<DynamicsCfg> {
    let cfg = if arg.ends_with(".toml") {
        let p = Path::new(arg);
        let text =
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        toml::from_str(&text)
            .with_context(|| format!("dynamics file {} is malformed", p.display()))?
    } else {
        DynamicsCfg::preset(arg, seed)?
    };
    cfg.validate()?;
    Ok(cfg)
}

/// The node's body, once its flags are parsed.
pub(super) fn run(cli: Cli) -> Result<()> {
    let r = cli.node.resolve()?;
    let model = Arc::new(Model::new(r.scenario.load_for(&r.policy(None)?)?)?);
    let v = &r.file.vehicle;
    let cfg = dynamics(
        cli.dynamics
            .as_deref()
            .or(v.dynamics.as_deref())
            .unwrap_or("ideal"),
        cli.dynamics_seed.or(v.dynamics_seed).unwrap_or(0),
    )?;
    let lockstep = cli.lockstep || v.lockstep.unwrap_or(false);
    let (h, dt) = (model.scenario.uav.altitude_m, model.scenario.dt());
    if cli.px4_dds || v.px4_dds.unwrap_or(false) {
        let topics = r.topics(model.steps())?;
        return dds::run_node(
            r.domain_id,
            r.loopback,
            &topics.namespace,
            "vehicle",
            async |node| crate::px4::run_standins(model, node, &cfg, lockstep, &[]).await,
        );
    }
    let Some(base) = cli.mavlink.clone().or(v.mavlink.clone()) else {
        bail!("vehicle_node needs --mavlink URL (or [vehicle] mavlink) or --px4-dds");
    };
    let telemetry = cli.telemetry.clone().or(v.telemetry.clone());
    let key = cli
        .mavlink_signing_key
        .or(r.file.suite.mavlink_signing_key.clone())
        .as_deref()
        .map(crate::mavlink_link::read_signing_key)
        .transpose()?;
    let mut vehicles = Vec::new();
    for u in 0..model.n_uavs() {
        let s = model.starts[u];
        let url = crate::config::mavlink_url_for(&base, u)?;
        let telemetry = telemetry
            .as_deref()
            .map(|t| crate::config::mavlink_url_for(t, u))
            .transpose()?;
        let flight = Box::new(Flight::new(&cfg, u as u64, [s.x, s.y], h, dt, lockstep));
        vehicles.push(Vehicle::start(
            u,
            &url,
            [s.x, s.y, 0.0],
            key,
            Role::Flying { flight, telemetry },
        )?);
    }
    tracing::info!(
        vehicles = vehicles.len(),
        lockstep,
        dynamics = ?cfg.kind,
        "stand-in PX4s over MAVLink"
    );
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?
        .block_on(dds::shutdown_signal());
    for v in vehicles {
        let (c, refused) = v.stop();
        tracing::info!(
            frames = c.frames,
            refused_frames = c.refused(),
            refused_setpoints = refused,
            "vehicle stopped"
        );
    }
    Ok(())
}
