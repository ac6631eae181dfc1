//! `glo`: run GLo episodes with the system model.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use glo_model::config::ABLATIONS;
use glo_model::episode::{run_episode, TraceHeader, TraceStep};
use glo_model::policy::builtin_agent;
use glo_model::{BuiltinPolicy, Env, EpisodeSummary, Model, Scenario};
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
    /// Print the full scenario (defaults, file and overrides merged) as TOML.
    Scenario(ScenarioArgs),
}

#[derive(Args)]
struct ScenarioArgs {
    /// Scenario TOML file; keys it leaves out keep their defaults (see `glo scenario`).
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// Number of UAVs U (uav.count).
    #[arg(long, value_name = "U")]
    uavs: Option<usize>,
    /// Number of EDs V (ed.count).
    #[arg(long, value_name = "V")]
    eds: Option<usize>,
    /// Scenario seed: ED placement and every random stream of the episodes.
    #[arg(long, value_name = "S")]
    seed: Option<u64>,
    /// Override any scenario key, e.g. `--set lora.interference=same_gateway`; repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Ablation preset (Sec. VII-D): fixed-sf, fixed-tp, static, all-fixed,
    /// random-association, fixed-association; repeatable.
    #[arg(long, value_name = "NAME")]
    ablation: Vec<String>,
}

#[derive(Args)]
struct EpisodeArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Policy flown by every UAV: `random` or `heuristic`.
    #[arg(long, default_value = "heuristic")]
    policy: BuiltinPolicy,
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

impl ScenarioArgs {
    /// Merges defaults, the file, the flags, the ablations and the overrides, in that order.
    fn load(&self) -> Result<Scenario> {
        let mut sc = match &self.scenario {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("reading scenario file {}", path.display()))?;
                Scenario::from_toml_str(&text, &path.display().to_string())?
            }
            None => Scenario::default(),
        };
        let mut sets = Vec::new();
        if let Some(u) = self.uavs {
            sets.push(format!("uav.count={u}"));
        }
        if let Some(v) = self.eds {
            sets.push(format!("ed.count={v}"));
        }
        if let Some(s) = self.seed {
            sets.push(format!("seed={s}"));
        }
        for name in &self.ablation {
            let Some((_, keys)) = ABLATIONS.iter().find(|(n, _)| n == name) else {
                let names: Vec<_> = ABLATIONS.iter().map(|(n, _)| *n).collect();
                bail!("unknown ablation `{name}` (one of {})", names.join(", "));
            };
            sets.extend(keys.iter().map(|k| k.to_string()));
        }
        sets.extend(self.sets.iter().cloned());
        if !sets.is_empty() {
            sc = sc.with_overrides(&sets)?;
        }
        Ok(sc)
    }
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    match Cli::parse().command {
        Command::Episode(args) => episode(args),
        Command::Scenario(args) => {
            print!("{}", args.load()?.to_toml_string());
            Ok(())
        }
    }
}

fn episode(args: EpisodeArgs) -> Result<()> {
    let sc = args.scenario.load()?;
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
    let mut agents: Vec<_> = (0..n)
        .map(|u| builtin_agent(args.policy, &model, 0, u))
        .collect();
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
    let mean = mean_summary(&summaries);
    let policy = match args.policy {
        BuiltinPolicy::Random => "random",
        BuiltinPolicy::Heuristic => "heuristic",
    };
    if args.json {
        let mut v = serde_json::to_value(&mean)?;
        let o = v.as_object_mut().expect("a summary is an object");
        o.insert("policy".into(), json!(policy));
        o.insert("uavs".into(), json!(n));
        o.insert("eds".into(), json!(model.n_eds()));
        o.insert("seed".into(), json!(model.scenario.seed));
        o.insert("episodes".into(), json!(summaries.len()));
        if summaries.len() > 1 {
            o.insert("per_episode".into(), serde_json::to_value(&summaries)?);
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print_table(policy, &model, summaries.len(), &mean);
    }
    Ok(())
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
        arrived: (avg(&|x| x.arrived as f64)).round() as usize,
        steps: s.first().map_or(0, |x| x.steps),
    }
}

fn print_table(policy: &str, model: &Model, episodes: usize, s: &EpisodeSummary) {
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
        ("steps", s.steps.to_string()),
    ];
    let w = rows.iter().map(|r| r.0.len()).max().unwrap_or(0);
    for (k, v) in rows {
        println!("{k:<w$}  {v}");
    }
}
