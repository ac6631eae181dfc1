//! `Env::step_flown`: a step driven by what vehicles flew. Flown exactly where the model's own
//! moves go, at their speeds, it is the model's step; flown elsewhere, the constraints are
//! reported, not enforced.

use std::sync::Arc;

use glo_model::nalgebra::Vector2;
use glo_model::policy::builtin_agents;
use glo_model::{BuiltinPolicy, Env, FlownStep, Model, ModelError, Scenario};

fn model(sets: &[&str]) -> Arc<Model> {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Arc::new(Model::new(Scenario::default().with_overrides(&sets).unwrap()).unwrap())
}

#[test]
fn flying_the_models_moves_is_the_models_step() {
    for policy in [BuiltinPolicy::Heuristic, BuiltinPolicy::Random] {
        let m = model(&["uav.count=3", "ed.count=40", "seed=5", "time.steps=60"]);
        let (mut a, mut b) = (Env::new(Arc::clone(&m), 0), Env::new(Arc::clone(&m), 0));
        let mut agents = builtin_agents(policy, &m, 0);
        let n = m.n_uavs();
        let mut obs = vec![0.0f32; n * m.obs.dim()];
        let mut slowed = 0;
        while !a.done() {
            a.write_observations(&mut obs);
            let actions: Vec<_> = (0..n)
                .map(|u| agents[u].act(&obs[u * m.obs.dim()..(u + 1) * m.obs.dim()]))
                .collect();
            let ma = a.step(&actions).unwrap().clone();
            let flown: Vec<FlownStep> = (0..n)
                .map(|u| FlownStep {
                    pos: a.positions()[u],
                    speed_mps: ma.speed_mps[u],
                    sf: actions[u].sf,
                    tp: actions[u].tp,
                    returning: ma.returning[u],
                })
                .collect();
            let mb = b.step_flown(&flown).unwrap().clone();
            assert_eq!(mb.links.rate_bps, ma.links.rate_bps, "t {}", ma.t);
            assert_eq!(mb.ee_sys, ma.ee_sys);
            assert_eq!(mb.p_prop_w, ma.p_prop_w);
            // A flown step's D_safe flag is the distance it ended at; the model's also marks a
            // requested move it had to slow down (Algorithm 2), which a vehicle never reports.
            let d_safe = m.scenario.uav.d_safe_m;
            let p = a.positions();
            let close: Vec<bool> = (0..n)
                .map(|u| (0..n).any(|w| w != u && (p[w] - p[u]).norm() < d_safe))
                .collect();
            assert_eq!(mb.collision, close, "t {}", ma.t);
            if ma.collision == close {
                assert_eq!(mb.reward, ma.reward);
            } else {
                slowed += 1;
            }
            assert_eq!(b.association(), a.association());
            assert!(mb.outside_area.iter().all(|&o| !o));
        }
        let (sa, sb) = (a.summary(), b.summary());
        assert_eq!(sb.ee_mbit_per_j, sa.ee_mbit_per_j);
        assert_eq!(sb.ee_global_mbit_per_j, sa.ee_global_mbit_per_j);
        assert_eq!(sb.associated_mean_per_uav, sa.associated_mean_per_uav);
        assert_eq!(sb.arrived, sa.arrived);
        if slowed == 0 {
            assert_eq!(sb, sa, "{policy:?}");
        }
        // The heuristic keeps its distance; random flight is slowed at least once here.
        assert_eq!(
            slowed == 0,
            policy == BuiltinPolicy::Heuristic,
            "{policy:?}: {slowed}"
        );
    }
}

#[test]
fn constraints_of_a_flown_step_are_checks_not_clamps() {
    let m = model(&["uav.count=2", "ed.count=10", "seed=1", "time.steps=10"]);
    let mut env = Env::new(Arc::clone(&m), 0);
    // UAV 0 outside the area (x < 0); UAV 1 at 2 m from UAV 0 (D_safe is 3 m).
    let flown = [
        FlownStep {
            pos: Vector2::new(-4.0, 100.0),
            speed_mps: 12.0,
            sf: 0,
            tp: 0,
            returning: false,
        },
        FlownStep {
            pos: Vector2::new(-4.0, 102.0),
            speed_mps: 0.0,
            sf: 0,
            tp: 0,
            returning: false,
        },
    ];
    let s = env.step_flown(&flown).unwrap().clone();
    assert_eq!(env.positions()[0], Vector2::new(-4.0, 100.0), "not clipped");
    assert_eq!(s.outside_area, vec![true, true]);
    assert_eq!(s.collision, vec![true, true]);
    assert_eq!(s.speed_mps, vec![12.0, 0.0]);
    // Eq. 24 at the measured speed, worked out from Zeng et al.'s constants (reading 7):
    // P0 (1 + 3 V^2 / U_tip^2) + Pi (sqrt(1 + V^4 / (4 v0^4)) - V^2 / (2 v0^2))^(1/2)
    // + d0 rho s A V^3 / 2.
    let v: f64 = 12.0;
    let want = 79.86 * (1.0 + 3.0 * v * v / (120.0 * 120.0))
        + 88.63
            * ((1.0 + v.powi(4) / (4.0 * 4.03f64.powi(4))).sqrt() - v * v / (2.0 * 4.03 * 4.03))
                .sqrt()
        + 0.5 * 0.6 * 1.225 * 0.05 * 0.503 * v.powi(3);
    assert!(
        (s.p_prop_w[0] - want).abs() < 1e-9 * want,
        "{} vs {want}",
        s.p_prop_w[0]
    );
    let hover = 79.86 + 88.63;
    assert!((s.p_prop_w[1] - hover).abs() < 1e-9);
    assert_eq!(env.summary().outside_area, 2);
    assert_eq!(env.summary().collisions, 2);
}

#[test]
fn bad_flown_steps_are_refused_by_name() {
    let m = model(&["uav.count=2", "ed.count=10", "time.steps=10"]);
    let mut env = Env::new(Arc::clone(&m), 0);
    let ok = FlownStep {
        pos: Vector2::new(10.0, 10.0),
        speed_mps: 1.0,
        sf: 0,
        tp: 0,
        returning: false,
    };
    let nan = FlownStep {
        pos: Vector2::new(f64::NAN, 10.0),
        ..ok
    };
    assert!(matches!(
        env.step_flown(&[ok, nan]),
        Err(ModelError::BadPosition { index: 1, .. })
    ));
    let fast = FlownStep {
        speed_mps: -1.0,
        ..ok
    };
    assert!(matches!(
        env.step_flown(&[fast, ok]),
        Err(ModelError::BadSpeed { uav: 0, .. })
    ));
    let sf = FlownStep { sf: 99, ..ok };
    assert!(matches!(
        env.step_flown(&[ok, sf]),
        Err(ModelError::ActionOutOfRange { uav: 1, .. })
    ));
    assert!(matches!(
        env.step_flown(&[ok]),
        Err(ModelError::Shape { .. })
    ));
    assert_eq!(env.t(), 0, "nothing was stepped");
}
