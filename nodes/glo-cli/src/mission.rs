//! `glo mission`: one mission flown by the node suite over DDS (the README's main job), and the
//! launcher and supervisor it runs the suite and its recorder with (`launch`).

pub mod launch;

use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context, Result};
use clap::Args;
use glo_model::{EpisodeSummary, Model};
use glo_nodes::config::{ConfigFile, GatewayFile, PolicyArg, ScenarioArgs, SuiteFile};
use glo_policy::BackendChoice;

use launch::{Process, Role, SuiteSpec, Supervisor};

/// The policy `glo mission` flies when none is given.
pub const SHIPPED_POLICY: &str = "policies/glo_mappo_u2_v50.onnx";

#[derive(Args)]
pub struct MissionArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Policy every gateway flies: `heuristic`, `random` or PATH.onnx (default: the shipped
    /// policy). With PATH.onnx and no --scenario, the scenario starts from the card's training
    /// scenario, as in `glo episode`.
    #[arg(long, value_name = "random|heuristic|PATH.onnx")]
    policy: Option<PolicyArg>,
    /// ONNX backend of the gateways: auto, ort, tract.
    #[arg(long, default_value = "auto")]
    onnx_backend: BackendChoice,
    /// Print one JSON object (the fields of `glo episode --json`) instead of a table.
    #[arg(long)]
    json: bool,
    /// Pace steps at dt (200 s for the paper's mission) instead of lock step; not reproducible.
    #[arg(long)]
    realtime: bool,
    /// DDS domain id; default ROS_DOMAIN_ID, else 0.
    #[arg(long, value_name = "ID")]
    domain_id: Option<u16>,
    /// Topic namespace of the suite.
    #[arg(long, value_name = "NS", default_value = "/")]
    namespace: String,
    /// Use every network interface for DDS instead of loopback only (to watch the mission from
    /// another machine).
    #[arg(long)]
    network: bool,
    /// Lock step: seconds to wait for one step's answers before failing.
    #[arg(long, value_name = "S", default_value_t = 30.0)]
    step_timeout_s: f64,
    /// Lock step: seconds to wait for step 0's answers while the nodes start (loading the
    /// policy, building a large scenario: about 55 s for gateways at U = 20, V = 5000);
    /// default 300 plus 3 ms per UAV-ED pair (600 s at (20, 5000), 1,800 s at (50, 10,000)).
    #[arg(long, value_name = "S")]
    start_timeout_s: Option<f64>,
    /// Seconds the whole mission may take before the suite is stopped; default the start
    /// timeout plus 600 (900 s for small fleets).
    #[arg(long, value_name = "S")]
    timeout_s: Option<f64>,
    /// Keep the run directory (config, scenario, one log per node) here; by default a
    /// temporary one, removed after a successful mission.
    #[arg(long, value_name = "DIR")]
    log_dir: Option<PathBuf>,
    /// Record the mission as a rosbag2 bag (MCAP) in this new directory: a `glo record`
    /// process subscribes to every topic before the suite starts and closes the bag after the
    /// sim has finished (see `glo record --help`).
    #[arg(long, value_name = "DIR")]
    record: Option<PathBuf>,
    /// Write each step's latency (gains out -> last answer in), microseconds, as JSON.
    #[arg(long, value_name = "FILE.json")]
    latency_out: Option<PathBuf>,
    /// Fly over MAVLink too: each gateway streams its setpoints as a companion computer to
    /// UAV N's autopilot at this URL with the port + N (udpin:127.0.0.1:14540 as for PX4
    /// SITL), and the sim node plays the autopilots (PX4's offboard handshake, its kinematics).
    #[arg(long, value_name = "udpin:HOST:PORT")]
    mavlink: Option<String>,
    /// Close the loop through autopilots: start `vehicle_node` (one stand-in PX4 per UAV, with
    /// --vehicle-dynamics) and take the UAVs' positions from the vehicles (`sim_node
    /// --vehicle-source`). `mavlink`: the gateways stream setpoints to the vehicles at --mavlink
    /// (default udpin:127.0.0.1:14540, port + N) and the vehicles send their telemetry to the
    /// sim on that port + 60 + N. `px4-dds`: PX4's uXRCE-DDS topics (px4_msgs v1.16), as
    /// --px4-dds. Lock step on the vehicles' sim time unless --realtime.
    #[arg(long, value_name = "mavlink|px4-dds")]
    vehicle: Option<String>,
    /// Fly the suite through PX4's ROS 2 interface: gateways with --px4-dds, stand-in PX4s on
    /// /fmu/in and /fmu/out (the same as --vehicle px4-dds).
    #[arg(long)]
    px4_dds: bool,
    /// How the stand-in vehicles fly (--vehicle): ideal (exactly onto each setpoint), mild,
    /// rough (see `vehicle_node --help`), or FILE.toml.
    #[arg(long, value_name = "PRESET|FILE.toml", default_value = "ideal")]
    vehicle_dynamics: String,
    /// Seed of the stand-in vehicles' wind gusts and position noise.
    #[arg(long, value_name = "S", default_value_t = 0)]
    vehicle_seed: u64,
    /// MAVLink 2 signing key file for both ends (64 hex digits, or a passphrase).
    #[arg(long, value_name = "FILE")]
    mavlink_signing_key: Option<PathBuf>,
    /// The mission id (1 to 16 hex digits) keyed into every sample of this mission; nodes take
    /// no sample of another mission on the same domain (an orphan node, a second mission, a
    /// replayed bag) and count them. Default: a fresh random id, printed at the start.
    #[arg(long, value_name = "HEX")]
    mission_id: Option<glo_ros::mission::MissionId>,
    /// Suite description, read at run time (default: the built-in nodes/glo-cli/suite.toml):
    /// `[[node]]` tables with name, executable, args, per_uav, main, prefix and respawn,
    /// respawn_delay (s), respawn_max_retries (-1: no limit), as ROS 2 launch's. The built-in
    /// one respawns gateways after 1 s; a mission that completed with lost gateways exits 0.
    #[arg(long, value_name = "FILE.toml")]
    suite: Option<PathBuf>,
    /// Where sim_node, association_node and gateway_node are; each must be there. By default
    /// they are looked for beside `glo`, and one that is not there runs inside glo instead
    /// (as `glo node sim|association|gateway`), so glo alone can fly a mission.
    #[arg(long, value_name = "DIR")]
    bin_dir: Option<PathBuf>,
}

