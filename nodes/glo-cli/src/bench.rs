//! `glo bench-step`: the model's step at one scenario size, timed phase by phase on one core.
//!
//! Each step is timed as training takes it, in three phases: `Env::step` (links of step t,
//! EE, moves, rewards, then G[t+1] and A[t+1] as far as Algorithm 1 and the links need them),
//! `Env::write_observations` (every o_u) and `Env::write_state` (s[t], the whole gain matrix
//! included), and apart from them the completion of the whole matrix G[t+1] (`Env::gains`, what
//! the sim node publishes on /gains), timed right after the step on a copy. `--step-only` leaves
//! out the observations and the state: the state completes the matrix, so that in training the
//! next step keeps the rows of the UAVs that did not move; without it each step computes only
//! what it needs. Actions are the built-in random policy's, drawn before the timed loop; episode
//! resets happen outside the timed phases.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use clap::Args;
use glo_model::policy::builtin_agents;
use glo_model::{Action, BuiltinPolicy, Env, Model};
use glo_nodes::config::ScenarioArgs;
use serde::Serialize;

#[derive(Args)]
pub struct BenchStepArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Timed steps (episodes are reset between them, untimed, every T steps).
    #[arg(long, default_value_t = 400, value_name = "N")]
    steps: usize,
    /// Untimed steps first (caches, branch predictors, page faults).
    #[arg(long, default_value_t = 20, value_name = "N")]
    warmup: usize,
    /// Time the step alone: no observations and no state (which completes the gain matrix, so
    /// that the next step keeps the rows of the UAVs that did not move).
    #[arg(long)]
    step_only: bool,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

/// Mean seconds per step of each phase.
#[derive(Debug, Serialize)]
struct BenchStep {
    uavs: usize,
    eds: usize,
    steps: usize,
    /// `Env::step`.
    step_s: f64,
    /// `Env::write_observations`.
    obs_s: f64,
    /// `Env::write_state`.
    state_s: f64,
    /// `Env::gains` right after the step (on a copy): the entries of G[t+1] the step did not
    /// need.
    full_gains_s: f64,
    /// Entries of G[t+1] in the matrix right after the step (computed by it, or kept for a UAV
    /// that did not move), mean over steps (of `uavs` x `eds`).
    gains_computed_mean: f64,
}

pub fn bench_step(args: BenchStepArgs) -> Result<()> {
    if args.steps == 0 {
        bail!("--steps must be at least 1");
    }
    let model = Arc::new(Model::new(args.scenario.load()?)?);
    let (u, v) = (model.n_uavs(), model.n_eds());
    let mut agents = builtin_agents(BuiltinPolicy::Random, &model, 0);
    let mut obs = vec![0f32; u * model.obs.dim()];
    let mut state = vec![0f32; model.state.dim()];
    let actions: Vec<Vec<Action>> = (0..model.steps())
        .map(|_| agents.iter_mut().map(|a| a.act(&obs)).collect())
        .collect();
    let mut env = Env::new(Arc::clone(&model), 0);
    let mut total = [Duration::ZERO; 4];
    let mut columns = 0usize;
    for k in 0..args.warmup + args.steps {
        if env.done() {
            env.reset();
        }
        let timed = k >= args.warmup;
        let a = &actions[env.t() % actions.len()];
        let t0 = Instant::now();
        env.step(a)?;
        let t1 = Instant::now();
        // The rest of G[t+1], on a copy (untimed): the stepping environment keeps computing
        // only what it needs.
        let computed = env.gains_computed();
        let mut whole = env.clone();
        let t2 = Instant::now();
        std::hint::black_box(whole.gains());
        let t3 = Instant::now();
        drop(whole);
        let (t4, t5, t6) = if args.step_only {
            (t3, t3, t3)
        } else {
            let t4 = Instant::now();
            env.write_observations(&mut obs);
            let t5 = Instant::now();
            env.write_state(&mut state);
            std::hint::black_box((&obs, &state));
            (t4, t5, Instant::now())
        };
        if timed {
            for (slot, d) in total.iter_mut().zip([t1 - t0, t5 - t4, t6 - t5, t3 - t2]) {
                *slot += d;
            }
            columns += computed;
        }
    }
    let n = args.steps as f64;
    let r = BenchStep {
        uavs: u,
        eds: v,
        steps: args.steps,
        step_s: total[0].as_secs_f64() / n,
        obs_s: total[1].as_secs_f64() / n,
        state_s: total[2].as_secs_f64() / n,
        full_gains_s: total[3].as_secs_f64() / n,
        gains_computed_mean: columns as f64 / n,
    };
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!("U = {u}, V = {v}, {} timed steps, mean per step:", r.steps);
        println!("  step                {:>12.3} us", r.step_s * 1e6);
        println!("  observations        {:>12.3} us", r.obs_s * 1e6);
        println!("  state               {:>12.3} us", r.state_s * 1e6);
        println!("  rest of G (gains()) {:>12.3} us", r.full_gains_s * 1e6);
        println!(
            "  gains in the matrix after the step: {:.1} of {}",
            r.gains_computed_mean,
            u * v
        );
    }
    Ok(())
}
