//! What the node suite relies on: a gateway's setpoint (`Mobility::setpoint`) projected back onto
//! the moves (`Mobility::best_move`) is the same move, so the sim node flying setpoints follows
//! the very trajectory the environment flies for the actions; the association node's
//! `Associator`, fed the environment's gains and positions, reproduces its association; and an
//! association decided elsewhere is validated and used.

use std::sync::Arc;

use glo_model::association::{loads, Associator, UNASSOCIATED};
use glo_model::{Action, Env, Model, ModelError, Scenario};
use nalgebra::Vector2;
use proptest::prelude::*;
use proptest::test_runner::Config;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn config(cases: u32) -> Config {
    Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    }
}

fn scenario(u: usize, v: usize, seed: u64, sets: &[String]) -> Arc<Model> {
    let mut s = vec![
        format!("uav.count={u}"),
        format!("ed.count={v}"),
        format!("seed={seed}"),
    ];
    s.extend(sets.iter().cloned());
    Arc::new(Model::new(Scenario::default().with_overrides(&s).unwrap()).unwrap())
}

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

proptest! {
    #![proptest_config(config(64))]

    /// From anywhere in the area (corners and edges included), the setpoint of every move maps
    /// back to a move with the same end point, bit for bit; away from the edges (no clipping)
    /// it is the same move: the same direction and the P_max-clamped speed (any direction when
    /// hovering).
    #[test]
    fn a_setpoint_maps_back_to_its_move(
        x in prop_oneof![Just(0.0), Just(1000.0), 0.0f64..=1000.0],
        y in prop_oneof![Just(0.0), Just(1000.0), 0.0f64..=1000.0],
        p_max in prop_oneof![Just(300.0), 170.0f64..400.0],
    ) {
        let m = scenario(2, 10, 7, &[format!("propulsion.p_max_w={p_max}")]);
        let mob = &m.mobility;
        let pos = Vector2::new(x, y);
        for d in 0..mob.directions_rad.len() {
            for s in 0..mob.speeds_mps.len() {
                let target = mob.setpoint(&pos, d, s);
                let (d2, s2) = mob.best_move(&pos, &target);
                let back = mob.setpoint(&pos, d2, s2);
                prop_assert_eq!(
                    (back.x.to_bits(), back.y.to_bits()),
                    (target.x.to_bits(), target.y.to_bits()),
                    "move ({}, {}) from {:?}: setpoint {:?}, mapped to ({}, {}) ending at {:?}",
                    d, s, pos, target, d2, s2, back
                );
                let step = mob.max_feasible_speed_mps() * mob.dt_s;
                let inside = pos.x > step && pos.y > step
                    && pos.x < 1000.0 - step && pos.y < 1000.0 - step;
                let s_c = mob.clamp_speed(s);
                if inside && s_c > 0 {
                    prop_assert_eq!((d2, s2), (d, s_c));
                }
                if s_c == 0 {
                    prop_assert_eq!(s2, 0);
                }
            }
        }
    }

    /// An environment stepped with the moves recovered from setpoints (what the sim node does
    /// for its gateways) flies the episode of the actions bit for bit, with the return-to-home
    /// failsafe and the safety distance in play.
    #[test]
    fn flying_setpoints_equals_flying_actions(
        u in 1usize..5,
        v in 0usize..60,
        seed in 0u64..1000,
        rth in any::<bool>(),
        actions_seed in any::<u64>(),
    ) {
        let m = scenario(u, v, seed, &[
            "time.steps=60".into(),
            format!("mobility.return_to_home={rth}"),
        ]);
        let mut r = ChaCha8Rng::seed_from_u64(actions_seed);
        let mut a = Env::new(Arc::clone(&m), 0);
        let mut b = Env::new(Arc::clone(&m), 0);
        let mut latched = vec![false; u];
        while !a.done() {
            let acts = random_actions(&mut r, m.actions.nvec, u);
            // The gateway: failsafe, then the setpoint of its move; the sim: the move back.
            let via: Vec<Action> = (0..u)
                .map(|k| {
                    let pos = b.positions()[k];
                    let (mut d, mut s) = (acts[k].direction, acts[k].speed);
                    if let Some(ds) = m.return_to_home_move(k, &pos, b.t(), &mut latched[k]) {
                        (d, s) = ds;
                    }
                    let (d, s) = m.mobility.best_move(&pos, &m.mobility.setpoint(&pos, d, s));
                    Action { direction: d, speed: s, ..acts[k] }
                })
                .collect();
            let ma = a.step(&acts).unwrap().clone();
            let mb = b.step(&via).unwrap().clone();
            prop_assert_eq!(a.positions(), b.positions());
            prop_assert_eq!(&ma.speed_idx, &mb.speed_idx);
            prop_assert_eq!(&ma.returning, &mb.returning);
            prop_assert_eq!(&ma.collision, &mb.collision);
            prop_assert_eq!(ma.ee_sys.to_bits(), mb.ee_sys.to_bits());
            prop_assert_eq!(ma.team_reward.to_bits(), mb.team_reward.to_bits());
        }
        prop_assert_eq!(a.summary(), b.summary());
    }

    /// The association node's Associator, fed each step's gains and positions, reproduces the
    /// environment's association under every scheme (the random one draws the same stream).
    #[test]
    fn the_associator_reproduces_the_environment(
        u in 1usize..5,
        v in 0usize..80,
        seed in 0u64..1000,
        scheme in prop_oneof![Just("gain"), Just("random"), Just("fixed")],
        actions_seed in any::<u64>(),
    ) {
        let m = scenario(u, v, seed, &[
            "time.steps=40".into(),
            format!("association.scheme=\"{scheme}\""),
        ]);
        let mut r = ChaCha8Rng::seed_from_u64(actions_seed);
        let mut env = Env::new(Arc::clone(&m), 0);
        let mut node = Associator::new(&m.scenario, 0);
        let mut out = vec![UNASSOCIATED; v];
        loop {
            let g = env.gains().clone();
            node.assign(env.t(), &g, env.positions(), &m.eds, &mut out).unwrap();
            prop_assert_eq!(&out[..], env.association(), "step {}", env.t());
            if env.done() {
                break;
            }
            let acts = random_actions(&mut r, m.actions.nvec, u);
            env.step(&acts).unwrap();
        }
    }
}

