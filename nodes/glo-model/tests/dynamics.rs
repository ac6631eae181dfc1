//! Vehicle dynamics in the model (reading 18, issue 25): the `[dynamics]` scenario section, the
//! step with dynamics as the flown step, the return guard, randomised dynamics for robust
//! training, and the summary's per-UAV ends.

// Per-UAV quantities live in parallel arrays indexed by u; index loops read best there.
#![allow(clippy::needless_range_loop)]

use std::sync::Arc;

use glo_model::dynamics::{DynamicsCfg, DynamicsKind, Multicopter};
use glo_model::env::episode_dynamics;
use glo_model::episode::run_episode;
use glo_model::nalgebra::Vector2;
use glo_model::policy::{builtin_agents, AgentPolicy};
use glo_model::{Action, BuiltinPolicy, Env, FlownStep, Model, Scenario};

fn scenario(sets: &[String], dynamics: &str, seed: u64) -> Scenario {
    let mut sc = Scenario::default().with_overrides(sets).unwrap();
    sc.dynamics = DynamicsCfg::preset(dynamics, seed).unwrap();
    sc
}

fn sets(xs: &[&str]) -> Vec<String> {
    xs.iter().map(|s| s.to_string()).collect()
}

/// Hovers where it starts (speed 0), the worst a policy can do about coming home.
struct Hover;
impl AgentPolicy for Hover {
    fn name(&self) -> &'static str {
        "hover"
    }
    fn reset(&mut self, _episode: u64) {}
    fn act(&mut self, _obs: &[f32]) -> Action {
        Action {
            direction: 8,
            speed: 0,
            sf: 0,
            tp: 0,
        }
    }
}

/// A step with dynamics is the flown step at the positions its vehicles report: a second
/// environment driven by `step_flown` with independently flown `Multicopter`s (each flying dt
/// towards the move's end point from the reported position, as a gateway commands it, with the
/// move's displacement / dt as velocity feed-forward unless the scenario turns it off) ends every
/// step in the same state, bit for bit.
#[test]
fn a_step_with_dynamics_is_the_flown_step_of_its_vehicles() {
    for (preset, ff) in [("mild", true), ("rough", true), ("mild", false)] {
        let mut sc = scenario(
            &sets(&["uav.count=3", "ed.count=40", "seed=5", "time.steps=80"]),
            preset,
            11,
        );
        sc.dynamics.velocity_feed_forward = ff;
        let m = Arc::new(Model::new(sc).unwrap());
        let (mut a, mut b) = (Env::new(Arc::clone(&m), 0), Env::new(Arc::clone(&m), 0));
        let cfg = m.scenario.dynamics.clone();
        let mut vehicles: Vec<Multicopter> = m
            .starts
            .iter()
            .enumerate()
            .map(|(k, p)| Multicopter::new(&cfg, k as u64, [p.x, p.y]))
            .collect();
        // q[0] is each vehicle's first report (its first noise draw), in both environments.
        for (v, q) in vehicles.iter_mut().zip(b.positions()) {
            let (p, _) = v.report();
            assert_eq!(Vector2::new(p[0], p[1]), *q);
        }
        let mut agents = builtin_agents(BuiltinPolicy::Random, &m, 0);
        let n = m.n_uavs();
        let d = m.obs.dim();
        let mut obs = vec![0.0f32; n * d];
        let dt = m.scenario.dt();
        while !a.done() {
            a.write_observations(&mut obs);
            let actions: Vec<Action> = (0..n)
                .map(|u| agents[u].act(&obs[u * d..(u + 1) * d]))
                .collect();
            let before: Vec<Vector2<f64>> = b.positions().to_vec();
            let flown: Vec<FlownStep> = (0..n)
                .map(|u| {
                    let sp =
                        m.mobility
                            .setpoint(&before[u], actions[u].direction, actions[u].speed);
                    let v = ff.then(|| [(sp.x - before[u].x) / dt, (sp.y - before[u].y) / dt]);
                    vehicles[u].fly([sp.x, sp.y], v, dt);
                    let (p, v) = vehicles[u].report();
                    FlownStep {
                        pos: Vector2::new(p[0], p[1]),
                        speed_mps: v[0].hypot(v[1]),
                        sf: actions[u].sf,
                        tp: actions[u].tp,
                        returning: false,
                    }
                })
                .collect();
            let ma = a.step(&actions).unwrap().clone();
            let mb = b.step_flown(&flown).unwrap().clone();
            assert_eq!(a.positions(), b.positions(), "{preset} t {}", ma.t);
            assert_eq!(ma.links.rate_bps, mb.links.rate_bps);
            assert_eq!(ma.p_prop_w, mb.p_prop_w);
            assert_eq!(ma.reward, mb.reward, "{preset} t {}", ma.t);
            assert_eq!(ma.collision, mb.collision);
            assert_eq!(ma.outside_area, mb.outside_area);
        }
        assert_eq!(a.summary().ee_mbit_per_j, b.summary().ee_mbit_per_j);
        assert_eq!(a.summary().final_d_cs_m, b.summary().final_d_cs_m);
    }
}

