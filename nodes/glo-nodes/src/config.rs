//! Parameters of the nodes and of `glo mission`: the scenario (file, flags, overrides, or a
//! policy's training scenario) and the suite settings, from flags over a config file.
//!
//! Config file (TOML, every key optional; relative paths are relative to the file):
//!
//! ```toml
//! [suite]
//! scenario = "scenario.toml"   # scenario file (see `glo scenario`)
//! seed = 7                     # overrides the scenario's seed
//! namespace = "/"              # topic namespace: /uavN/pose, /gains, ...
//! domain_id = 0                # else ROS_DOMAIN_ID, else 0
//! loopback = false             # DDS on the loopback interface only
//! realtime = false             # sim_node: pace steps at dt instead of lock step
//! step_timeout_s = 30.0        # sim_node: how long lock step waits for a step's answers
//! start_timeout_s = 300.0      # sim_node: how long lock step waits for step 0's answers
//! mission_id = "3f9a0c17d2b4e605"  # the mission's key (hex); nodes ignore other missions
//! [gateway]
//! policy = "policies/glo_mappo_u2_v50.onnx"   # or heuristic, random
//! onnx_backend = "auto"        # auto, ort, tract
//! ```

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;
use glo_model::{BuiltinPolicy, Scenario};
use glo_policy::BackendChoice;
use serde::{Deserialize, Serialize};

/// What flies the UAVs: a built-in policy or an exported one.
#[derive(Clone, Debug, PartialEq)]
pub enum PolicyArg {
    Builtin(BuiltinPolicy),
    Onnx(PathBuf),
}

impl PolicyArg {
    /// The name summaries report: `random`, `heuristic` or the card's policy name.
    pub fn builtin_name(&self) -> Option<&'static str> {
        match self {
            PolicyArg::Builtin(BuiltinPolicy::Random) => Some("random"),
            PolicyArg::Builtin(BuiltinPolicy::Heuristic) => Some("heuristic"),
            PolicyArg::Onnx(_) => None,
        }
    }
    /// The argument form (`heuristic`, or the ONNX path).
    pub fn to_arg(&self) -> String {
        match self {
            PolicyArg::Onnx(p) => p.display().to_string(),
            b => b.builtin_name().unwrap_or_default().to_string(),
        }
    }
}

impl std::str::FromStr for PolicyArg {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if let Ok(b) = s.parse::<BuiltinPolicy>() {
            return Ok(PolicyArg::Builtin(b));
        }
        let p = Path::new(s);
        match p.extension().and_then(|e| e.to_str()) {
            Some("onnx") => Ok(PolicyArg::Onnx(p.to_path_buf())),
            Some("json") => Err(format!(
                "`{s}` is a model card: pass its ONNX file, {}",
                p.with_extension("onnx").display()
            )),
            _ => Err(format!(
                "unknown policy `{s}` (random, heuristic, or PATH.onnx of an exported policy)"
            )),
        }
    }
}

/// The scenario flags shared by `glo episode`, `glo mission` and the nodes.
#[derive(Args, Debug, Clone, Default)]
pub struct ScenarioArgs {
    /// Scenario TOML file; keys it leaves out keep their defaults (see `glo scenario`).
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// Number of UAVs U (uav.count).
    #[arg(long, value_name = "U")]
    pub uavs: Option<usize>,
    /// Number of EDs V (ed.count).
    #[arg(long, value_name = "V")]
    pub eds: Option<usize>,
    /// Scenario seed: ED placement and every random stream of the episodes.
    #[arg(long, value_name = "S")]
    pub seed: Option<u64>,
    /// Override any scenario key, e.g. `--set lora.interference=same_gateway`; repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Ablation preset (Sec. VII-D): fixed-sf, fixed-tp, static, all-fixed,
    /// random-association, fixed-association; repeatable.
    #[arg(long, value_name = "NAME")]
    pub ablation: Vec<String>,
    /// Reward and observation preset, applied before the ablations and --set: `paper`
    /// (eq. 28 with the paper's weights, eq. 25's observation with sensing radius D_safe) or
    /// `mission` (the reward that ranks the mission first, observation v2); see `glo scenario`.
    #[arg(long, value_name = "NAME")]
    pub preset: Option<String>,
    /// How the vehicles fly their moves, in the model (the `[dynamics]` section, reading 18):
    /// ideal (the paper's kinematics, the default), mild, rough (see `vehicle_node --help`),
    /// or FILE.toml of dynamics keys. Applied before --set (so `--set dynamics.lag_s=0.5`
    /// refines a preset); its seed is dynamics.seed. Naming the dynamics also turns the
    /// per-episode randomisation off (robust.randomize_dynamics = false, which a robust
    /// policy's card carries from its training), so the episodes fly exactly these.
    #[arg(long, value_name = "PRESET|FILE.toml")]
    pub dynamics: Option<String>,
    /// The return guard (mobility.return_to_home): from each UAV's measured position and
    /// velocity and its vehicle's limits it takes over when the steps left only just suffice
    /// to reach the CS's landing slot, and flies it home. `glo mission` turns it on unless
    /// told `off`; elsewhere (training, evaluations of the policy itself) the scenario's value
    /// holds (off by default).
    #[arg(long, value_name = "on|off")]
    pub guard: Option<OnOff>,
}

