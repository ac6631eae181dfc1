//! Property tests of the model: association (Algorithm 1 and the ablations), the mobility
//! constraints (eqs. 3-6 and P_max), determinism of episodes, and the equivalence of a batch
//! with its environments stepped one by one.
//!
//! Random actions, positions and gains come from ChaCha streams seeded by a proptest-drawn seed,
//! so every failing case is reproduced by the printed parameters.

// Per-UAV quantities live in parallel arrays indexed by u; index loops read best there.
#![allow(clippy::needless_range_loop)]

use std::sync::Arc;

use glo_model::association::{self, UNASSOCIATED};
use glo_model::channel::GainMatrix;
use glo_model::config::{AssociationCfg, AssociationScheme, ChannelCfg, DistanceKind};
use glo_model::mobility;
use glo_model::{Action, BatchEnv, Env, Model, Scenario, StepMetrics, EPISODE_METRICS};
use nalgebra::Vector2;
use proptest::prelude::*;
use proptest::test_runner::Config;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

type P2 = Vector2<f64>;

/// A modest number of cases, and no regression files written next to the tests.
fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    }
}

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

fn random_point(r: &mut ChaCha8Rng, area: [f64; 2]) -> P2 {
    P2::new(r.gen_range(0.0..=area[0]), r.gen_range(0.0..=area[1]))
}

/// One uniformly random action per UAV, each index drawn from `0..nvec[i]`.
fn random_actions(r: &mut ChaCha8Rng, nvec: [usize; 4], n: usize) -> Vec<Action> {
    (0..n)
        .map(|_| Action {
            direction: r.gen_range(0..nvec[0]),
            speed: r.gen_range(0..nvec[1]),
            sf: r.gen_range(0..nvec[2]),
            tp: r.gen_range(0..nvec[3]),
        })
        .collect()
}

fn bits64(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}

fn bits32(x: &[f32]) -> Vec<u32> {
    x.iter().map(|v| v.to_bits()).collect()
}

/// The configured range distance (3-D or horizontal), computed independently of the crate.
fn range_distance(cfg: &AssociationCfg, h: f64, q: &P2, g: &P2) -> f64 {
    let (dx, dy) = (q.x - g.x, q.y - g.y);
    match cfg.range_distance {
        DistanceKind::ThreeD => (dx * dx + dy * dy + h * h).sqrt(),
        DistanceKind::Horizontal => (dx * dx + dy * dy).sqrt(),
    }
}

/// Structural properties of any association `out` computed at positions `uavs`: values in
/// -1..U (one UAV at most per ED), associated EDs within R_comm of their UAV, quotas kept,
/// `load` (when given) equal to the counts, and an unassociated ED has only full UAVs in range.
fn check_structure(
    cfg: &AssociationCfg,
    h: f64,
    uavs: &[P2],
    eds: &[P2],
    out: &[i32],
    load: Option<&[usize]>,
) -> Result<(), TestCaseError> {
    let n_u = uavs.len();
    prop_assert_eq!(out.len(), eds.len());
    let mut count = vec![0usize; n_u];
    for (v, &a) in out.iter().enumerate() {
        prop_assert!(
            a == UNASSOCIATED || (0..n_u as i32).contains(&a),
            "ED {} has association {} outside -1..{}",
            v,
            a,
            n_u
        );
        if a >= 0 {
            let u = a as usize;
            count[u] += 1;
            let d = range_distance(cfg, h, &uavs[u], &eds[v]);
            prop_assert!(
                d <= cfg.r_comm_m + 1e-9,
                "ED {} associated with UAV {} at distance {} > R_comm {}",
                v,
                u,
                d,
                cfg.r_comm_m
            );
        }
    }
    for u in 0..n_u {
        prop_assert!(
            count[u] <= cfg.quota,
            "UAV {} serves {} EDs, quota {}",
            u,
            count[u],
            cfg.quota
        );
    }
    if let Some(load) = load {
        prop_assert_eq!(load, &count[..], "load differs from the association counts");
    }
    for (v, &a) in out.iter().enumerate() {
        if a == UNASSOCIATED {
            for u in 0..n_u {
                if association::in_range(cfg, h, &uavs[u], &eds[v]) {
                    prop_assert_eq!(
                        count[u],
                        cfg.quota,
                        "ED {} is unassociated although UAV {} is in range and not full",
                        v,
                        u
                    );
                }
            }
        }
    }
    Ok(())
}

/// Replays Algorithm 1 in ED index order: an ED with an eligible UAV (in range, spare quota at
/// the time it is processed) joins one of maximum gain among them (ties: the lowest index); an
/// ED without one stays unassociated.
fn check_gain_replay(
    cfg: &AssociationCfg,
    h: f64,
    gains: &GainMatrix,
    uavs: &[P2],
    eds: &[P2],
    out: &[i32],
) -> Result<(), TestCaseError> {
    let mut load = vec![0usize; uavs.len()];
    for (v, ed) in eds.iter().enumerate() {
        let eligible: Vec<usize> = (0..uavs.len())
            .filter(|&u| load[u] < cfg.quota && association::in_range(cfg, h, &uavs[u], ed))
            .collect();
        if eligible.is_empty() {
            prop_assert_eq!(
                out[v],
                UNASSOCIATED,
                "ED {} has no eligible UAV but is associated",
                v
            );
            continue;
        }
        prop_assert!(
            out[v] >= 0,
            "ED {} has eligible UAVs {:?} but is unassociated",
            v,
            eligible
        );
        let a = out[v] as usize;
        prop_assert!(
            eligible.contains(&a),
            "ED {} joined UAV {}, not eligible (eligible {:?})",
            v,
            a,
            eligible
        );
        let best = eligible
            .iter()
            .map(|&u| gains.get(u, v))
            .fold(f64::NEG_INFINITY, f64::max);
        prop_assert!(
            gains.get(a, v) >= best,
            "ED {} joined UAV {} with gain {} < best eligible gain {}",
            v,
            a,
            gains.get(a, v),
            best
        );
        let first_best = *eligible
            .iter()
            .find(|&&u| gains.get(u, v) == best)
            .expect("the best is among the eligible");
        prop_assert_eq!(
            a,
            first_best,
            "ED {}: a gain tie is not broken by the lowest index",
            v
        );
        load[a] += 1;
    }
    Ok(())
}

