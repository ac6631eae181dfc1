//! End-to-end tests of the `glo` command: whole episodes, their summary, their trace, and the
//! errors a user sees for bad input.

use std::path::PathBuf;
use std::process::Command;

fn glo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_glo"))
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("glo-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn run_json(args: &[&str]) -> serde_json::Value {
    let out = glo().args(args).output().expect("glo runs");
    assert!(
        out.status.success(),
        "glo {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is one JSON object")
}

#[test]
fn heuristic_and_random_run_the_paper_scenario() {
    for policy in ["heuristic", "random"] {
        let v = run_json(&["episode", "--policy", policy, "--json"]);
        for key in [
            "ee_mbit_per_j",
            "ee_global_mbit_per_j",
            "ee_sys_sum_bit_per_j",
            "ed_tx_power_w",
            "associated_mean",
            "reward_sum",
            "collisions",
            "arrived",
            "steps",
        ] {
            assert!(v.get(key).is_some(), "{policy}: summary lacks `{key}`: {v}");
        }
        assert_eq!(v["steps"], 400, "{policy}: T = 400 steps");
        assert_eq!(v["uavs"], 2);
        assert_eq!(v["eds"], 50);
        // eq. 22 as written is the sum over T of the per-step term whose mean is the headline.
        let mean = v["ee_mbit_per_j"].as_f64().unwrap();
        let sum = v["ee_sys_sum_bit_per_j"].as_f64().unwrap();
        assert!((sum / 400.0 / 1e6 - mean).abs() <= 1e-9 * mean.abs().max(1.0));
        assert!(
            v["associated_mean"].as_f64().unwrap() <= 2.0 * 16.0,
            "quota 16 per UAV"
        );
    }
}

#[test]
fn the_heuristic_serves_eds_and_comes_home() {
    let v = run_json(&["episode", "--policy", "heuristic", "--json"]);
    // Two gateways with quota 16 over 50 uniform EDs: the heuristic hovers over dense clusters,
    // so it should serve most of its quota on average and bring both UAVs home.
    assert!(v["associated_mean"].as_f64().unwrap() > 20.0, "{v}");
    assert_eq!(v["arrived"], 2, "{v}");
    assert_eq!(v["collisions"], 0, "{v}");
}

/// An independent evaluation of eqs. 8-21 for one gateway, from what the trace records.
fn zeta_from_trace(
    header: &serde_json::Value,
    uavs: &[serde_json::Value],
    u: usize,
) -> (f64, f64, f64) {
    let eds = header["eds"].as_array().unwrap();
    let h = 150.0f64;
    let snr = |w: &serde_json::Value, v: usize| -> f64 {
        let (x, y) = (w["x"].as_f64().unwrap(), w["y"].as_f64().unwrap());
        let e = eds[v].as_array().unwrap();
        let dh =
            ((x - e[0].as_f64().unwrap()).powi(2) + (y - e[1].as_f64().unwrap()).powi(2)).sqrt();
        let phi = (h / dh).atan().to_degrees();
        let p_los = 1.0 / (1.0 + 4.88 * (-0.43 * (phi - 4.88)).exp());
        let d = (dh * dh + h * h).sqrt();
        let fspl = 20.0 * (4.0 * std::f64::consts::PI * 868e6 * d / 299_792_458.0).log10();
        let loss = fspl + 0.1 * p_los + 21.0 * (1.0 - p_los);
        let tp_w = 10f64.powf((w["tp_dbm"].as_f64().unwrap() - 30.0) / 10.0);
        tp_w * 10f64.powf(-loss / 10.0) / 10f64.powf((-120.0 - 30.0) / 10.0)
    };
    let me = &uavs[u];
    let sf = me["sf"].as_u64().unwrap();
    let threshold_db = -7.5 - 2.5 * (sf as f64 - 7.0);
    // Interferers: every associated ED of every UAV on the same SF (eq. 19, reading 4).
    let pool: f64 = uavs
        .iter()
        .filter(|w| w["sf"].as_u64().unwrap() == sf)
        .flat_map(|w| {
            w["associated"]
                .as_array()
                .unwrap()
                .iter()
                .map(move |v| snr(w, v.as_u64().unwrap() as usize))
        })
        .sum();
    let mut rate = 0.0;
    let mine = me["associated"].as_array().unwrap();
    for v in mine {
        let rho = snr(me, v.as_u64().unwrap() as usize);
        if 10.0 * rho.log10() >= threshold_db {
            rate += 125e3 * (1.0 + rho / (pool - rho + 1.0)).log2();
        }
    }
    let power =
        mine.len() as f64 * (10f64.powf((me["tp_dbm"].as_f64().unwrap() - 30.0) / 10.0) + 1e-4);
    let zeta = if power > 0.0 { rate / power } else { 0.0 };
    (rate, power, zeta)
}