/// `on` or `off`.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnOff {
    On,
    Off,
}

/// The training scenario recorded in a policy's model card.
pub fn card_scenario(onnx: &Path) -> Result<Scenario> {
    let path = glo_policy::card_path(onnx);
    let card = glo_policy::ModelCard::read(&path)?;
    let origin = format!("the training scenario of {}", path.display());
    Ok(Scenario::from_value(&card.scenario, &origin)?)
}

impl ScenarioArgs {
    /// Merges defaults, the file, the flags, the ablations and the overrides, in that order.
    pub fn load(&self) -> Result<Scenario> {
        self.load_over(Scenario::default())
    }

    /// As `load`, with `base` in place of the defaults when no --scenario file is given.
    pub fn load_over(&self, base: Scenario) -> Result<Scenario> {
        let mut sc = match &self.scenario {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("reading scenario file {}", path.display()))?;
                Scenario::from_toml_str(&text, &path.display().to_string())?
            }
            None => base,
        };
        let mut sets = Vec::new();
        if let Some(u) = self.uavs {
            sets.push(format!("uav.count={u}"));
        }
        if let Some(v) = self.eds {
            sets.push(format!("ed.count={v}"));
        }
        if let Some(s) = self.seed {
            // A scenario is TOML, whose integers are signed 64-bit: a larger u64 would reach the
            // override as a string and fail as a type error; say what the limit is instead.
            if i64::try_from(s).is_err() {
                return Err(glo_model::ConfigError::invalid(
                    "seed",
                    format!(
                        "must be at most {} (scenarios are TOML, whose integers are signed \
                         64-bit; got {s})",
                        i64::MAX
                    ),
                )
                .with_origin(&format!("--seed {s}"))
                .into());
            }
            sets.push(format!("seed={s}"));
        }
        if let Some(name) = &self.preset {
            sets.extend(
                glo_model::config::preset(name)?
                    .iter()
                    .map(|k| k.to_string()),
            );
        }
        for name in &self.ablation {
            sets.extend(
                glo_model::config::ablation(name)?
                    .iter()
                    .map(|k| k.to_string()),
            );
        }
        if let Some(arg) = &self.dynamics {
            sc.dynamics = crate::cli::vehicle::dynamics(arg, sc.dynamics.seed)
                .with_context(|| format!("--dynamics {arg}"))?;
            sets.push("robust.randomize_dynamics=false".to_string());
        }
        if let Some(g) = self.guard {
            sets.push(format!("mobility.return_to_home={}", g == OnOff::On));
        }
        sets.extend(self.sets.iter().cloned());
        if !sets.is_empty() {
            sc = sc.with_overrides(&sets)?;
        }
        Ok(sc)
    }

    /// The scenario a policy flies: with an ONNX policy and no --scenario file, the card's
    /// training scenario under the flags; otherwise `load`.
    pub fn load_for(&self, policy: &PolicyArg) -> Result<Scenario> {
        match policy {
            PolicyArg::Onnx(path) if self.scenario.is_none() => {
                self.load_over(card_scenario(path)?)
            }
            _ => self.load(),
        }
    }
}

/// The config file's `[suite]` table.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteFile {
    pub scenario: Option<PathBuf>,
    pub seed: Option<u64>,
    pub namespace: Option<String>,
    pub domain_id: Option<u16>,
    pub loopback: Option<bool>,
    pub realtime: Option<bool>,
    pub step_timeout_s: Option<f64>,
    /// sim_node: how long lock step waits for step 0's answers while the nodes start.
    pub start_timeout_s: Option<f64>,
    /// The mission id (hex), as --mission-id.
    pub mission_id: Option<String>,
    /// sim_node: play each UAV's autopilot over MAVLink at this URL (port + N for UAV N).
    pub mavlink_vehicle: Option<String>,
    /// MAVLink 2 signing key file of both ends.
    pub mavlink_signing_key: Option<PathBuf>,
    /// sim_node: where the UAVs' positions come from (model, mavlink, px4-dds).
    pub vehicle_source: Option<String>,
    /// sim_node: UAV 0's MAVLink position link with vehicle_source = "mavlink" (port + N).
    pub vehicle_url: Option<String>,
    /// sim_node: lock step on the vehicles' clocks with a vehicle source.
    pub lockstep: Option<bool>,
}