/// Replays the random scheme's eligibility: an associated ED's UAV was in range with spare quota
/// when the ED was processed; an unassociated ED had no such UAV.
fn check_random_replay(
    cfg: &AssociationCfg,
    h: f64,
    uavs: &[P2],
    eds: &[P2],
    out: &[i32],
) -> Result<(), TestCaseError> {
    let mut load = vec![0usize; uavs.len()];
    for (v, ed) in eds.iter().enumerate() {
        let eligible: Vec<usize> = (0..uavs.len())
            .filter(|&u| load[u] < cfg.quota && association::in_range(cfg, h, &uavs[u], ed))
            .collect();
        if out[v] == UNASSOCIATED {
            prop_assert!(
                eligible.is_empty(),
                "ED {} unassociated with eligible UAVs {:?}",
                v,
                eligible
            );
        } else {
            let a = out[v] as usize;
            prop_assert!(
                eligible.contains(&a),
                "ED {} joined UAV {}, not eligible (eligible {:?})",
                v,
                a,
                eligible
            );
            load[a] += 1;
        }
    }
    Ok(())
}

/// How the UAVs start.
#[derive(Debug, Clone, Copy)]
enum Starts {
    /// The default spread along the edges x = 0 and y = 0.
    Default,
    /// Uniform in the area, pairwise at least D_safe apart (rejection).
    Uniform,
    /// On a line, each just over D_safe from the next: the safety clamping is busy from step 0.
    Clustered,
}

/// A random scenario.
#[derive(Debug, Clone)]
struct Params {
    seed: u64,
    uavs: usize,
    eds: usize,
    steps: usize,
    dt: f64,
    area: [f64; 2],
    cs_frac: [f64; 2],
    s_max: f64,
    d_safe: f64,
    p_max: f64,
    cone_deg: f64,
    direction_steps: usize,
    speed_steps: usize,
    r_comm: f64,
    quota: usize,
    three_d: bool,
    scheme: AssociationScheme,
    noisy: bool,
    static_uavs: bool,
    sensing: f64,
    starts: Starts,
    /// Seed of the start positions and of the actions.
    draw_seed: u64,
}

fn scheme_strategy() -> impl Strategy<Value = AssociationScheme> {
    prop_oneof![
        Just(AssociationScheme::Gain),
        Just(AssociationScheme::Random),
        Just(AssociationScheme::Fixed),
    ]
}

fn starts_strategy() -> impl Strategy<Value = Starts> {
    prop_oneof![
        Just(Starts::Default),
        Just(Starts::Uniform),
        Just(Starts::Clustered),
    ]
}

/// U in 1..6, V in 0..120, short episodes, random physics within the validated ranges.
fn params_strategy(max_steps: usize) -> impl Strategy<Value = Params> {
    (
        (
            0..=i64::MAX as u64,
            1usize..6,
            0usize..120,
            5usize..max_steps,
            0.25f64..5.0,
            (400.0f64..1500.0, 400.0f64..1500.0),
            (0.0f64..=1.0, 0.0f64..=1.0),
        ),
        (
            2.0f64..40.0,
            prop_oneof![Just(3.0f64), 0.5f64..30.0],
            prop_oneof![Just(300.0f64), 170.0f64..450.0],
            prop_oneof![Just(120.0f64), 0.0f64..=360.0],
            1usize..20,
            1usize..8,
        ),
        (
            prop_oneof![Just(500.0f64), 100.0f64..900.0],
            prop_oneof![Just(16usize), 1usize..20],
            prop::bool::weighted(0.8),
            scheme_strategy(),
            any::<bool>(),
            prop::bool::weighted(0.1),
            prop_oneof![Just(3.0f64), 0.0f64..300.0],
            starts_strategy(),
            any::<u64>(),
        ),
    )
        .prop_map(
            |(
                (seed, uavs, eds, steps, dt, area, cs_frac),
                (s_max, d_safe, p_max, cone_deg, direction_steps, speed_steps),
                (r_comm, quota, three_d, scheme, noisy, static_uavs, sensing, starts, draw_seed),
            )| Params {
                seed,
                uavs,
                eds,
                steps,
                dt,
                area: [area.0, area.1],
                cs_frac: [cs_frac.0, cs_frac.1],
                s_max,
                d_safe,
                p_max,
                cone_deg,
                direction_steps,
                speed_steps,
                r_comm,
                quota,
                three_d,
                scheme,
                noisy,
                static_uavs,
                sensing,
                starts,
                draw_seed,
            },
        )
}

/// Start positions of a scenario, all pairwise at least D_safe apart.
fn start_points(p: &Params) -> Vec<[f64; 2]> {
    let mut r = rng(p.draw_seed ^ 0x5747_4152_5453);
    match p.starts {
        Starts::Default => Vec::new(),
        Starts::Uniform => loop {
            let pts: Vec<P2> = (0..p.uavs).map(|_| random_point(&mut r, p.area)).collect();
            let separated = (0..pts.len()).all(|a| {
                (a + 1..pts.len()).all(|b| mobility::uav_distance(&pts[a], &pts[b]) >= p.d_safe)
            });
            if separated {
                break pts.iter().map(|q| [q.x, q.y]).collect();
            }
        },
        Starts::Clustered => {
            let spacing = p.d_safe * r.gen_range(1.0..1.5) + 1e-6;
            let margin = spacing * (p.uavs as f64 - 1.0);
            let base = P2::new(
                r.gen_range(margin..=p.area[0] - margin),
                r.gen_range(margin..=p.area[1] - margin),
            );
            let a: f64 = r.gen_range(0.0..std::f64::consts::TAU);
            (0..p.uavs)
                .map(|k| {
                    let q = base + P2::new(a.cos(), a.sin()) * (spacing * k as f64);
                    [q.x.clamp(0.0, p.area[0]), q.y.clamp(0.0, p.area[1])]
                })
                .collect()
        }
    }
}

fn scenario(p: &Params) -> Scenario {
    let mut sc = Scenario {
        seed: p.seed,
        ..Scenario::default()
    };
    sc.area.x_max_m = p.area[0];
    sc.area.y_max_m = p.area[1];
    sc.time.steps = p.steps;
    sc.time.t_total_s = p.steps as f64 * p.dt;
    sc.uav.count = p.uavs;
    sc.uav.cs = [p.cs_frac[0] * p.area[0], p.cs_frac[1] * p.area[1]];
    sc.uav.start = start_points(p);
    sc.uav.d_safe_m = p.d_safe;
    sc.uav.s_max_mps = p.s_max;
    sc.ed.count = p.eds;
    sc.mobility.cone_deg = p.cone_deg;
    sc.mobility.direction_steps = p.direction_steps;
    sc.mobility.speed_steps = p.speed_steps;
    sc.propulsion.p_max_w = p.p_max;
    sc.association.r_comm_m = p.r_comm;
    sc.association.quota = p.quota;
    sc.association.range_distance = if p.three_d {
        DistanceKind::ThreeD
    } else {
        DistanceKind::Horizontal
    };
    sc.association.scheme = p.scheme;
    sc.observation.noisy_gains = p.noisy;
    sc.observation.sensing_radius_m = p.sensing;
    sc.ablation.static_uavs = p.static_uavs;
    sc
}

