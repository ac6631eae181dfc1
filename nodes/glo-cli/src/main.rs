//! `glo`: run GLo episodes with the system model.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use glo_model::episode::{run_episode, TraceHeader, TraceStep};
use glo_model::policy::builtin_agents;
use glo_model::{AgentPolicy, BuiltinPolicy, Env, EpisodeSummary, Model};
use glo_nodes::config::{PolicyArg, ScenarioArgs};
use glo_policy::{BackendChoice, OnnxPolicy};
use serde::Deserialize;

mod bag_cmds;
mod bench;
mod mission;
mod node;
use serde_json::json;

#[derive(Parser)]
#[command(
    name = "glo",
    version,
    about = "GLo: UAVs as mobile LoRa gateways (the GLo-MAPPO system model)",
    long_about = "GLo: UAVs as mobile LoRa gateways.\n\nRuns whole missions of the GLo-MAPPO system model \
                  (channel, LoRa link, energy, propulsion, cone mobility, gain-based association, \
                  reward) with a chosen policy, and prints their energy efficiency and other figures.\n\n\
                  Logs go to stderr; set RUST_LOG=debug for more."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run whole episodes in process and print their summary.
    Episode(EpisodeArgs),
    /// Fly one mission with the ROS 2 node suite over real DDS: sim, association and one
    /// gateway per UAV as separate processes on loopback; prints the same summary as `episode`.
    Mission(mission::MissionArgs),
    /// Record the running suite's topics as a rosbag2 bag (MCAP), like `ros2 bag record -a`,
    /// until Ctrl-C; or repair a bag whose recorder was killed (--reindex).
    Record(bag_cmds::RecordArgs),
    /// Publish a recorded bag back onto DDS at the recorded pace or --rate times it, like
    /// `ros2 bag play`.
    Replay(bag_cmds::ReplayArgs),
    /// Draw a mission (a bag or a `glo episode --trace` file) as the paper's Fig. 6: 2-D
    /// trajectories, a 3-D view of the association links, connected EDs per UAV (PNG).
    Plot(bag_cmds::PlotArgs),
    /// Print the full scenario (defaults, file and overrides merged) as TOML.
    Scenario(ScenarioArgs),
    /// Check or run an exported policy (NAME.onnx beside its model card NAME.json).
    #[command(subcommand)]
    Policy(PolicyCommand),
    /// Time the model's step at one scenario size (single core, random actions): the step, the
    /// observations, the state and the rest of the gain matrix, mean per step.
    BenchStep(bench::BenchStepArgs),
    /// Run one node of the suite in this process (hidden): `glo node sim|association|gateway
    /// ARGS...` is `sim_node ARGS...`, `association_node ARGS...` or `gateway_node ARGS...`: the
    /// same flags (`glo node sim --help`), logs, stdout and exit code. Everything after the
    /// node's name is the node's, not glo's. `glo mission` runs a node this way when its binary
    /// is not beside glo, so that `cargo run --release -- mission` needs only glo built.
    #[command(hide = true, disable_help_flag = true)]
    Node(node::NodeArgs),
}

#[derive(Subcommand)]
enum PolicyCommand {
    /// Check a policy against a scenario: the card, the ONNX file's sha256, the observation
    /// layout, U and the action tables; load it and dry-run it. Prints the result as JSON.
    Check(PolicyCheckArgs),
    /// Run a policy on given inputs, in consecutive batches, and print every output (each head
    /// by its name, h_next if recurrent, the greedy actions) as JSON (for parity tests).
    /// FILE.json: {"obs": [[...], ...], "h": [[...], ...], "agent": [...]} (no "h" for a
    /// feed-forward policy).
    Run(PolicyRunArgs),
}

#[derive(Args)]
struct PolicyCheckArgs {
    /// The policy's ONNX file; its model card is the same path with .json.
    #[arg(value_name = "PATH.onnx")]
    onnx: PathBuf,
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// ONNX backend: auto (ONNX Runtime when its library is found, else tract), ort, tract.
    #[arg(long, default_value = "auto")]
    onnx_backend: BackendChoice,
}