/// The shipped policy: relative to the working directory, else to the workspace `glo` was built in.
fn shipped_policy() -> PathBuf {
    let here = PathBuf::from(SHIPPED_POLICY);
    if here.is_file() {
        return here;
    }
    std::env::current_exe()
        .ok()
        .and_then(|e| {
            e.ancestors()
                .map(|a| a.join(SHIPPED_POLICY))
                .find(|p| p.is_file())
        })
        .unwrap_or(here)
}

/// Starts the recorder of `record` (if any), then runs the suite's `processes` under one
/// supervisor (see `launch`).
fn supervise(
    run_dir: &Path,
    record: Option<&Path>,
    config: &Path,
    processes: &[Process],
    timeout: Duration,
) -> Result<launch::RunOutput> {
    let mut sup = Supervisor::new(run_dir)?;
    if let Some(dir) = record {
        sup.start(&recorder(dir, config, run_dir)?)?;
    }
    sup.run(processes, timeout)
}

/// The `glo record` process of `--record DIR`: it subscribes to every topic before the suite
/// starts (ready once it writes `RUN_DIR/recorder.ready`) and closes the bag on SIGINT after
/// the suite has stopped.
fn recorder(dir: &Path, config: &Path, run_dir: &Path) -> Result<Process> {
    let ready = run_dir.join("recorder.ready");
    let mut args = vec!["record".to_string(), dir.display().to_string()];
    args.extend(["--config".into(), config.display().to_string()]);
    args.extend(["--ready-file".into(), ready.display().to_string()]);
    Ok(Process {
        name: "recorder".into(),
        program: std::env::current_exe().context("locating glo")?,
        args,
        role: Role::Observer {
            ready_file: ready,
            ready_within: Duration::from_secs(30),
            stop_within: Duration::from_secs(20),
        },
        respawn: None,
    })
}

fn absolute(p: &Path) -> Result<PathBuf> {
    std::fs::canonicalize(p).with_context(|| format!("{} not found", p.display()))
}