fn model(p: &Params) -> Arc<Model> {
    Arc::new(Model::new(scenario(p)).expect("the strategy draws valid scenarios"))
}

/// Every public per-step figure, as bits.
fn step_fingerprint(m: &StepMetrics) -> Vec<u64> {
    let mut f = vec![m.t as u64, m.done as u64];
    for q in &m.pos {
        f.extend([q.x.to_bits(), q.y.to_bits()]);
    }
    for x in [
        &m.speed_mps,
        &m.p_prop_w,
        &m.d_cs_m,
        &m.reward,
        &m.links.rate_bps,
        &m.links.ed_tx_power_w,
        &m.links.ed_power_w,
        &m.links.zeta,
    ] {
        f.extend(bits64(x));
    }
    for x in [&m.direction_idx, &m.speed_idx, &m.sf_idx, &m.tp_idx] {
        f.extend(x.iter().map(|&i| i as u64));
    }
    for x in [&m.links.associated, &m.links.decoded] {
        f.extend(x.iter().map(|&i| u64::from(i)));
    }
    for x in [&m.collision, &m.arrived] {
        f.extend(x.iter().map(|&b| b as u64));
    }
    f.extend([
        m.ee_sys.to_bits(),
        m.ee_global.to_bits(),
        m.team_reward.to_bits(),
    ]);
    f
}

/// What one step of an environment leaves for training: observations, state, step figures,
/// and the association.
#[derive(Debug, Clone, PartialEq)]
struct Record {
    obs: Vec<u32>,
    state: Vec<u32>,
    step: Vec<u64>,
    positions: Vec<u64>,
    association: Vec<i32>,
    summary: String,
}

fn record(env: &mut Env) -> Record {
    let pos: Vec<f64> = env.positions().iter().flat_map(|q| [q.x, q.y]).collect();
    Record {
        obs: bits32(&env.observations()),
        state: bits32(&env.state()),
        step: step_fingerprint(env.last()),
        positions: bits64(&pos),
        association: env.association().to_vec(),
        summary: format!("{:?}", env.summary()),
    }
}

/// Steps the env with `actions` from its current state, resetting it when an episode ends;
/// records the start, every step and every reset.
fn run(env: &mut Env, actions: &[Vec<Action>]) -> Vec<Record> {
    let mut out = vec![record(env)];
    for a in actions {
        env.step(a).expect("valid actions");
        out.push(record(env));
        if env.done() {
            env.reset();
            out.push(record(env));
        }
    }
    out
}

/// A record without the figures of the last step (stale right after a reset).
fn start_part(r: &Record) -> Record {
    Record {
        step: Vec::new(),
        ..r.clone()
    }
}