/// `ideal` is the model's kinematics bit for bit, whatever the other dynamics keys say, and a
/// multicopter really flies otherwise (its UAVs end elsewhere).
#[test]
fn ideal_dynamics_is_the_kinematics_bit_for_bit() {
    let base = Scenario::default()
        .with_overrides(&sets(&["ed.count=30", "seed=3"]))
        .unwrap();
    let odd = Scenario::from_toml_str(
        "seed = 3\n[ed]\ncount = 30\n[dynamics]\nkind = \"ideal\"\nlag_s = 1.0\nmax_accel_mps2 = 2.0\nposition_noise_m = 3.0\nwind_mps = [5.0, 1.0]\n",
        "test",
    )
    .unwrap();
    let run = |sc: Scenario| {
        let m = Arc::new(Model::new(sc).unwrap());
        let mut env = Env::new(Arc::clone(&m), 0);
        let mut agents = builtin_agents(BuiltinPolicy::Heuristic, &m, 0);
        let mut trace = Vec::new();
        let s = run_episode(&mut env, &mut agents, 0, |e| {
            trace.push((e.positions().to_vec(), e.last().reward.clone()))
        })
        .unwrap();
        (s, trace)
    };
    let (sa, ta) = run(base.clone());
    let (sb, tb) = run(odd);
    assert_eq!(ta, tb);
    assert_eq!(sa, sb);
    let mut mild = base;
    mild.dynamics = DynamicsCfg::preset("mild", 0).unwrap();
    let (sc, _) = run(mild);
    assert_ne!(sc.final_d_cs_m, sa.final_d_cs_m);
}

/// Without the guard, a UAV that hovers is never home; with it, every UAV is home by T under
/// every dynamics, on 20 layouts, and the guard flew it there (takeover steps counted). With
/// dynamics the guard's timing is the vehicle's: the ideal-kinematics failsafe's timing is too
/// late for a mild vehicle (the failure this guard exists for).
#[test]
fn the_return_guard_brings_every_uav_home_under_every_dynamics() {
    for preset in ["ideal", "mild", "rough"] {
        let (mut home_on, mut home_off, mut takeovers) = (0, 0, 0);
        for layout in 0..20u64 {
            for guard in [false, true] {
                let sc = scenario(
                    &sets(&[
                        &format!("seed={}", 300 + layout),
                        "ed.count=20",
                        &format!("mobility.return_to_home={guard}"),
                    ]),
                    preset,
                    layout,
                );
                let m = Arc::new(Model::new(sc).unwrap());
                let mut env = Env::new(Arc::clone(&m), 0);
                let mut agents: Vec<Box<dyn AgentPolicy>> =
                    (0..m.n_uavs()).map(|_| Box::new(Hover) as _).collect();
                let s = run_episode(&mut env, &mut agents, 0, |_| {}).unwrap();
                if guard {
                    home_on += s.arrived;
                    takeovers += s.guard_steps.iter().filter(|&&g| g > 0).count();
                    assert_eq!(s.arrival_step.iter().flatten().count(), s.arrived);
                    for (u, d) in s.final_d_cs_m.iter().enumerate() {
                        assert_eq!(
                            s.arrival_step[u].is_some(),
                            *d <= m.scenario.uav.arrival_radius_m
                        );
                    }
                } else {
                    home_off += s.arrived;
                    assert!(s.guard_steps.iter().all(|&g| g == 0));
                }
            }
        }
        assert_eq!(home_off, 0, "{preset}: hovering UAVs came home alone");
        assert_eq!(
            home_on, 40,
            "{preset}: {home_on} of 40 UAVs home with the guard"
        );
        assert_eq!(takeovers, 40, "{preset}");
    }
    // The mild vehicle flies the ideal failsafe's timing too late: with its end point as the
    // setpoint and the ideal kinematics' need it is not home by T.
    let sc = scenario(
        &sets(&["seed=300", "ed.count=20", "mobility.return_to_home=true"]),
        "mild",
        0,
    );
    let m = Model::new(sc).unwrap();
    let (pos, zero) = (m.starts[0], Vector2::zeros());
    let ideal_need = m.steps_home(0, &pos, &zero, &DynamicsCfg::default());
    let mild_need = m.steps_home(0, &pos, &zero, &m.scenario.dynamics);
    assert!(
        mild_need > ideal_need,
        "mild {mild_need} vs ideal {ideal_need} steps"
    );
}