#[derive(Args)]
struct PolicyRunArgs {
    /// The policy's ONNX file; its model card is the same path with .json.
    #[arg(value_name = "PATH.onnx")]
    onnx: PathBuf,
    /// Inputs: {"obs": [[...], ...], "h": [[...], ...], "agent": [...]}, one entry per row
    /// ("h" only for a recurrent policy).
    #[arg(long, value_name = "FILE.json")]
    inputs: PathBuf,
    /// ONNX backend: auto, ort or tract.
    #[arg(long, default_value = "auto")]
    backend: BackendChoice,
    /// Rows per run; the last batch holds the rest.
    #[arg(long, default_value_t = 1, value_name = "B")]
    batch: usize,
}

#[derive(Args)]
struct EpisodeArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Policy flown by every UAV: `random`, `heuristic`, or an exported policy PATH.onnx
    /// (its model card PATH.json must fit the scenario). With PATH.onnx and no --scenario, the
    /// scenario starts from the card's training scenario (then --seed, --set, ... apply).
    #[arg(
        long,
        default_value = "heuristic",
        value_name = "random|heuristic|PATH.onnx"
    )]
    policy: PolicyArg,
    /// ONNX backend of an exported policy: auto (ONNX Runtime when its library is found, from
    /// ORT_DYLIB_PATH or the project's .venv, else tract), ort, tract.
    #[arg(long, default_value = "auto")]
    onnx_backend: BackendChoice,
    /// Number of episodes (0, 1, ...); the summary is their mean.
    #[arg(long, default_value_t = 1)]
    episodes: u64,
    /// Write a JSON Lines trace: a header line (EDs, CS, scenario), then one line per step.
    #[arg(long, value_name = "FILE.jsonl")]
    trace: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

fn main() -> Result<()> {
    // The nodes' logging, with their DDS filters: `glo record` and `glo replay` run DDS here.
    glo_ros::logging::init();
    match Cli::parse().command {
        Command::Episode(args) => episode(args),
        Command::Mission(args) => mission::mission(args),
        Command::Record(args) => bag_cmds::record(args),
        Command::Replay(args) => bag_cmds::replay(args),
        Command::Plot(args) => bag_cmds::plot(args),
        Command::Scenario(args) => {
            print!("{}", args.load()?.to_toml_string());
            Ok(())
        }
        Command::Policy(PolicyCommand::Check(args)) => policy_check(args),
        Command::Policy(PolicyCommand::Run(args)) => policy_run(args),
        Command::Node(args) => node::node(args),
        Command::BenchStep(args) => bench::bench_step(args),
    }
}

/// Loads an exported policy to fly `model`, logging the training scenario's other differences.
fn load_policy(
    path: &Path,
    model: &Model,
    backend: BackendChoice,
) -> Result<(OnnxPolicy, Vec<String>)> {
    let (policy, check) = OnnxPolicy::load(path, model, backend)?;
    if !check.scenario_differences.is_empty() {
        tracing::warn!(
            policy = %policy.name(),
            keys = ?check.scenario_differences,
            "the policy was trained on a scenario that differs in these keys"
        );
    }
    Ok((policy, check.scenario_differences))
}

fn policy_check(args: PolicyCheckArgs) -> Result<()> {
    let model = Model::new(args.scenario.load()?)?;
    let (policy, differences) = load_policy(&args.onnx, &model, args.onnx_backend)?;
    let card = policy.card();
    let v = json!({
        "ok": true,
        "policy": card.name,
        "onnx": args.onnx,
        "card": glo_policy::card_path(&args.onnx),
        "sha256": card.onnx.sha256,
        "backend": policy.backend_name(),
        "n_agents": card.n_agents,
        "observation": {"version": card.observation.version, "dim": card.observation.dim},
        "actions": {"nvec": card.actions.nvec},
        "format_version": card.file_version,
        "heads": card.heads,
        "decoding": card.decoding,
        "recurrent": card.recurrent,
        "hidden": card.hidden(),
        "scenario_differences": differences,
    });
    println!("{}", serde_json::to_string_pretty(&v)?);
    Ok(())
}

