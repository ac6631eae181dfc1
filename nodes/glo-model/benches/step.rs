//! One environment step as training takes it: `Env::step`, then `Env::write_observations` and
//! `Env::write_state` into preallocated buffers, at (U, V) = (2, 50), (5, 400), (20, 5000) and
//! (50, 10000) on the default scenario otherwise; and `BatchEnv::step_multi` with n = 64 at
//! (2, 50) on 1 and 2 threads.
//!
//! Actions are uniformly random, drawn before timing (one episode's worth, replayed in a
//! cycle). An episode that ends is reset inside the timed loop (one reset every T = 400 steps,
//! as in training; `BatchEnv` resets its environments itself).
//!
//! Run: `cargo bench -p glo-model --bench step -- --warm-up-time 1 --measurement-time 3`

use std::hint::black_box;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use glo_model::{Action, BatchEnv, Env, Model, Scenario};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The default scenario with U UAVs and V EDs.
fn model(n_uavs: usize, n_eds: usize) -> Arc<Model> {
    let sc = Scenario::default()
        .with_overrides(&[format!("uav.count={n_uavs}"), format!("ed.count={n_eds}")])
        .expect("valid overrides");
    Arc::new(Model::new(sc).expect("valid scenario"))
}

/// `steps` joint actions of `agents` agents, uniformly random in the action space.
fn random_actions(model: &Model, steps: usize, agents: usize, seed: u64) -> Vec<Vec<Action>> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    let nvec = model.actions.nvec;
    (0..steps)
        .map(|_| {
            (0..agents)
                .map(|_| Action {
                    direction: r.gen_range(0..nvec[0]),
                    speed: r.gen_range(0..nvec[1]),
                    sf: r.gen_range(0..nvec[2]),
                    tp: r.gen_range(0..nvec[3]),
                })
                .collect()
        })
        .collect()
}

fn env_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("env_step");
    group.throughput(Throughput::Elements(1));
    for (n_uavs, n_eds) in [(2, 50), (5, 400), (20, 5000), (50, 10000)] {
        let m = model(n_uavs, n_eds);
        let actions = random_actions(&m, m.steps(), n_uavs, 7);
        let mut env = Env::new(Arc::clone(&m), 0);
        let mut obs = vec![0f32; n_uavs * m.obs.dim()];
        let mut state = vec![0f32; m.state.dim()];
        let mut k = 0usize;
        group.bench_function(
            BenchmarkId::from_parameter(format!("U{n_uavs}_V{n_eds}")),
            |b| {
                b.iter(|| {
                    let done = env
                        .step(black_box(&actions[k % actions.len()]))
                        .expect("valid actions")
                        .done;
                    k += 1;
                    if done {
                        env.reset();
                    }
                    env.write_observations(&mut obs);
                    env.write_state(&mut state);
                    black_box((&obs, &state));
                })
            },
        );
    }
    group.finish();
}

fn batch_step_multi(c: &mut Criterion) {
    let n = 64;
    let (n_uavs, n_eds) = (2, 50);
    let m = model(n_uavs, n_eds);
    let actions: Vec<Vec<i64>> = random_actions(&m, m.steps(), n * n_uavs, 11)
        .into_iter()
        .map(|step| {
            step.iter()
                .flat_map(|a| [a.direction, a.speed, a.sf, a.tp].map(|x| x as i64))
                .collect()
        })
        .collect();
    let mut group = c.benchmark_group("batch_step_multi");
    group.throughput(Throughput::Elements(n as u64));
    for threads in [1, 2] {
        let mut batch = BatchEnv::new(Arc::clone(&m), n);
        batch.set_threads(threads).expect("a thread pool");
        let mut k = 0usize;
        group.bench_function(
            BenchmarkId::from_parameter(format!("n{n}_U{n_uavs}_V{n_eds}_threads{threads}")),
            |b| {
                b.iter(|| {
                    batch
                        .step_multi(black_box(&actions[k % actions.len()]))
                        .expect("valid actions");
                    k += 1;
                    black_box((&batch.obs, &batch.state, &batch.reward));
                })
            },
        );
    }
    group.finish();
}

criterion_group!(benches, env_step, batch_step_multi);
criterion_main!(benches);