/// The config file's `[gateway]` table.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct GatewayFile {
    pub policy: Option<String>,
    pub onnx_backend: Option<String>,
    /// The autopilot link of UAV 0 (UAV N: port + N for UDP, + 10 N for TCP, as PX4 and
    /// ArduPilot SITL number their instances).
    pub mavlink: Option<String>,
    /// px4 or ardupilot.
    pub autopilot: Option<String>,
    /// Command PX4 over uXRCE-DDS (px4_msgs) instead of, or besides, MAVLink.
    pub px4_dds: Option<bool>,
}

/// The config file's `[vehicle]` table: the stand-in autopilots of `vehicle_node`.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleFile {
    /// UAV 0's offboard link, towards its gateway (UAV N: port + N).
    pub mavlink: Option<String>,
    /// UAV 0's telemetry link, towards the sim (UAV N: port + N).
    pub telemetry: Option<String>,
    /// Speak PX4's uXRCE-DDS topics instead of MAVLink.
    pub px4_dds: Option<bool>,
    /// ideal, mild, rough, or a TOML file of `dynamics::DynamicsCfg`.
    pub dynamics: Option<String>,
    /// Seed of the dynamics' wind and noise.
    pub dynamics_seed: Option<u64>,
    /// Fly one step per setpoint on sim time (lock step) instead of real time.
    pub lockstep: Option<bool>,
}

/// A node config file.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ConfigFile {
    #[serde(default)]
    pub suite: SuiteFile,
    #[serde(default)]
    pub gateway: GatewayFile,
    #[serde(default)]
    pub vehicle: VehicleFile,
}

impl ConfigFile {
    /// Reads a config file; relative paths in it become relative to its directory.
    pub fn read(path: &Path) -> Result<ConfigFile> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading config file {}", path.display()))?;
        let mut c: ConfigFile = toml::from_str(&text)
            .with_context(|| format!("config file {} is malformed", path.display()))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        if let Some(s) = &c.suite.scenario {
            if s.is_relative() {
                c.suite.scenario = Some(dir.join(s));
            }
        }
        if let Some(k) = &c.suite.mavlink_signing_key {
            if k.is_relative() {
                c.suite.mavlink_signing_key = Some(dir.join(k));
            }
        }
        if let Some(p) = &c.gateway.policy {
            if p.ends_with(".onnx") && Path::new(p).is_relative() {
                c.gateway.policy = Some(dir.join(p).display().to_string());
            }
        }
        Ok(c)
    }
}

/// The flags every node takes.
#[derive(Args, Debug, Clone, Default)]
pub struct NodeArgs {
    /// Config file (TOML, tables [suite] and [gateway]); flags override it.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Topic namespace of the suite (`/` by default): topics are NS/uavN/pose, NS/gains, ...
    #[arg(long, value_name = "NS")]
    pub namespace: Option<String>,
    /// DDS domain id; default ROS_DOMAIN_ID, else 0.
    #[arg(long, value_name = "ID")]
    pub domain_id: Option<u16>,
    /// Use the loopback interface only for DDS (what `glo mission` does).
    #[arg(long)]
    pub loopback: bool,
    /// The mission this node belongs to (1 to 16 hex digits): it takes only samples keyed with
    /// it, and poses or setpoints from the participants that sent them. `glo mission` picks a
    /// fresh one per run; nodes started by hand must agree on it. Default: GLO_MISSION_ID,
    /// else the config file's, else 0.
    #[arg(long, value_name = "HEX", env = "GLO_MISSION_ID")]
    pub mission_id: Option<glo_ros::mission::MissionId>,
    /// Remap a topic (repeatable), as ROS 2's `--ros-args -r FROM:=TO`, which is accepted too:
    /// e.g. `-r /uav0/setpoint:=/mavros/setpoint_position/local`. Names are fully qualified
    /// or relative to the suite namespace.
    #[arg(long, value_name = "FROM:=TO")]
    pub remap: Vec<glo_ros::topics::Remap>,
}