/// The inputs of `glo policy run`.
#[derive(Deserialize)]
struct RunInputs {
    obs: Vec<Vec<f32>>,
    /// The recurrent state per row; absent for a feed-forward policy.
    #[serde(default)]
    h: Option<Vec<Vec<f32>>>,
    agent: Vec<i64>,
}

fn policy_run(args: PolicyRunArgs) -> Result<()> {
    if args.batch == 0 {
        bail!("--batch must be at least 1");
    }
    let policy = OnnxPolicy::open(&args.onnx, args.backend)?;
    let text = std::fs::read_to_string(&args.inputs)
        .with_context(|| format!("reading {}", args.inputs.display()))?;
    let inputs: RunInputs = serde_json::from_str(&text)
        .with_context(|| format!("parsing {}", args.inputs.display()))?;
    let rows = inputs.agent.len();
    let h_rows = match (&inputs.h, policy.is_recurrent()) {
        (Some(h), true) => h.clone(),
        (None, false) => vec![Vec::new(); rows],
        (Some(_), false) => bail!(
            "{}: has \"h\", but policy {} is feed-forward (its card declares no recurrent state)",
            args.inputs.display(),
            policy.name()
        ),
        (None, true) => bail!(
            "{}: has no \"h\", but policy {} is recurrent (hidden {})",
            args.inputs.display(),
            policy.name(),
            policy.hidden()
        ),
    };
    if inputs.obs.len() != rows || h_rows.len() != rows {
        bail!(
            "{}: obs has {} rows, h {} and agent {}; they must be equal",
            args.inputs.display(),
            inputs.obs.len(),
            h_rows.len(),
            rows
        );
    }
    let (d, hd) = (policy.obs_dim(), policy.hidden());
    for (name, table, len) in [("obs", &inputs.obs, d), ("h", &h_rows, hd)] {
        if let Some((i, r)) = table.iter().enumerate().find(|(_, r)| r.len() != len) {
            bail!(
                "{}: {name}[{i}] has {} values, expected {len}",
                args.inputs.display(),
                r.len()
            );
        }
    }
    let n_heads = policy.card().heads.len();
    let mut heads: Vec<Vec<Vec<f32>>> = vec![Vec::with_capacity(rows); n_heads];
    let mut h_next = Vec::with_capacity(rows);
    let mut greedy = Vec::with_capacity(rows);
    let mut start = 0;
    while start < rows {
        let b = args.batch.min(rows - start);
        let obs: Vec<f32> = inputs.obs[start..start + b].concat();
        let h: Vec<f32> = h_rows[start..start + b].concat();
        let out = policy
            .run(&obs, &h, &inputs.agent[start..start + b], b)
            .with_context(|| format!("rows {start}..{}", start + b))?;
        for r in 0..b {
            for (k, head) in heads.iter_mut().enumerate() {
                head.push(out.row_logits(k, r).to_vec());
            }
            h_next.push(out.row_h_next(r).to_vec());
            greedy.push(out.greedy(r));
        }
        start += b;
    }
    let mut v = json!({
        "policy": policy.name(),
        "backend": policy.backend_name(),
        "batch": args.batch,
        "decoding": policy.decoding(),
        "greedy": greedy,
    });
    let o = v.as_object_mut().expect("an object");
    for (head, values) in policy.card().heads.iter().zip(heads) {
        if o.contains_key(&head.name) {
            bail!(
                "policy {}: head `{}` has the name of a field of this output; rename the head",
                policy.name(),
                head.name
            );
        }
        o.insert(head.name.clone(), json!(values));
    }
    if policy.is_recurrent() {
        o.insert("h_next".into(), json!(h_next));
    }
    println!("{}", serde_json::to_string(&v)?);
    Ok(())
}