/// The predictor's need is what the vehicle then flies: a hovering UAV under the guard is home
/// within the predicted steps plus the guard's margin, and its observed time slack is
/// T - t - steps_home.
#[test]
fn the_time_slack_with_dynamics_is_the_predicted_flight_home() {
    let sc = scenario(
        &sets(&["seed=301", "ed.count=20", "mobility.return_to_home=true"]),
        "mild",
        1,
    );
    let sc = Scenario {
        observation: Scenario::default()
            .with_overrides(&sets(&[
                "observation.version=2",
                "observation.time_slack=true",
            ]))
            .unwrap()
            .observation,
        ..sc
    };
    let m = Arc::new(Model::new(sc).unwrap());
    let mut env = Env::new(Arc::clone(&m), 0);
    let n = m.n_uavs();
    let d = m.obs.dim();
    let mut obs = vec![0.0f32; n * d];
    let mut latched_at = vec![None; n];
    let mut predicted = vec![0usize; n];
    while !env.done() {
        env.write_observations(&mut obs);
        for u in 0..n {
            let need = m.steps_home(u, &env.positions()[u], &env.velocities()[u], env.dynamics());
            let slack = (m.steps() - env.t()) as f64 - need.min(m.steps()) as f64;
            let want = (slack / m.scenario.observation.slack_scale_steps).clamp(-1.0, 1.0) as f32;
            assert_eq!(obs[u * d + m.obs.slack_offset()], want, "t {}", env.t());
            if latched_at[u].is_none() {
                predicted[u] = need;
            }
        }
        let actions = vec![
            Action {
                direction: 8,
                speed: 0,
                sf: 0,
                tp: 0
            };
            n
        ];
        let t = env.t();
        let s = env.step(&actions).unwrap();
        for u in 0..n {
            if s.returning[u] && latched_at[u].is_none() {
                latched_at[u] = Some(t);
            }
        }
    }
    let s = env.summary();
    for u in 0..n {
        let (latched, arrival) = (latched_at[u].unwrap(), s.arrival_step[u].unwrap());
        let flown = arrival - latched;
        assert!(
            flown <= predicted[u] + 2,
            "uav {u}: predicted {} steps, flew {flown}",
            predicted[u]
        );
    }
}