#[test]
fn an_association_from_elsewhere_is_checked_and_used() {
    let m = scenario(3, 6, 7, &["association.r_comm_m=5000".into()]);
    let mut env = Env::new(Arc::clone(&m), 0);
    let wrong_len = env.override_association(&[0, 1]);
    assert!(
        matches!(
            wrong_len,
            Err(ModelError::Shape {
                expected: 6,
                got: 2,
                ..
            })
        ),
        "{wrong_len:?}"
    );
    let too_big = env.override_association(&[0, 1, 2, 3, 0, 0]);
    assert!(
        matches!(
            too_big,
            Err(ModelError::BadAssociation {
                ed: 3,
                uav: 3,
                n_uavs: 3
            })
        ),
        "{too_big:?}"
    );
    let negative = env.override_association(&[0, -2, 0, 0, 0, 0]);
    assert!(
        matches!(
            negative,
            Err(ModelError::BadAssociation { ed: 1, uav: -2, .. })
        ),
        "{negative:?}"
    );
    assert_eq!(
        too_big.unwrap_err().to_string(),
        "ED 3 is associated with UAV 3, but there are only 3 UAVs"
    );
    // All six EDs with UAV 2, none with 0 and 1: the step's links count exactly that.
    let mine = [2, 2, 2, 2, -1, 2];
    env.override_association(&mine).unwrap();
    assert_eq!(env.association(), &mine);
    let acts = vec![Action::default(); 3];
    let s = env.step(&acts).unwrap();
    assert_eq!(s.links.associated, vec![0, 0, 5]);
    assert_eq!(loads(&mine, 3), vec![0, 0, 5]);
    assert_eq!(
        s.links.zeta[0], 0.0,
        "an idle gateway has zeta = 0 (reading 6)"
    );
}