fn episode(args: EpisodeArgs) -> Result<()> {
    let sc = args.scenario.load_for(&args.policy)?;
    let model = Arc::new(Model::new(sc)?);
    let n = model.n_uavs();
    tracing::info!(
        uavs = n,
        eds = model.n_eds(),
        seed = model.scenario.seed,
        policy = ?args.policy,
        episodes = args.episodes,
        "running episodes"
    );
    let mut env = Env::new(Arc::clone(&model), 0);
    let (mut agents, policy, onnx): (Vec<Box<dyn AgentPolicy>>, String, _) = match &args.policy {
        PolicyArg::Builtin(kind) => (
            builtin_agents(*kind, &model, 0),
            match kind {
                BuiltinPolicy::Random => "random".to_string(),
                BuiltinPolicy::Heuristic => "heuristic".to_string(),
            },
            None,
        ),
        PolicyArg::Onnx(path) => {
            let (p, _) = load_policy(path, &model, args.onnx_backend)?;
            (p.agents(), p.name().to_string(), Some(p))
        }
    };
    let mut trace = match &args.trace {
        Some(path) => {
            let mut w = BufWriter::new(
                File::create(path)
                    .with_context(|| format!("creating trace file {}", path.display()))?,
            );
            serde_json::to_writer(&mut w, &TraceHeader::of(&env))?;
            writeln!(w)?;
            Some(w)
        }
        None => None,
    };
    let mut summaries = Vec::new();
    for k in 0..args.episodes.max(1) {
        let mut io_err = None;
        let s = run_episode(&mut env, &mut agents, k, |e| {
            if let (Some(w), None) = (trace.as_mut(), io_err.as_ref()) {
                let r = serde_json::to_writer(&mut *w, &TraceStep::of(e))
                    .map_err(anyhow::Error::from)
                    .and_then(|_| writeln!(w).map_err(anyhow::Error::from));
                io_err = r.err();
            }
        })?;
        if let Some(e) = io_err {
            return Err(e.context("writing the trace"));
        }
        tracing::debug!(episode = k, ee_mbit_per_j = s.ee_mbit_per_j, "episode done");
        summaries.push(s);
    }
    if let Some(mut w) = trace {
        w.flush().context("writing the trace")?;
    }
    if let Some(p) = &onnx {
        if p.failures() > 0 {
            bail!(
                "policy {} failed at {} UAV-steps (errors logged above; those UAVs hovered), so \
                 the episodes do not show the policy",
                p.name(),
                p.failures()
            );
        }
    }
    let mean = mean_summary(&summaries);
    if args.json {
        let extra = (summaries.len() > 1)
            .then(|| serde_json::to_value(&summaries))
            .transpose()?;
        println!(
            "{}",
            summary_json(&mean, &policy, &model, summaries.len(), extra)?
        );
    } else {
        print_table(&policy, &model, summaries.len(), &mean);
    }
    Ok(())
}

/// The summary JSON of `glo episode --json` and `glo mission --json`.
pub(crate) fn summary_json(
    mean: &EpisodeSummary,
    policy: &str,
    model: &Model,
    episodes: usize,
    per_episode: Option<serde_json::Value>,
) -> Result<String> {
    let mut v = serde_json::to_value(mean)?;
    let o = v.as_object_mut().expect("a summary is an object");
    o.insert("policy".into(), json!(policy));
    o.insert("uavs".into(), json!(model.n_uavs()));
    o.insert("eds".into(), json!(model.n_eds()));
    o.insert("seed".into(), json!(model.scenario.seed));
    o.insert("episodes".into(), json!(episodes));
    if let Some(p) = per_episode {
        o.insert("per_episode".into(), p);
    }
    Ok(serde_json::to_string_pretty(&v)?)
}