proptest! {
    #![proptest_config(config(64))]

    /// association::gain_based and association::random on random layouts and gains (physical,
    /// random, or from a small set to force ties).
    #[test]
    fn association_functions(
        n_u in 1usize..6,
        n_v in 0usize..120,
        h in 10.0f64..300.0,
        r_comm in 50.0f64..900.0,
        quota in 1usize..20,
        three_d in prop::bool::weighted(0.8),
        gain_mode in 0u8..3,
        seed in any::<u64>(),
    ) {
        let mut r = rng(seed);
        let area = [1000.0, 1000.0];
        let uavs: Vec<P2> = (0..n_u).map(|_| random_point(&mut r, area)).collect();
        let eds: Vec<P2> = (0..n_v).map(|_| random_point(&mut r, area)).collect();
        let cfg = AssociationCfg {
            scheme: AssociationScheme::Gain,
            r_comm_m: r_comm,
            range_distance: if three_d { DistanceKind::ThreeD } else { DistanceKind::Horizontal },
            quota,
        };
        let gains = match gain_mode {
            0 => {
                let mut g = GainMatrix::new(n_u, n_v);
                g.fill(&ChannelCfg::default(), h, &uavs, &eds);
                g
            }
            1 => GainMatrix::from_linear(
                n_u,
                n_v,
                (0..n_u * n_v).map(|_| 10f64.powf(-r.gen_range(5.0..15.0))).collect(),
            )
            .unwrap(),
            _ => GainMatrix::from_linear(
                n_u,
                n_v,
                (0..n_u * n_v).map(|_| 10f64.powi(-r.gen_range(8..11))).collect(),
            )
            .unwrap(),
        };
        // Stale buffers: the functions must reset them.
        let mut load = vec![usize::MAX / 2; n_u];
        let mut out = vec![7i32; n_v];
        association::gain_based(&cfg, h, &gains, &uavs, &eds, &mut load, &mut out).unwrap();
        check_structure(&cfg, h, &uavs, &eds, &out, Some(&load))?;
        check_gain_replay(&cfg, h, &gains, &uavs, &eds, &out)?;

        let mut load = vec![usize::MAX / 2; n_u];
        let mut out = vec![7i32; n_v];
        let mut ar = rng(seed ^ 0xA550_C1A7);
        association::random(&cfg, h, &uavs, &eds, &mut ar, &mut load, &mut out);
        check_structure(&cfg, h, &uavs, &eds, &out, Some(&load))?;
        check_random_replay(&cfg, h, &uavs, &eds, &out)?;
    }

    /// The association through Env, for each scheme, at the positions it was computed at: the
    /// current ones (gain, random), the start positions (fixed, which then never changes); the
    /// links of a step use the association of its start, and count its EDs.
    #[test]
    fn association_through_env(p in params_strategy(30), k_frac in 0.0f64..=1.0) {
        let m = model(&p);
        let sc = &m.scenario;
        let cfg = &sc.association;
        let h = sc.uav.altitude_m;
        let mut env = Env::new(Arc::clone(&m), p.draw_seed % 8);
        let t0_assoc = env.association().to_vec();
        check_structure(cfg, h, &m.starts, &m.eds, &t0_assoc, None)?;
        match cfg.scheme {
            AssociationScheme::Gain | AssociationScheme::Fixed => {
                check_gain_replay(cfg, h, env.gains(), &m.starts, &m.eds, &t0_assoc)?;
            }
            AssociationScheme::Random => {
                check_random_replay(cfg, h, &m.starts, &m.eds, &t0_assoc)?;
            }
        }
        let mut r = rng(p.draw_seed);
        let k = 1 + ((m.steps() - 1) as f64 * k_frac) as usize;
        for _ in 0..k {
            let before = env.association().to_vec();
            let a = random_actions(&mut r, m.actions.nvec, m.n_uavs());
            let last = env.step(&a).unwrap().clone();
            prop_assert_eq!(env.association_used(), &before[..], "links used another association");
            for u in 0..m.n_uavs() {
                let n = before.iter().filter(|&&x| x == u as i32).count();
                prop_assert_eq!(last.links.associated[u] as usize, n, "UAV {} link count", u);
            }
            let g = env.gains().clone();
            let assoc = env.association();
            match cfg.scheme {
                AssociationScheme::Gain => {
                    check_structure(cfg, h, env.positions(), &m.eds, assoc, None)?;
                    check_gain_replay(cfg, h, &g, env.positions(), &m.eds, assoc)?;
                }
                AssociationScheme::Random => {
                    check_structure(cfg, h, env.positions(), &m.eds, assoc, None)?;
                    check_random_replay(cfg, h, env.positions(), &m.eds, assoc)?;
                }
                AssociationScheme::Fixed => {
                    prop_assert_eq!(assoc, &t0_assoc[..], "the fixed association changed");
                }
            }
        }
    }

    /// Mobility constraints over whole or partial episodes: inside the area, applied speed at
    /// most S_max, propulsion power of the applied speed at most P_max (and equal to the power
    /// of that speed), displacement at most (applied speed) dt <= S_max dt, and, from starts at
    /// least D_safe apart, never two UAVs closer than D_safe.
    #[test]
    fn mobility_constraints(p in params_strategy(40), k_frac in 0.0f64..=1.5) {
        let m = model(&p);
        let sc = &m.scenario;
        let n = m.n_uavs();
        let (x_max, y_max) = (sc.area.x_max_m, sc.area.y_max_m);
        let (s_max, p_max, d_safe, dt) =
            (sc.uav.s_max_mps, sc.propulsion.p_max_w, sc.uav.d_safe_m, sc.dt());
        for a in 0..n {
            for b in a + 1..n {
                prop_assume!(mobility::uav_distance(&m.starts[a], &m.starts[b]) >= d_safe);
            }
        }
        let mut env = Env::new(Arc::clone(&m), 0);
        let mut r = rng(p.draw_seed);
        // k_frac > 1: a whole episode and part of the next.
        let k = 1 + ((m.steps() - 1) as f64 * k_frac) as usize;
        let check_positions = |pos: &[P2]| -> Result<(), TestCaseError> {
            for (u, q) in pos.iter().enumerate() {
                prop_assert!(
                    (0.0..=x_max).contains(&q.x) && (0.0..=y_max).contains(&q.y),
                    "UAV {} at ({}, {}) left the area {} x {}", u, q.x, q.y, x_max, y_max
                );
            }
            for a in 0..pos.len() {
                for b in a + 1..pos.len() {
                    let d = mobility::uav_distance(&pos[a], &pos[b]);
                    prop_assert!(d >= d_safe, "UAVs {} and {} are {} m apart < D_safe {}", a, b, d, d_safe);
                }
            }
            Ok(())
        };
        check_positions(env.positions())?;
        for step in 0..k {
            let a = random_actions(&mut r, m.actions.nvec, n);
            let before = env.positions().to_vec();
            let last = env.step(&a).unwrap().clone();
            prop_assert_eq!(&last.pos, &before);
            let after = env.positions().to_vec();
            check_positions(&after)?;
            for u in 0..n {
                let s = last.speed_mps[u];
                prop_assert!(s <= s_max + 1e-9, "step {} UAV {}: speed {} > S_max {}", step, u, s, s_max);
                prop_assert!(s <= m.mobility.speeds_mps[a[u].speed], "UAV {} flew faster than asked", u);
                prop_assert!(
                    last.p_prop_w[u] <= p_max,
                    "step {} UAV {}: P_prop {} > P_max {}", step, u, last.p_prop_w[u], p_max
                );
                prop_assert_eq!(
                    last.p_prop_w[u].to_bits(),
                    glo_model::propulsion::power(&sc.propulsion, s).to_bits()
                );
                prop_assert_eq!(env.propulsion_power()[u].to_bits(), last.p_prop_w[u].to_bits());
                let moved = (after[u] - before[u]).norm();
                prop_assert!(
                    moved <= s * dt + 1e-9 && moved <= s_max * dt + 1e-9,
                    "step {} UAV {}: moved {} m, speed {} m/s, dt {} s", step, u, moved, s, dt
                );
                if sc.ablation.static_uavs {
                    prop_assert_eq!(moved, 0.0);
                }
            }
            if env.done() {
                env.reset();
                check_positions(env.positions())?;
            }
        }
    }
}