/// The settings every node resolves from its flags and config file.
#[derive(Debug, Clone)]
pub struct Resolved {
    pub file: ConfigFile,
    pub scenario: ScenarioArgs,
    pub namespace: String,
    pub domain_id: u16,
    pub loopback: bool,
    pub mission: glo_ros::mission::MissionId,
    /// Topic remapping rules (`--remap`, `--ros-args -r`).
    pub remaps: Vec<glo_ros::topics::Remap>,
}

impl Resolved {
    /// The suite's topics under the resolved namespace, remapped, for `steps` steps.
    pub fn topics(&self, steps: usize) -> Result<glo_ros::topics::Topics> {
        Ok(glo_ros::topics::Topics::new(&self.namespace, steps)?.with_remaps(&self.remaps)?)
    }
}

impl NodeArgs {
    /// Flags over the config file over the defaults.
    pub fn resolve(&self) -> Result<Resolved> {
        let file = match &self.config {
            Some(p) => ConfigFile::read(p)?,
            None => ConfigFile::default(),
        };
        let mut scenario = self.scenario.clone();
        if scenario.scenario.is_none() {
            scenario.scenario = file.suite.scenario.clone();
        }
        if scenario.seed.is_none() {
            scenario.seed = file.suite.seed;
        }
        Ok(Resolved {
            namespace: self
                .namespace
                .clone()
                .or_else(|| file.suite.namespace.clone())
                .unwrap_or_else(|| "/".into()),
            domain_id: crate::dds::domain_id(self.domain_id.or(file.suite.domain_id))?,
            loopback: self.loopback || file.suite.loopback.unwrap_or(false),
            mission: match (self.mission_id, &file.suite.mission_id) {
                (Some(m), _) => m,
                (None, Some(s)) => s
                    .parse()
                    .map_err(|e| anyhow::anyhow!("config [suite] mission_id: {e}"))?,
                (None, None) => glo_ros::mission::MissionId::default(),
            },
            remaps: self.remap.clone(),
            scenario,
            file,
        })
    }
}

impl Resolved {
    /// The gateway's policy: the flag, else the config file, else `heuristic`.
    pub fn policy(&self, flag: Option<&PolicyArg>) -> Result<PolicyArg> {
        if let Some(p) = flag {
            return Ok(p.clone());
        }
        match &self.file.gateway.policy {
            Some(s) => s
                .parse()
                .map_err(|e: String| anyhow::anyhow!("config [gateway] policy: {e}")),
            None => Ok(PolicyArg::Builtin(BuiltinPolicy::Heuristic)),
        }
    }

    /// The ONNX backend: the flag, else the config file, else auto.
    pub fn onnx_backend(&self, flag: Option<BackendChoice>) -> Result<BackendChoice> {
        if let Some(b) = flag {
            return Ok(b);
        }
        match &self.file.gateway.onnx_backend {
            Some(s) => s
                .parse()
                .map_err(|e| anyhow::anyhow!("config [gateway] onnx_backend: {e}")),
            None => Ok(BackendChoice::Auto),
        }
    }
}

/// The MAVLink URL of UAV `n` from the one of UAV 0: the port plus N for UDP (PX4 SITL instance
/// i: 14540 + i), plus 10 N for TCP (ArduPilot SITL instance i: 5760 + 10 i).
pub fn mavlink_url_for(base: &str, n: usize) -> Result<String> {
    let (head, port) = base
        .rsplit_once(':')
        .with_context(|| format!("MAVLink URL `{base}` has no :PORT"))?;
    let port: u16 = port
        .parse()
        .with_context(|| format!("MAVLink URL `{base}`: `{port}` is no port"))?;
    let step = if base.starts_with("tcp") { 10 } else { 1 };
    let p = u32::from(port) + (step * n) as u32;
    let p = u16::try_from(p)
        .with_context(|| format!("MAVLink URL `{base}` + UAV {n}: port {p} > 65535"))?;
    Ok(format!("{head}:{p}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mavlink_ports_follow_the_sitl_numbering() {
        assert_eq!(
            mavlink_url_for("udpin:0.0.0.0:14540", 3).unwrap(),
            "udpin:0.0.0.0:14543"
        );
        assert_eq!(
            mavlink_url_for("tcpout:127.0.0.1:5760", 2).unwrap(),
            "tcpout:127.0.0.1:5780"
        );
        assert!(mavlink_url_for("udpin:0.0.0.0", 0).is_err());
        assert!(mavlink_url_for("udpin:0.0.0.0:65535", 1).is_err());
    }
}
