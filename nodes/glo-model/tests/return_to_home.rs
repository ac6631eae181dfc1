//! The return-to-home failsafe (`mobility.return_to_home`, off by default) and the shared
//! steering helpers of `Mobility`.

use std::sync::Arc;

use glo_model::nalgebra::Vector2;
use glo_model::{Action, Env, Model, Scenario};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn model(sets: &[String]) -> Arc<Model> {
    Arc::new(Model::new(Scenario::default().with_overrides(sets).unwrap()).unwrap())
}

fn random_action(m: &Model, r: &mut ChaCha8Rng) -> Action {
    let [a, b, c, d] = m.actions.nvec;
    Action {
        direction: r.gen_range(0..a),
        speed: r.gen_range(0..b),
        sf: r.gen_range(0..c),
        tp: r.gen_range(0..d),
    }
}

#[test]
fn best_move_towards_the_cs_is_straight_at_the_fastest_feasible_speed() {
    let m = model(&[]);
    // From the origin, the CS (900, 900) is at 45 deg: theta = 0 (index 8 of 17) heads there, and
    // 24 m/s (index 4) is the fastest speed under P_max = 300 W (30 m/s needs 356.3 W, eq. 24).
    let (d, s) = m
        .mobility
        .best_move(&Vector2::new(0.0, 0.0), &m.mobility.cs);
    assert_eq!((d, s), (8, 4));
    // A target 1 m away: any move (>= 3 m) overshoots by more than 1 m, so hover.
    let (_, s) = m
        .mobility
        .best_move(&Vector2::new(100.0, 100.0), &Vector2::new(101.0, 100.0));
    assert_eq!(s, 0);
    // 1273 m (the diagonal to the CS) at 12 m per step: 107 steps.
    assert_eq!(
        m.mobility.steps_to(&Vector2::new(0.0, 0.0), &m.mobility.cs),
        107
    );
}

#[test]
fn end_points_lie_inside_the_arrival_radius_and_apart() {
    for u in [1usize, 2, 3, 5, 8] {
        let m = model(&[format!("uav.count={u}")]);
        assert_eq!(m.home.len(), u);
        for (i, p) in m.home.iter().enumerate() {
            assert!(
                (p - m.mobility.cs).norm() <= m.scenario.uav.arrival_radius_m,
                "U={u} home {i}"
            );
            for q in &m.home[i + 1..] {
                assert!(
                    (p - q).norm() >= 2.0 * m.scenario.uav.d_safe_m - 1e-9,
                    "U={u}"
                );
            }
        }
    }
}

#[test]
fn with_the_failsafe_every_uav_is_home_at_t_whatever_the_policy() {
    for (u, seed) in [(1usize, 1u64), (2, 2), (2, 3), (3, 4), (5, 5)] {
        let m = model(&[
            format!("uav.count={u}"),
            "mobility.return_to_home=true".into(),
            format!("seed={seed}"),
        ]);
        let mut env = Env::new(Arc::clone(&m), 0);
        let mut r = ChaCha8Rng::seed_from_u64(seed);
        let margin = m.scenario.mobility.return_margin_steps;
        let mut was_returning = vec![false; u];
        while !env.done() {
            let pos: Vec<_> = env.positions().to_vec();
            let t = env.t();
            let actions: Vec<Action> = (0..u).map(|_| random_action(&m, &mut r)).collect();
            let s = env.step(&actions).unwrap().clone();
            for k in 0..u {
                let need = m.mobility.steps_to(&pos[k], &m.home[k]);
                let left = m.steps() - t;
                if s.returning[k] && !was_returning[k] {
                    // It engages exactly when the remaining steps only just suffice.
                    assert!(
                        left <= need + margin,
                        "U={u} uav {k} engaged early at t={t}"
                    );
                }
                if !s.returning[k] {
                    assert!(
                        left > need + margin,
                        "U={u} uav {k} should have engaged at t={t}"
                    );
                    assert_eq!(
                        s.direction_idx[k], actions[k].direction,
                        "the policy's move stands"
                    );
                }
                assert!(!was_returning[k] || s.returning[k], "latched until T");
                // SF and TP remain the policy's.
                assert_eq!(s.sf_idx[k], actions[k].sf);
                assert_eq!(s.tp_idx[k], actions[k].tp);
            }
            was_returning = s.returning.clone();
        }
        assert_eq!(env.summary().arrived, u, "U={u} seed {seed}");
    }
}

#[test]
fn without_the_failsafe_the_policy_flies_every_move() {
    let m = model(&[]);
    let mut env = Env::new(Arc::clone(&m), 0);
    let hover = Action::default();
    while !env.done() {
        let s = env.step(&[hover, hover]).unwrap();
        assert!(s.returning.iter().all(|r| !r));
    }
    // Hovering at the start, nobody reaches the CS.
    assert_eq!(env.summary().arrived, 0);
}

/// `observation.home_vector` (reading 19): the CS vector block of each UAV's observation points
/// to its own landing slot, worked out here from the positions and `Model::home`, and the two
/// UAVs' slots differ; without it the block points to the CS. Nothing else in o_u changes.
#[test]
fn the_home_vector_points_each_uav_to_its_own_landing_slot() {
    let base = [
        "uav.count=2".to_string(),
        "ed.count=30".to_string(),
        "seed=3".to_string(),
    ];
    let with = model(
        &[
            base.to_vec(),
            vec!["observation.home_vector=true".to_string()],
        ]
        .concat(),
    );
    let without = model(&base);
    let (mut a, mut b) = (
        Env::new(Arc::clone(&with), 0),
        Env::new(Arc::clone(&without), 0),
    );
    let mut r = ChaCha8Rng::seed_from_u64(9);
    let d = with.obs.dim();
    assert_eq!(d, without.obs.dim());
    let o = with.obs.cs_vector_offset();
    let diagonal = 1000f64.hypot(1000.0);
    assert!((with.home[0] - with.home[1]).norm() >= 2.0 * 3.0);
    for _ in 0..50 {
        let (oa, ob) = (a.observations(), b.observations());
        for u in 0..2 {
            let (ra, rb) = (&oa[u * d..(u + 1) * d], &ob[u * d..(u + 1) * d]);
            let pos = a.positions()[u];
            for (block, target) in [(ra, with.home[u]), (rb, with.mobility.cs)] {
                let v = target - pos;
                let n = v.norm();
                let want = [(v.x / n) as f32, (v.y / n) as f32, (n / diagonal) as f32];
                assert_eq!(&block[o..o + 3], &want, "UAV {u} at {pos:?}");
            }
            assert_eq!(ra[..o], rb[..o]);
            assert_eq!(ra[o + 3..], rb[o + 3..]);
        }
        let actions: Vec<Action> = (0..2).map(|_| random_action(&with, &mut r)).collect();
        a.step(&actions).unwrap();
        b.step(&actions).unwrap();
    }
    let fields = with.obs.fields();
    assert!(fields.iter().any(|f| f.name == "home_vector"));
    assert!(!fields.iter().any(|f| f.name == "cs_vector"));
}