proptest! {
    #![proptest_config(config(32))]

    /// The same scenario, seed and actions give bit-identical episodes (observations, state,
    /// per-step figures, summaries), from two separately compiled models and after resetting to
    /// the same episode; different seeds give different ED layouts.
    #[test]
    fn determinism(p in params_strategy(20), env_index in 0u64..4, other_seed in 0..=i64::MAX as u64) {
        let a = model(&p);
        let b = model(&p);
        prop_assert_eq!(&*a, &*b);
        let t_max = a.steps();
        let mut r = rng(p.draw_seed);
        let actions: Vec<Vec<Action>> = (0..t_max + 3)
            .map(|_| random_actions(&mut r, a.actions.nvec, a.n_uavs()))
            .collect();
        let mut ea = Env::new(Arc::clone(&a), env_index);
        let mut eb = Env::new(Arc::clone(&b), env_index);
        let ra = run(&mut ea, &actions);
        let rb = run(&mut eb, &actions);
        prop_assert!(ra == rb, "two runs of one scenario differ");
        // ra: start of episode 0, its T steps, start of episode 1, 3 steps.
        prop_assert_eq!(ra.len(), t_max + 5);
        // The same env replays its episode 0 after reset_to(0).
        ea.reset_to(0);
        let rc = run(&mut ea, &actions);
        prop_assert!(start_part(&ra[0]) == start_part(&rc[0]), "start after reset_to(0) differs");
        prop_assert!(ra[1..] == rc[1..], "episode 0 replayed after reset_to(0) differs");
        // Episode 1 is the same reached through episode 0 or straight from reset_to(1): nothing
        // leaks across the boundary.
        let mut ed = Env::new(Arc::clone(&a), env_index);
        ed.reset_to(1);
        let rd = run(&mut ed, &actions[t_max..]);
        prop_assert!(
            start_part(&ra[t_max + 1]) == start_part(&rd[0]),
            "start of episode 1 depends on how it was reached"
        );
        prop_assert!(ra[t_max + 2..] == rd[1..], "episode 1 depends on how it was reached");
        prop_assert_eq!(ed.summary().steps, 3);
        prop_assert_eq!(ed.t(), 3);

        if p.eds > 0 && other_seed != p.seed {
            let mut sc = scenario(&p);
            sc.seed = other_seed;
            let c = Model::new(sc).unwrap();
            prop_assert_ne!(&a.eds, &c.eds, "seeds {} and {} place the EDs alike", p.seed, other_seed);
            prop_assert!(a.eds.iter().zip(&c.eds).all(|(x, y)| x != y));
        }
    }

    /// Algorithm 1 ranking by distance (what the step does under the default channel) gives
    /// the assignment of ranking by the full gain matrix, on lattices where many UAVs are at
    /// exactly the same distance from an ED (ties broken by gain, then index) and with UAVs
    /// nudged by a relative 1e-12 (near ties inside the margin).
    #[test]
    fn alg1_by_distance_equals_by_gains(
        uav_cells in prop::collection::vec((0u32..9, 0u32..9), 1..12),
        ed_cells in prop::collection::vec((0u32..9, 0u32..9), 0..120),
        nudge in prop::collection::vec(any::<bool>(), 12),
        quota in 1usize..6,
        r_comm in prop_oneof![Just(500.0f64), 150.0f64..800.0],
        three_d in any::<bool>(),
        down in prop::collection::vec(prop::bool::weighted(0.2), 12),
    ) {
        let ch = ChannelCfg::default();
        let h = 150.0;
        prop_assert!(glo_model::channel::gain_falls_with_distance(&ch, h));
        let uavs: Vec<P2> = uav_cells
            .iter()
            .enumerate()
            .map(|(k, &(i, j))| {
                let x = f64::from(i) * 100.0 * if nudge[k] { 1.0 + 1e-12 } else { 1.0 };
                P2::new(x, f64::from(j) * 100.0)
            })
            .collect();
        let eds: Vec<P2> = ed_cells
            .iter()
            .map(|&(i, j)| P2::new(f64::from(i) * 100.0 + 50.0, f64::from(j) * 100.0))
            .collect();
        let cfg = AssociationCfg {
            quota,
            r_comm_m: r_comm,
            range_distance: if three_d { DistanceKind::ThreeD } else { DistanceKind::Horizontal },
            ..AssociationCfg::default()
        };
        let up: Vec<bool> = down[..uavs.len()].iter().map(|d| !d).collect();
        let mut full = GainMatrix::new(uavs.len(), eds.len());
        full.fill(&ch, h, &uavs, &eds);
        let (mut load_a, mut out_a) = (vec![0; uavs.len()], vec![0; eds.len()]);
        association::gain_based_among(&cfg, h, &full, &uavs, &eds, Some(&up), &mut load_a, &mut out_a)
            .unwrap();
        let (mut load_b, mut out_b) = (vec![0; uavs.len()], vec![0; eds.len()]);
        let mut asked = 0usize;
        association::gain_based_with(
            &cfg, h, &uavs, &eds, Some(&up), &mut load_b, &mut out_b,
            association::Ranking::Distance { altitude_m: h },
            |u, v| { asked += 1; full.get_db(u, v) },
        );
        prop_assert_eq!(&out_b, &out_a);
        prop_assert_eq!(&load_b, &load_a);
        prop_assert!(asked <= uavs.len() * eds.len());
    }

    /// The step computes only the gains Algorithm 1 compares and those of associated EDs;
    /// every entry asked for later (`gain_db`, the state, `gains`) equals the full matrix
    /// computed at the same positions by `GainMatrix::fill`, bit for bit, at every step, and
    /// the observations and the state are the same before and after the matrix is completed.
    #[test]
    fn lazy_gains_equal_the_full_matrix(
        p in params_strategy(12),
        n_v in 0usize..400,
    ) {
        let mut p = p;
        p.eds = n_v;
        let m = model(&p);
        let mut r = rng(p.draw_seed);
        let mut env = Env::new(Arc::clone(&m), 0);
        let (od, sd) = (m.obs.dim() * m.n_uavs(), m.state.dim());
        loop {
            let mut full = GainMatrix::new(m.n_uavs(), m.n_eds());
            full.fill(&m.scenario.channel, m.scenario.uav.altitude_m, env.positions(), &m.eds);
            for u in 0..m.n_uavs() {
                for v in 0..m.n_eds() {
                    prop_assert_eq!(
                        env.gain_db(u, v).to_bits(),
                        full.get_db(u, v).to_bits(),
                        "t {} G[{},{}]", env.t(), u, v
                    );
                }
            }
            let (mut obs, mut state) = (vec![0f32; od], vec![0f32; sd]);
            let mut done = env.clone();
            done.gains();
            let (mut obs_full, mut state_full) = (vec![0f32; od], vec![0f32; sd]);
            env.clone().write_observations(&mut obs);
            done.write_observations(&mut obs_full);
            // On a copy: the stepped environment never has its matrix completed, so each step
            // runs on the entries the step itself computed (and those kept for UAVs at rest).
            env.clone().write_state(&mut state);
            done.write_state(&mut state_full);
            prop_assert_eq!(bits32(&obs), bits32(&obs_full), "t {} observations", env.t());
            prop_assert_eq!(bits32(&state), bits32(&state_full), "t {} state", env.t());
            prop_assert_eq!(bits64(&done.gains().db), bits64(&full.db), "t {} gains()", env.t());
            if env.done() {
                break;
            }
            env.step(&random_actions(&mut r, m.actions.nvec, m.n_uavs())).unwrap();
        }
    }

    /// BatchEnv::new(model, n) equals n separate Env::new(model, i) stepped with the same
    /// actions, bit for bit, across episode boundaries (auto-reset); step_flat with flattened
    /// actions and step with Action values equal step_multi.
    #[test]
    fn batch_equals_single(
        n_u in 1usize..6,
        n_v in 0usize..80,
        steps in 5usize..20,
        n in 1usize..5,
        // TOML integers are i64: `--set seed=` takes no larger seed.
        seed in 0u64..=i64::MAX as u64,
        scheme in scheme_strategy(),
        noisy in any::<bool>(),
        actions_seed in any::<u64>(),
        extra in 0usize..10,
    ) {
        let scheme = match scheme {
            AssociationScheme::Gain => "gain",
            AssociationScheme::Random => "random",
            AssociationScheme::Fixed => "fixed",
        };
        let sc = Scenario::default()
            .with_overrides(&[
                format!("seed={seed}"),
                format!("uav.count={n_u}"),
                format!("ed.count={n_v}"),
                format!("time.steps={steps}"),
                format!("time.t_total_s={}", steps as f64 * 2.0),
                format!("association.scheme=\"{scheme}\""),
                format!("observation.noisy_gains={noisy}"),
                "association.quota=6".to_string(),
                "observation.sensing_radius_m=200".to_string(),
            ])
            .unwrap();
        let m = Arc::new(Model::new(sc).unwrap());
        let (od, sd) = (m.obs.dim(), m.state.dim());
        let space = m.actions;
        let mut multi = BatchEnv::new(Arc::clone(&m), n);
        let mut flat = BatchEnv::new(Arc::clone(&m), n);
        let mut plain = BatchEnv::new(Arc::clone(&m), n);
        let mut singles: Vec<Env> = (0..n).map(|i| Env::new(Arc::clone(&m), i as u64)).collect();
        let mut obs = vec![0f32; n_u * od];
        let mut state = vec![0f32; sd];
        // Same write pattern as the batch: once at construction, then after every step.
        let mut check_obs = |singles: &mut [Env], b: &BatchEnv| -> Result<(), TestCaseError> {
            for (i, e) in singles.iter_mut().enumerate() {
                e.write_observations(&mut obs);
                e.write_state(&mut state);
                prop_assert_eq!(bits32(&b.obs[i * n_u * od..(i + 1) * n_u * od]), bits32(&obs), "env {} obs", i);
                prop_assert_eq!(bits32(&b.state[i * sd..(i + 1) * sd]), bits32(&state), "env {} state", i);
            }
            Ok(())
        };
        check_obs(&mut singles, &multi)?;
        let mut r = rng(actions_seed);
        let mut boundaries = 0;
        for step in 0..2 * steps + extra {
            let actions = random_actions(&mut r, space.nvec, n * n_u);
            let multi_idx: Vec<i64> = actions
                .iter()
                .flat_map(|a| [a.direction, a.speed, a.sf, a.tp].map(|x| x as i64))
                .collect();
            let flat_idx: Vec<i64> = actions.iter().map(|a| space.flatten(a) as i64).collect();
            multi.step_multi(&multi_idx).unwrap();
            flat.step_flat(&flat_idx).unwrap();
            plain.step(&actions).unwrap();
            for (i, e) in singles.iter_mut().enumerate() {
                let s = e.step(&actions[i * n_u..(i + 1) * n_u]).unwrap().clone();
                let rr = i * n_u..(i + 1) * n_u;
                let f32s: Vec<f32> = s.reward.iter().map(|&x| x as f32).collect();
                prop_assert_eq!(bits32(&multi.reward[rr.clone()]), bits32(&f32s), "step {} env {} reward", step, i);
                prop_assert_eq!(multi.team_reward[i].to_bits(), (s.team_reward as f32).to_bits());
                prop_assert_eq!(multi.done[i], s.done);
                prop_assert_eq!(multi.ee_sys[i].to_bits(), s.ee_sys.to_bits());
                prop_assert_eq!(multi.ee_global[i].to_bits(), s.ee_global.to_bits());
                prop_assert_eq!(bits64(&multi.rate_bps[rr.clone()]), bits64(&s.links.rate_bps));
                prop_assert_eq!(bits64(&multi.ed_power_w[rr.clone()]), bits64(&s.links.ed_power_w));
                prop_assert_eq!(bits64(&multi.ed_tx_power_w[rr.clone()]), bits64(&s.links.ed_tx_power_w));
                prop_assert_eq!(&multi.associated[rr.clone()], &s.links.associated[..]);
                prop_assert_eq!(&multi.decoded[rr.clone()], &s.links.decoded[..]);
                prop_assert_eq!(bits64(&multi.p_prop_w[rr.clone()]), bits64(&s.p_prop_w));
                prop_assert_eq!(&multi.collision[rr.clone()], &s.collision[..]);
                prop_assert_eq!(bits64(&multi.d_cs_m[rr.clone()]), bits64(&s.d_cs_m));
                if s.done {
                    boundaries += 1;
                    let sum = e.summary();
                    // Every field, bit for bit (Debug prints f64 exactly), and so every metric.
                    prop_assert_eq!(format!("{:?}", multi.finals[i]), format!("{sum:?}"));
                    prop_assert_eq!(multi.finals[i].metrics().count(), EPISODE_METRICS.len());
                    e.reset();
                }
                let be = &multi.envs()[i];
                prop_assert_eq!(be.episode(), e.episode());
                prop_assert_eq!(be.t(), e.t());
                prop_assert_eq!(multi.episodes_done[i], e.episode());
            }
            check_obs(&mut singles, &multi)?;
            // The three ways of passing actions leave identical batches.
            let dm = format!("{multi:?}");
            prop_assert!(dm == format!("{flat:?}"), "step {}: step_flat differs from step_multi", step);
            prop_assert!(dm == format!("{plain:?}"), "step {}: step differs from step_multi", step);
        }
        prop_assert!(boundaries >= 2 * n, "only {} episode ends", boundaries);
    }
}