#[test]
fn the_trace_lets_anyone_recompute_each_steps_energy_efficiency() {
    let path = tmp("trace.jsonl");
    let v = run_json(&[
        "episode",
        "--policy",
        "random",
        "--json",
        "--trace",
        path.to_str().unwrap(),
    ]);
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    let header: serde_json::Value = serde_json::from_str(lines.next().unwrap()).unwrap();
    assert_eq!(header["eds"].as_array().unwrap().len(), 50);
    assert_eq!(header["cs"], serde_json::json!([900.0, 900.0]));
    assert_eq!(header["scenario"]["uav"]["count"], 2);
    let steps: Vec<serde_json::Value> = lines.map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(steps.len(), 400);
    let mut ee_sum = 0.0;
    for (t, s) in steps.iter().enumerate() {
        assert_eq!(s["t"], t);
        let uavs = s["uav"].as_array().unwrap();
        let mut zsum = 0.0;
        for u in 0..uavs.len() {
            let (rate, power, zeta) = zeta_from_trace(&header, uavs, u);
            let w = &uavs[u];
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1e-12);
            assert!(
                close(rate, w["rate_bps"].as_f64().unwrap()),
                "t={t} u={u} rate {rate} vs {w}"
            );
            assert!(
                close(power, w["ed_power_w"].as_f64().unwrap()),
                "t={t} u={u} power"
            );
            assert!(close(zeta, w["zeta"].as_f64().unwrap()), "t={t} u={u} zeta");
            zsum += zeta;
        }
        let ee = zsum / uavs.len() as f64;
        assert!(
            (ee - s["ee_sys"].as_f64().unwrap()).abs() <= 1e-9 * ee.max(1.0),
            "t={t}"
        );
        ee_sum += ee;
    }
    let mean = v["ee_mbit_per_j"].as_f64().unwrap();
    assert!((ee_sum / 400.0 / 1e6 - mean).abs() <= 1e-9 * mean);
}

#[test]
fn several_episodes_give_their_mean_and_each_one() {
    let v = run_json(&[
        "episode",
        "--policy",
        "random",
        "--episodes",
        "3",
        "--json",
        "--set",
        "time.steps=50",
    ]);
    let per = v["per_episode"]
        .as_array()
        .expect("per_episode with --episodes 3");
    assert_eq!(per.len(), 3);
    let mean: f64 = per
        .iter()
        .map(|e| e["ee_mbit_per_j"].as_f64().unwrap())
        .sum::<f64>()
        / 3.0;
    assert!((mean - v["ee_mbit_per_j"].as_f64().unwrap()).abs() < 1e-12 * mean.max(1.0));
    // Episodes draw from their own streams: the random policy does not repeat itself.
    assert_ne!(per[0]["reward_sum"], per[1]["reward_sum"]);
}

#[test]
fn same_seed_same_output_other_seed_other_layout() {
    let a = run_json(&["episode", "--policy", "heuristic", "--json", "--seed", "41"]);
    let b = run_json(&["episode", "--policy", "heuristic", "--json", "--seed", "41"]);
    let c = run_json(&[
        "episode",
        "--policy",
        "heuristic",
        "--json",
        "--seed",
        "233",
    ]);
    assert_eq!(a, b);
    assert_ne!(a["ee_mbit_per_j"], c["ee_mbit_per_j"]);
}