/// The mean of several episodes' summaries (counts are means too).
fn mean_summary(s: &[EpisodeSummary]) -> EpisodeSummary {
    let n = s.len().max(1) as f64;
    let avg = |f: &dyn Fn(&EpisodeSummary) -> f64| s.iter().map(f).sum::<f64>() / n;
    let per_uav = s.first().map_or(0, |x| x.associated_mean_per_uav.len());
    EpisodeSummary {
        ee_mbit_per_j: avg(&|x| x.ee_mbit_per_j),
        ee_sys_sum_bit_per_j: avg(&|x| x.ee_sys_sum_bit_per_j),
        ee_global_mbit_per_j: avg(&|x| x.ee_global_mbit_per_j),
        ed_tx_power_w: avg(&|x| x.ed_tx_power_w),
        associated_mean: avg(&|x| x.associated_mean),
        decoded_mean: avg(&|x| x.decoded_mean),
        associated_mean_per_uav: (0..per_uav)
            .map(|u| avg(&|x| x.associated_mean_per_uav[u]))
            .collect(),
        reward_sum: avg(&|x| x.reward_sum),
        collisions: (avg(&|x| x.collisions as f64)).round() as u64,
        outside_area: (avg(&|x| x.outside_area as f64)).round() as u64,
        arrived: (avg(&|x| x.arrived as f64)).round() as usize,
        steps: s.first().map_or(0, |x| x.steps),
        final_d_cs_m: (0..per_uav)
            .map(|u| avg(&|x| x.final_d_cs_m.get(u).copied().unwrap_or(f64::NAN)))
            .collect(),
        // An arrival step has no mean over episodes that did not all arrive: one episode's own,
        // else per episode only (--json's per_episode).
        arrival_step: match s {
            [one] => one.arrival_step.clone(),
            _ => Vec::new(),
        },
        guard_steps: (0..per_uav)
            .map(|u| avg(&|x| x.guard_steps.get(u).copied().unwrap_or(0) as f64).round() as u64)
            .collect(),
    }
}

pub(crate) fn print_table(policy: &str, model: &Model, episodes: usize, s: &EpisodeSummary) {
    let per_uav: Vec<String> = s
        .associated_mean_per_uav
        .iter()
        .map(|a| format!("{a:.1}"))
        .collect();
    let rows = [
        ("policy", policy.to_string()),
        (
            "UAVs x EDs",
            format!("{} x {}", model.n_uavs(), model.n_eds()),
        ),
        ("seed", model.scenario.seed.to_string()),
        ("episodes", episodes.to_string()),
        (
            "EE, eq. 22 time average (Mbit/J)",
            format!("{:.3}", s.ee_mbit_per_j),
        ),
        (
            "EE, global (Mbit/J)",
            format!("{:.3}", s.ee_global_mbit_per_j),
        ),
        (
            "EE_sys, eq. 22 sum (bit/J)",
            format!("{:.4e}", s.ee_sys_sum_bit_per_j),
        ),
        (
            "ED transmit power, mean (W)",
            format!("{:.4e}", s.ed_tx_power_w),
        ),
        ("associated EDs, mean", format!("{:.2}", s.associated_mean)),
        ("  per UAV", per_uav.join(", ")),
        ("decoded links, mean", format!("{:.2}", s.decoded_mean)),
        ("team reward, sum", format!("{:.1}", s.reward_sum)),
        ("collisions (UAV-steps)", s.collisions.to_string()),
        (
            "arrived at CS",
            format!("{} / {}", s.arrived, model.n_uavs()),
        ),
        (
            "  distance to CS at end, per UAV (m)",
            s.final_d_cs_m
                .iter()
                .map(|d| format!("{d:.1}"))
                .collect::<Vec<_>>()
                .join(", "),
        ),
        (
            "  arrival step, per UAV",
            s.arrival_step
                .iter()
                .map(|a| a.map_or("-".to_string(), |t| t.to_string()))
                .collect::<Vec<_>>()
                .join(", "),
        ),
        (
            "return guard steps, per UAV",
            s.guard_steps
                .iter()
                .map(|g| g.to_string())
                .collect::<Vec<_>>()
                .join(", "),
        ),
        ("steps", s.steps.to_string()),
    ];
    let w = rows.iter().map(|r| r.0.len()).max().unwrap_or(0);
    for (k, v) in rows {
        println!("{k:<w$}  {v}");
    }
}