/// A gain that is not finite and positive is refused, naming the entry.
#[test]
fn gain_based_refuses_bad_gains() {
    let cfg = AssociationCfg::default();
    let uavs = [P2::new(0.0, 0.0), P2::new(10.0, 0.0)];
    let eds = [P2::new(5.0, 5.0)];
    for bad in [f64::NAN, 0.0, -1.0, f64::INFINITY] {
        let gains = GainMatrix {
            n_uavs: 2,
            n_eds: 1,
            // G = bad in dB: NaN, -inf or +inf.
            db: vec![-90.0, glo_model::channel::linear_to_db(bad)],
        };
        let mut load = vec![0; 2];
        let mut out = vec![0; 1];
        let e = association::gain_based(&cfg, 150.0, &gains, &uavs, &eds, &mut load, &mut out);
        assert!(
            matches!(e, Err(glo_model::ModelError::BadGain { uav: 1, ed: 0, .. })),
            "{bad}: {e:?}"
        );
    }
}

/// A scenario that validates also serialises: `Scenario::seed` is a u64 but TOML integers are
/// i64, so validation refuses seeds above i64::MAX (they used to pass and then panic in
/// `to_table`).
#[test]
fn every_valid_seed_serialises() {
    // TOML integers are i64: seeds up to i64::MAX validate and round-trip, larger ones are
    // refused by validation (naming the key) instead of panicking on serialisation.
    for seed in [0, 1, i64::MAX as u64] {
        let sc = Scenario {
            seed,
            ..Scenario::default()
        };
        assert!(sc.validate().is_ok());
        let back = sc
            .with_overrides::<&str>(&[])
            .expect("a valid scenario round-trips");
        assert_eq!(back, sc, "seed {seed}");
    }
    for seed in [1u64 << 63, u64::MAX] {
        let sc = Scenario {
            seed,
            ..Scenario::default()
        };
        let err = sc.validate().expect_err("seed beyond i64::MAX").to_string();
        assert!(err.contains("`seed`"), "{err}");
    }
}