/// Flies one mission with the node suite and prints its summary. SIGINT, SIGTERM or SIGHUP
/// stop every node (and the recorder, which closes its bag) and fail naming the signal; the
/// temporary run directory is removed after a success or an interruption, kept after a
/// failure (or always, with --log-dir). If glo is killed outright, the kernel stops the nodes
/// (see `launch`).
pub fn mission(args: MissionArgs) -> Result<()> {
    launch::catch_stop_signals();
    let policy = match args.policy.clone() {
        Some(p) => p,
        None => PolicyArg::Onnx(shipped_policy()),
    };
    let policy = match policy {
        PolicyArg::Onnx(p) => PolicyArg::Onnx(absolute(&p)?),
        b => b,
    };
    let closed_loop = match (args.vehicle.as_deref(), args.px4_dds) {
        (None, false) => None,
        (Some("px4-dds"), _) | (None, true) => Some("px4-dds"),
        (Some("mavlink"), false) => Some("mavlink"),
        (Some("mavlink"), true) => bail!("--vehicle mavlink and --px4-dds: choose one"),
        (Some(other), _) => bail!("--vehicle `{other}`: use mavlink or px4-dds"),
    };
    // The mission's scenario: the return guard on unless told off, and with stand-in vehicles
    // their dynamics, so that every node (the gateways' time slack and guard, the sim) knows
    // how its vehicles fly (reading 18).
    let mut scenario_args = args.scenario.clone();
    scenario_args
        .guard
        .get_or_insert(glo_nodes::config::OnOff::On);
    if closed_loop.is_some() && scenario_args.dynamics.is_none() {
        scenario_args.dynamics = Some(args.vehicle_dynamics.clone());
        scenario_args
            .sets
            .insert(0, format!("dynamics.seed={}", args.vehicle_seed));
    }
    let sc = scenario_args.load_for(&policy)?;
    let model = Model::new(sc.clone())?;
    let policy_name = match &policy {
        PolicyArg::Onnx(p) => glo_policy::ModelCard::read(&glo_policy::card_path(p))?.name,
        b => b.builtin_name().unwrap_or_default().to_string(),
    };
    let start_timeout_s = args.start_timeout_s.unwrap_or_else(|| {
        glo_ros::liveness::start_timeout(model.n_uavs(), model.n_eds()).as_secs_f64()
    });
    let timeout_s = args.timeout_s.unwrap_or(start_timeout_s + 600.0);
    if !(args.step_timeout_s > 0.0 && timeout_s > 0.0 && start_timeout_s > 0.0) {
        bail!("--step-timeout-s, --start-timeout-s and --timeout-s must be > 0");
    }
    let (run_dir, temporary) = match &args.log_dir {
        Some(d) => (d.clone(), false),
        None => {
            let nanos = SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos());
            (
                std::env::temp_dir().join(format!("glo-mission-{}-{nanos}", std::process::id())),
                true,
            )
        }
    };
    std::fs::create_dir_all(&run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
    // The pids of this run's processes (see `launch::record_pid`), none yet.
    let _ = std::fs::remove_file(run_dir.join("pids"));
    let scenario_path = run_dir.join("scenario.toml");
    std::fs::write(&scenario_path, sc.to_toml_string())
        .with_context(|| format!("writing {}", scenario_path.display()))?;
    let domain_id = glo_ros::dds::domain_id(args.domain_id)?;
    let mission = args
        .mission_id
        .unwrap_or_else(glo_ros::mission::MissionId::random);
    if closed_loop.is_some() {
        // Checked here, so that a bad preset or file fails before any node starts.
        glo_nodes::cli::vehicle::dynamics(&args.vehicle_dynamics, args.vehicle_seed)?;
    }
    let gateway_mavlink = match closed_loop {
        Some("mavlink") => Some(
            args.mavlink
                .clone()
                .unwrap_or_else(|| "udpin:127.0.0.1:14540".to_string()),
        ),
        Some(_) => None,
        None => args.mavlink.clone(),
    };
    let udp_port = |url: &str| -> Result<u16> {
        let rest = url.strip_prefix("udpin:").with_context(|| {
            format!("--mavlink {url}: the stand-in vehicles speak UDP only: use udpin:HOST:PORT")
        })?;
        let (_, port) = rest
            .rsplit_once(':')
            .with_context(|| format!("--mavlink {url} has no :PORT"))?;
        port.parse::<u16>()
            .with_context(|| format!("--mavlink {url}: bad port"))
    };
    let (vehicle_file, vehicle_url) = match (closed_loop, &gateway_mavlink) {
        (Some("mavlink"), Some(url)) => {
            let port = udp_port(url)?;
            let telemetry = port
                .checked_add(60)
                .context("--mavlink: the telemetry port (+ 60) is out of range")?;
            (
                glo_nodes::config::VehicleFile {
                    mavlink: Some(format!("udpout:127.0.0.1:{port}")),
                    telemetry: Some(format!("udpout:127.0.0.1:{telemetry}")),
                    px4_dds: Some(false),
                    dynamics: Some(args.vehicle_dynamics.clone()),
                    dynamics_seed: Some(args.vehicle_seed),
                    lockstep: Some(!args.realtime),
                },
                Some(format!("udpin:127.0.0.1:{telemetry}")),
            )
        }
        (Some(_), _) => (
            glo_nodes::config::VehicleFile {
                px4_dds: Some(true),
                dynamics: Some(args.vehicle_dynamics.clone()),
                dynamics_seed: Some(args.vehicle_seed),
                lockstep: Some(!args.realtime),
                ..Default::default()
            },
            None,
        ),
        (None, _) => (glo_nodes::config::VehicleFile::default(), None),
    };
    let vehicle = match (&args.mavlink, closed_loop) {
        (_, Some(_)) => None,
        (Some(url), None) => Some(format!("udpout:127.0.0.1:{}", udp_port(url)?)),
        (None, None) => None,
    };
    let signing_key = args
        .mavlink_signing_key
        .as_deref()
        .map(absolute)
        .transpose()?;
    let config = ConfigFile {
        suite: SuiteFile {
            scenario: Some(absolute(&scenario_path)?),
            seed: None,
            namespace: Some(args.namespace.clone()),
            domain_id: Some(domain_id),
            loopback: Some(!args.network),
            realtime: Some(args.realtime),
            step_timeout_s: Some(args.step_timeout_s),
            start_timeout_s: Some(start_timeout_s),
            mission_id: Some(mission.to_string()),
            mavlink_vehicle: vehicle,
            mavlink_signing_key: signing_key,
            vehicle_source: closed_loop.map(str::to_string),
            vehicle_url,
            lockstep: closed_loop.map(|_| !args.realtime),
        },
        gateway: GatewayFile {
            policy: Some(policy.to_arg()),
            onnx_backend: Some(args.onnx_backend.to_string()),
            autopilot: gateway_mavlink.as_ref().map(|_| "px4".to_string()),
            mavlink: gateway_mavlink,
            px4_dds: Some(closed_loop == Some("px4-dds")),
        },
        vehicle: vehicle_file,
    };
    let config_path = run_dir.join("suite_config.toml");
    std::fs::write(&config_path, toml::to_string(&config)?)
        .with_context(|| format!("writing {}", config_path.display()))?;
    let spec = SuiteSpec::load(args.suite.as_deref())?;
    let bins = match &args.bin_dir {
        Some(d) => launch::Binaries::only_in(d),
        None => launch::Binaries::beside(&std::env::current_exe().context("locating glo")?)?,
    };
    let mut main_args = Vec::new();
    if let Some(p) = &args.latency_out {
        main_args.push("--latency-out".to_string());
        main_args.push(p.display().to_string());
    }
    let mut processes = launch::plan(&spec, &bins, &config_path, model.n_uavs(), &main_args)?;
    if closed_loop.is_some() {
        // The vehicles first: they are the autopilots the gateways and the sim talk to.
        processes.insert(0, launch::vehicle_process(&bins, &config_path)?);
    }
    tracing::info!(
        uavs = model.n_uavs(),
        eds = model.n_eds(),
        seed = model.scenario.seed,
        policy = %policy_name,
        domain_id,
        mission = %mission,
        processes = processes.len(),
        run_dir = %run_dir.display(),
        "starting the node suite"
    );
    // An interrupted mission leaves nothing behind but what was asked for: the bag, the kept
    // --log-dir.
    let interrupted = |e: anyhow::Error| {
        if temporary && e.downcast_ref::<launch::Interrupted>().is_some() {
            let _ = std::fs::remove_dir_all(&run_dir);
        }
        e
    };
    let timeout = Duration::from_secs_f64(timeout_s);
    let run = supervise(
        &run_dir,
        args.record.as_deref(),
        &config_path,
        &processes,
        timeout,
    )
    .map_err(interrupted)?;
    let main_stdout = run.stdout;
    let summary: EpisodeSummary = serde_json::from_str(&main_stdout)
        .with_context(|| format!("the sim node's summary does not parse: {main_stdout:?}"))?;
    let isolation: Isolation = serde_json::from_str(&main_stdout).with_context(|| {
        format!("the sim node's summary has no mission and drop counts: {main_stdout:?}")
    })?;
    if temporary {
        let _ = std::fs::remove_dir_all(&run_dir);
    }
    if args.json {
        let mut v: serde_json::Value = serde_json::from_str(&crate::summary_json(
            &summary,
            &policy_name,
            &model,
            1,
            None,
        )?)?;
        let o = v.as_object_mut().expect("a summary is an object");
        o.insert("mission".into(), serde_json::json!(isolation.mission));
        o.insert("dropped".into(), isolation.dropped.clone());
        o.insert("gateways".into(), isolation.gateways.clone());
        if let Some(v) = &isolation.vehicles {
            o.insert("vehicles".into(), v.clone());
        }
        o.insert("respawns".into(), serde_json::to_value(&run.respawns)?);
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        crate::print_table(&policy_name, &model, 1, &summary);
        println!("{:<34} {}", "mission", isolation.mission);
        println!(
            "{:<34} {}",
            "samples dropped by the sim",
            isolation.dropped_line()
        );
        println!(
            "{:<34} {}",
            "gateway losses and rejoins",
            isolation.gateway_line()
        );
        println!(
            "{:<34} {}",
            "processes respawned",
            respawn_line(&run.respawns)
        );
        if let Some(v) = &isolation.vehicles {
            println!(
                "{:<34} {} (lost steps {}, refused reports {}, outside the area {})",
                "vehicle positions from",
                v["source"].as_str().unwrap_or("?"),
                v["lost_steps"],
                v["refused_reports"],
                summary.outside_area
            );
        }
    }
    Ok(())
}