/// Randomised dynamics: each episode's draw is within the configured ranges, the same for the
/// same (environment, episode), different across episodes, ideal in about p_ideal of them, and
/// episode 0 of environment 0 keeps the configured seed (so `glo episode` flies the stand-ins'
/// noise).
#[test]
fn randomised_dynamics_cover_their_ranges_per_episode() {
    let sc = Scenario::default()
        .with_overrides(&sets(&[
            "robust.randomize_dynamics=true",
            "dynamics.seed=9",
        ]))
        .unwrap();
    let r = &sc.robust;
    let n = 4000u64;
    let mut ideal = 0;
    let mut max_wind: f64 = 0.0;
    for e in 0..n {
        let d = episode_dynamics(&sc, e % 7, e);
        assert_eq!(d, episode_dynamics(&sc, e % 7, e));
        d.validate().unwrap();
        if d.kind == DynamicsKind::Ideal {
            ideal += 1;
            continue;
        }
        let within = |x: f64, [lo, hi]: [f64; 2]| (lo..=hi).contains(&x);
        assert!(within(d.lag_s, r.lag_s) && within(d.max_accel_mps2, r.max_accel_mps2));
        assert!(within(d.position_noise_m, r.position_noise_m) && within(d.gust_mps, r.gust_mps));
        let w = d.wind_mps[0].hypot(d.wind_mps[1]);
        assert!(within(w, [r.wind_mps[0], r.wind_mps[1] + 1e-9]));
        max_wind = max_wind.max(w);
    }
    let p = ideal as f64 / n as f64;
    let sd = (r.p_ideal * (1.0 - r.p_ideal) / n as f64).sqrt();
    assert!(
        (p - r.p_ideal).abs() < 4.0 * sd,
        "{p} ideal vs {}",
        r.p_ideal
    );
    assert!(max_wind > 0.9 * r.wind_mps[1]);
    assert_ne!(episode_dynamics(&sc, 0, 1), episode_dynamics(&sc, 0, 2));
    assert_eq!(episode_dynamics(&sc, 0, 0).seed, 9);
    assert_ne!(episode_dynamics(&sc, 0, 1).seed, 9);
    // Off: the configured dynamics in every episode, only the seed differs.
    let fixed = Scenario::default()
        .with_overrides(&sets(&["dynamics.kind=multicopter"]))
        .unwrap();
    let d = episode_dynamics(&fixed, 3, 5);
    assert_eq!(
        DynamicsCfg { seed: 0, ..d },
        DynamicsCfg {
            seed: 0,
            ..fixed.dynamics.clone()
        }
    );
}

/// Bad dynamics keys are refused with the key named.
#[test]
fn bad_dynamics_keys_name_the_key() {
    let e = Scenario::default()
        .with_overrides(&sets(&["dynamics.lag_s=-1"]))
        .unwrap_err();
    assert!(e.to_string().contains("dynamics.lag_s"), "{e}");
    let e = Scenario::default()
        .with_overrides(&sets(&["robust.lag_s=[2.0, 1.0]"]))
        .unwrap_err();
    assert!(e.to_string().contains("robust.lag_s"), "{e}");
    let e = Scenario::default()
        .with_overrides(&sets(&["robust.p_ideal=1.5"]))
        .unwrap_err();
    assert!(e.to_string().contains("robust.p_ideal"), "{e}");
}

/// `stopping_speed`: the root solves v (dt + lag) + v² / (2 a_b) = d, and a vehicle flying one
/// move at that speed (with its feed-forward) and then told to hover (a speed-0 move: the
/// setpoint where it is, no feed-forward) stops short of the target, flown by the multicopter
/// itself (which brakes at the full bound); ideal vehicles have none.
#[test]
fn a_vehicle_at_its_stopping_speed_stops_before_the_target() {
    use glo_model::dynamics::stopping_speed;
    let dt = 0.5;
    assert_eq!(
        stopping_speed(&DynamicsCfg::default(), 10.0, dt),
        f64::INFINITY
    );
    for preset in ["mild", "rough"] {
        let mut cfg = DynamicsCfg::preset(preset, 1).unwrap();
        cfg.wind_mps = [0.0, 0.0];
        let a_b = 0.5 * cfg.max_accel_mps2;
        for d in [5.0, 20.0, 60.0, 150.0] {
            let v = stopping_speed(&cfg, d, dt).min(cfg.max_speed_mps);
            if v < cfg.max_speed_mps {
                let lhs = v * (dt + cfg.lag_s) + v * v / (2.0 * a_b);
                assert!((lhs - d).abs() < 1e-9, "{preset} d {d}: {lhs}");
            }
            let mut m = Multicopter::predictor(&cfg, [0.0, 0.0], [v, 0.0]);
            m.fly([v * dt, 0.0], Some([v, 0.0]), dt);
            let mut farthest = m.position()[0];
            let hover = m.position();
            for _ in 0..40 {
                m.fly(hover, None, dt);
                farthest = farthest.max(m.position()[0]);
            }
            assert!(
                farthest <= d + 0.5,
                "{preset} d {d} v {v}: went to {farthest}"
            );
        }
    }
}