/// The SF/TP lookups: SF exact, TP within `TP_DBM_TOLERANCE` dBm, `None` outside the table; the
/// ablation's fixed values are checked with the same lookups.
#[test]
fn sf_tp_lookups() {
    use glo_model::config::{sf_index, tp_index, TP_DBM_TOLERANCE};
    let sc = Scenario::default();
    let (sfs, tps) = (&sc.lora.spreading_factors, &sc.lora.tp_dbm);
    for (i, &s) in sfs.iter().enumerate() {
        assert_eq!(sf_index(sfs, s), Some(i));
    }
    assert_eq!(sf_index(sfs, 6), None);
    assert_eq!(sf_index(sfs, 13), None);
    for (i, &p) in tps.iter().enumerate() {
        assert_eq!(tp_index(tps, p), Some(i));
        assert_eq!(tp_index(tps, p + 0.5 * TP_DBM_TOLERANCE), Some(i));
        assert_eq!(tp_index(tps, p - 0.5 * TP_DBM_TOLERANCE), Some(i));
        assert_eq!(tp_index(tps, p + 1e-6), None);
    }
    assert_eq!(tp_index(tps, f64::NAN), None);
    assert_eq!(tp_index(tps, 3.0), None);
    let mut bad = Scenario::default();
    bad.ablation.fixed_tp_dbm = 8.0 + 1e-6;
    let err = bad.validate().expect_err("8 + 1e-6 dBm").to_string();
    assert!(err.contains("ablation.fixed_tp_dbm"), "{err}");
    let mut near = Scenario::default();
    near.ablation.fixed_tp_dbm = 8.0 + 0.5 * TP_DBM_TOLERANCE;
    let m = Model::new(near).expect("within the tolerance");
    assert_eq!(m.fixed_tp_idx, 2);
}

/// Each episode metric reads the `EpisodeSummary` field of its name (checked through the
/// summary's serialised form, so the table and the struct cannot drift apart), and the names
/// are distinct.
#[test]
fn episode_metrics_name_their_fields() {
    use glo_model::{EpisodeSummary, MetricValue};
    let sum = EpisodeSummary {
        ee_mbit_per_j: 1.5,
        ee_sys_sum_bit_per_j: 2.5,
        ee_global_mbit_per_j: 3.5,
        ed_tx_power_w: 4.5,
        associated_mean: 5.5,
        decoded_mean: 6.5,
        associated_mean_per_uav: vec![7.5],
        reward_sum: 8.5,
        collisions: 9,
        outside_area: 12,
        arrived: 10,
        steps: 11,
        final_d_cs_m: vec![13.5],
        arrival_step: vec![Some(14)],
        guard_steps: vec![15],
    };
    let table = toml::Table::try_from(&sum).expect("a summary serialises");
    let mut names: Vec<&str> = Vec::new();
    for (name, v) in sum.metrics() {
        let field = table
            .get(name)
            .unwrap_or_else(|| panic!("{name}: no such field"));
        match v {
            MetricValue::Real(x) => assert_eq!(field.as_float(), Some(x), "{name}"),
            MetricValue::Count(n) => assert_eq!(field.as_integer(), Some(n as i64), "{name}"),
        }
        assert!(!names.contains(&name), "{name} twice");
        names.push(name);
    }
    assert_eq!(names.len(), EPISODE_METRICS.len());
}

/// The environment computes through the tested one-line functions: its UAVs start at
/// `propulsion::hover_power` (bit for bit), and each linear gain it uses is
/// `channel::gain_from_path_loss` of `channel::path_loss_db` at that UAV-ED distance.
#[test]
fn env_uses_hover_power_and_gain_from_path_loss() {
    use glo_model::{channel, propulsion};
    let model = Arc::new(Model::new(Scenario::default()).expect("default scenario"));
    let mut env = Env::new(Arc::clone(&model), 0);
    env.reset_to(0);
    let hover = propulsion::hover_power(&model.scenario.propulsion);
    assert_eq!(hover.to_bits(), model.mobility.power_w[0].to_bits());
    for &p in env.propulsion_power() {
        assert_eq!(p.to_bits(), hover.to_bits());
    }
    let h = model.scenario.uav.altitude_m;
    let g = env.gains().clone();
    for (u, q) in env.positions().iter().enumerate() {
        for (v, e) in model.eds.iter().enumerate() {
            let want = channel::gain_from_path_loss(channel::path_loss_db(
                &model.scenario.channel,
                h,
                (q - e).norm(),
            ));
            let got = g.get(u, v);
            assert!(
                (got - want).abs() <= 1e-12 * want,
                "G[{u},{v}] = {got:e}, want {want:e}"
            );
        }
    }
}