fn fails_with(args: &[&str], needles: &[&str]) {
    let out = glo().args(args).output().expect("glo runs");
    assert!(!out.status.success(), "glo {args:?} should fail");
    let err = String::from_utf8_lossy(&out.stderr);
    for n in needles {
        assert!(
            err.contains(n),
            "glo {args:?}: stderr does not mention `{n}`:\n{err}"
        );
    }
}

#[test]
fn bad_input_is_refused_with_the_key_named() {
    fails_with(&["episode", "--set", "uav.fooo=1"], &["uav.fooo"]);
    fails_with(&["episode", "--set", "uav.count=0"], &["uav.count"]);
    fails_with(
        &["episode", "--set", "propulsion.p_max_w=100"],
        &["propulsion.p_max_w", "hover"],
    );
    fails_with(&["episode", "--set", "uav.count=abc"], &["uav.count"]);
    fails_with(&["episode", "--ablation", "nope"], &["nope", "fixed-sf"]);
    let file = tmp("bad.toml");
    std::fs::write(
        &file,
        "[lora]\ntp_dbm = [2.0, 5.0]\ninterference = \"sometimes\"\n",
    )
    .unwrap();
    fails_with(
        &["episode", "--scenario", file.to_str().unwrap()],
        &["bad.toml", "interference"],
    );
    std::fs::write(&file, "[uav]\nspeed = 3\n").unwrap();
    fails_with(
        &["episode", "--scenario", file.to_str().unwrap()],
        &["uav.speed", "bad.toml"],
    );
    fails_with(
        &["episode", "--scenario", "/nonexistent/x.toml"],
        &["/nonexistent/x.toml"],
    );
}

/// `glo scenario ARGS`: the merged scenario it prints (fails the test on an error).
fn scenario_toml(args: &[&str]) -> toml::Table {
    let out = glo().arg("scenario").args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap().parse().unwrap()
}

#[test]
fn a_scenario_file_and_overrides_merge_over_the_defaults() {
    let file = tmp("good.toml");
    std::fs::write(&file, "seed = 41\n[uav]\ncount = 3\n[ed]\ncount = 20\n").unwrap();
    let t = scenario_toml(&[
        "--scenario",
        file.to_str().unwrap(),
        "--set",
        "lora.interference=same_gateway",
    ]);
    assert_eq!(t["seed"].as_integer(), Some(41));
    assert_eq!(t["uav"]["count"].as_integer(), Some(3));
    assert_eq!(t["ed"]["count"].as_integer(), Some(20));
    assert_eq!(t["lora"]["interference"].as_str(), Some("same_gateway"));
    assert_eq!(
        t["channel"]["frequency_hz"].as_float(),
        Some(868e6),
        "defaults kept"
    );
    let v = run_json(&[
        "episode",
        "--scenario",
        file.to_str().unwrap(),
        "--json",
        "--ablation",
        "all-fixed",
    ]);
    assert_eq!(v["uavs"], 3);
    assert_eq!(v["eds"], 20);
}

/// Naming the dynamics (`--dynamics`) turns the per-episode randomisation off, which a robust
/// policy's card carries from training (here a scenario file), so an evaluation flies exactly
/// those dynamics; `--set` still wins.
#[test]
fn naming_the_dynamics_turns_the_randomisation_off() {
    let file = tmp("robust.toml");
    std::fs::write(&file, "[robust]\nrandomize_dynamics = true\n").unwrap();
    let scenario =
        |extra: &[&str]| scenario_toml(&[&["--scenario", file.to_str().unwrap()], extra].concat());
    let randomized = |t: &toml::Table| t["robust"]["randomize_dynamics"].as_bool();
    assert_eq!(randomized(&scenario(&[])), Some(true));
    let mild = scenario(&["--dynamics", "mild"]);
    assert_eq!(randomized(&mild), Some(false));
    assert_eq!(mild["dynamics"]["kind"].as_str(), Some("multicopter"));
    assert_eq!(mild["dynamics"]["lag_s"].as_float(), Some(0.3));
    assert_eq!(
        mild["dynamics"]["velocity_feed_forward"].as_bool(),
        Some(true)
    );
    let again = scenario(&[
        "--dynamics",
        "mild",
        "--set",
        "robust.randomize_dynamics=true",
    ]);
    assert_eq!(randomized(&again), Some(true));
}