/// `none`, or `NAME exited (STATUS) at S s, started again at S s, ...`.
fn respawn_line(respawns: &[launch::Respawned]) -> String {
    if respawns.is_empty() {
        return "none".into();
    }
    respawns
        .iter()
        .map(|r| {
            let again = match r.restarted_at_s {
                Some(t) => format!("started again at {t:.1} s"),
                None => "not started again".into(),
            };
            format!(
                "{} exited ({}) at {:.1} s, {again}",
                r.process, r.exit, r.exited_at_s
            )
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// What the sim's summary says of the mission's isolation: its id and the samples it dropped.
#[derive(serde::Deserialize)]
struct Isolation {
    mission: String,
    /// topic -> why -> count.
    dropped: serde_json::Value,
    /// Steps flown with each gateway up, and the losses and rejoins.
    gateways: serde_json::Value,
    /// With a vehicle source: the source, lost steps, refused reports, losses and returns.
    #[serde(default)]
    vehicles: Option<serde_json::Value>,
}

impl Isolation {
    /// `none`, or `step S: gateway U lost, ...`.
    fn gateway_line(&self) -> String {
        let events: Vec<String> = self.gateways["events"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|e| {
                format!(
                    "step {}: gateway {} {}",
                    e["step"],
                    e["uav"],
                    e["event"].as_str().unwrap_or("?")
                )
            })
            .collect();
        if events.is_empty() {
            "none".into()
        } else {
            events.join(", ")
        }
    }

    /// `none`, or `TOPIC: N why, ...`.
    fn dropped_line(&self) -> String {
        let Some(o) = self.dropped.as_object().filter(|o| !o.is_empty()) else {
            return "none".into();
        };
        o.iter()
            .flat_map(|(topic, kinds)| {
                kinds
                    .as_object()
                    .into_iter()
                    .flatten()
                    .map(move |(k, n)| format!("{topic}: {n} {k}"))
            })
            .collect::<Vec<_>>()
            .join(", ")
    }
}