/// `Scenario::from_value` reads any serde value of the TOML's shape (here the scenario's own
/// table, and a partial map) as `from_toml_str` reads the text, and refuses what TOML cannot
/// hold (a unit, as a JSON `null` serialises), naming the origin.
#[test]
fn scenario_from_value() {
    use std::collections::BTreeMap;
    let mut sc = Scenario {
        seed: 77,
        ..Scenario::default()
    };
    sc.lora.tp_dbm = vec![2.0, 8.0, 14.0];
    let back = Scenario::from_value(&sc.to_table(), "the table").expect("its own table");
    assert_eq!(back, sc);
    let partial: BTreeMap<&str, u64> = [("seed", 5)].into();
    assert_eq!(Scenario::from_value(&partial, "seed only").unwrap().seed, 5);
    let null: BTreeMap<&str, ()> = [("seed", ())].into();
    let err = Scenario::from_value(&null, "a card")
        .expect_err("a null")
        .to_string();
    assert!(err.contains("a card"), "{err}");
    let unknown: BTreeMap<&str, u64> = [("sede", 5)].into();
    let err = Scenario::from_value(&unknown, "a card")
        .expect_err("unknown key")
        .to_string();
    assert!(err.contains("sede") && err.contains("a card"), "{err}");
}

/// `BatchEnv` on 2 or 3 threads gives the buffers of 1 thread, bit for bit, across episode
/// boundaries; 0 threads is refused.
#[test]
fn batch_on_threads_equals_one_thread() {
    let sc = Scenario::default()
        .with_overrides(&[
            "uav.count=3",
            "ed.count=90",
            "time.steps=7",
            "time.t_total_s=3.5",
        ])
        .unwrap();
    let m = Arc::new(Model::new(sc).unwrap());
    let n = 5;
    let mut r = rng(11);
    let actions: Vec<Vec<Action>> = (0..20)
        .map(|_| random_actions(&mut r, m.actions.nvec, n * m.n_uavs()))
        .collect();
    let run = |threads: usize| {
        let mut b = BatchEnv::new(Arc::clone(&m), n);
        b.set_threads(threads).unwrap();
        assert_eq!(b.threads(), threads);
        let mut seen = Vec::new();
        for a in &actions {
            b.step(a).unwrap();
            seen.push((
                bits32(&b.obs),
                bits32(&b.state),
                bits32(&b.reward),
                bits64(&b.ee_sys),
                b.done.clone(),
                format!("{:?}", b.finals),
            ));
        }
        seen
    };
    let one = run(1);
    assert_eq!(run(2), one);
    assert_eq!(run(3), one);
    let mut b = BatchEnv::new(Arc::clone(&m), n);
    assert!(b.set_threads(0).is_err());
}

proptest! {
    #![proptest_config(config(24))]

    /// A batch with a layout schedule equals, episode by episode, environment 0 of the scenario
    /// with that episode's seed (what `glo episode --seed S` flies), bit for bit, across the
    /// automatic resets: fresh layouts (base + k n + i) and cycles (seeds[(k n + i) mod len]),
    /// on one thread or two.
    #[test]
    fn layout_batch_equals_single_layouts(
        n_u in 1usize..4,
        n_v in 0usize..40,
        steps in 3usize..8,
        n in 1usize..5,
        base in 0u64..1_000_000_000,
        cycle in proptest::collection::vec(0u64..1_000_000, 0..4),
        threads in 1usize..3,
        actions_seed in any::<u64>(),
    ) {
        let sc = Scenario::default()
            .with_overrides(&[
                format!("uav.count={n_u}"),
                format!("ed.count={n_v}"),
                format!("time.steps={steps}"),
                format!("time.t_total_s={}", steps as f64 * 2.0),
            ])
            .unwrap();
        let m = Arc::new(Model::new(sc.clone()).unwrap());
        let schedule = if cycle.is_empty() {
            glo_model::LayoutSchedule::Fresh { base }
        } else {
            glo_model::LayoutSchedule::Cycle(cycle.clone())
        };
        let mut b = BatchEnv::with_layouts(Arc::clone(&m), n, schedule.clone()).unwrap();
        b.set_threads(threads).unwrap();
        let (od, sd) = (m.obs.dim(), m.state.dim());
        let mut obs = vec![0f32; n_u * od];
        let mut state = vec![0f32; sd];
        let mut r = rng(actions_seed);
        for k in 0..3u64 {
            let mut singles: Vec<Env> = (0..n)
                .map(|i| {
                    let seed = match &schedule {
                        glo_model::LayoutSchedule::Fresh { base } => base + k * n as u64 + i as u64,
                        glo_model::LayoutSchedule::Cycle(c) => c[((k * n as u64 + i as u64) % c.len() as u64) as usize],
                    };
                    prop_assert_eq!(schedule.seed(i, k, n), seed);
                    let mut s = sc.clone();
                    s.seed = seed;
                    Ok(Env::new(Arc::new(Model::new(s).unwrap()), 0))
                })
                .collect::<Result<_, TestCaseError>>()?;
            for t in 0..steps {
                for (i, e) in singles.iter_mut().enumerate() {
                    e.write_observations(&mut obs);
                    e.write_state(&mut state);
                    prop_assert_eq!(bits32(&b.obs[i * n_u * od..(i + 1) * n_u * od]), bits32(&obs), "round {} step {} env {} obs", k, t, i);
                    prop_assert_eq!(bits32(&b.state[i * sd..(i + 1) * sd]), bits32(&state), "round {} step {} env {} state", k, t, i);
                }
                let actions = random_actions(&mut r, m.actions.nvec, n * n_u);
                b.step(&actions).unwrap();
                for (i, e) in singles.iter_mut().enumerate() {
                    let s = e.step(&actions[i * n_u..(i + 1) * n_u]).unwrap().clone();
                    let f32s: Vec<f32> = s.reward.iter().map(|&x| x as f32).collect();
                    prop_assert_eq!(bits32(&b.reward[i * n_u..(i + 1) * n_u]), bits32(&f32s));
                    prop_assert_eq!(b.done[i], s.done);
                    prop_assert_eq!(b.done[i], t + 1 == steps);
                    if s.done {
                        prop_assert_eq!(format!("{:?}", b.finals[i]), format!("{:?}", e.summary()));
                        prop_assert_eq!(b.episodes_done[i], k + 1);
                    }
                }
            }
        }
    }
}

#[test]
fn an_empty_layout_cycle_is_refused_by_name() {
    let m = Arc::new(Model::new(Scenario::default()).unwrap());
    let e = BatchEnv::with_layouts(m, 2, glo_model::LayoutSchedule::Cycle(vec![])).unwrap_err();
    assert!(
        e.to_string().contains("cycle of layout seeds is empty"),
        "{e}"
    );
}
