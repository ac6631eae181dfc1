//! End-to-end tests of exported policies in the `glo` command: `glo episode --policy PATH.onnx`,
//! `glo policy check` and `glo policy run`. The refusals need no real network (a card written
//! here beside a stand-in file); flying a real one needs the project's `.venv` (torch and
//! `glo_train` export it) and is skipped, saying so, without one. The numerical parity with
//! PyTorch is `tests/python/test_onnx_parity.py`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use glo_model::{Model, Scenario};
use glo_policy::card::sha256_file;
use glo_policy::ModelCard;

fn glo() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_glo"));
    c.env_remove("ORT_DYLIB_PATH").env("RUST_BACKTRACE", "0");
    c
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("glo-cli-policy-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A stand-in policy: `bytes` as the ONNX file and a card for the paper scenario, edited by `f`.
fn stand_in(dir: &Path, bytes: &[u8], f: impl FnOnce(&mut ModelCard)) -> PathBuf {
    let onnx = dir.join("p.onnx");
    std::fs::write(&onnx, bytes).unwrap();
    let model = Model::new(Scenario::default()).unwrap();
    let mut card = ModelCard::describe(&model, "stand-in", "p.onnx", &sha256_file(&onnx).unwrap());
    f(&mut card);
    std::fs::write(
        dir.join("p.json"),
        serde_json::to_string_pretty(&card).unwrap(),
    )
    .unwrap();
    onnx
}

fn fails_with(cmd: &mut Command, needles: &[&str]) -> String {
    let out = cmd.output().expect("glo runs");
    let err = stderr(&out);
    // 1: an error of the command, 2: of its arguments (clap); a panic would be 101.
    assert!(
        matches!(out.status.code(), Some(1 | 2)),
        "an error, not a panic or success ({:?}):\n{err}",
        out.status.code()
    );
    assert!(out.stdout.is_empty(), "nothing on stdout");
    for n in needles {
        assert!(err.contains(n), "stderr does not mention `{n}`:\n{err}");
    }
    err
}

#[test]
fn the_policy_argument_names_its_choices() {
    fails_with(
        glo().args(["episode", "--policy", "greedy"]),
        &["unknown policy `greedy`", "random, heuristic, or PATH.onnx"],
    );
    fails_with(
        glo().args(["episode", "--policy", "x.json"]),
        &["is a model card", "x.onnx"],
    );
    fails_with(
        glo().args(["episode", "--policy", "x.onnx", "--onnx-backend", "cuda"]),
        &["unknown ONNX backend `cuda`"],
    );
}

#[test]
fn a_missing_or_foreign_card_is_named() {
    let d = dir("cards");
    let onnx = d.join("none.onnx");
    fails_with(
        glo().args(["episode", "--policy"]).arg(&onnx),
        &["none.json"],
    );
    std::fs::write(d.join("x.onnx"), b"x").unwrap();
    std::fs::write(d.join("x.json"), r#"{"format": "keras"}"#).unwrap();
    fails_with(
        glo().args(["policy", "check"]).arg(d.join("x.onnx")),
        &["x.json", "not a GLo model card", "keras"],
    );
    std::fs::write(
        d.join("x.json"),
        r#"{"format": "glo-policy", "format_version": 7}"#,
    )
    .unwrap();
    fails_with(
        glo().args(["policy", "check"]).arg(d.join("x.onnx")),
        &["format_version 7 is not supported"],
    );
}

#[test]
fn a_card_that_does_not_fit_the_scenario_is_refused_with_the_fields_named() {
    let d = dir("fit");
    let onnx = stand_in(&d, b"not onnx", |_| {});
    fails_with(
        glo()
            .args(["episode", "--policy"])
            .arg(&onnx)
            .args(["--uavs", "3"]),
        &[
            "does not fit the scenario",
            "n_agents: card 2, scenario U = 3",
            "observation.dim: card 102, scenario 105",
        ],
    );
    fails_with(
        glo()
            .args(["policy", "check"])
            .arg(&onnx)
            .args(["--set", "lora.spreading_factors=[7, 8, 9, 10, 11]"])
            .args([
                "--set",
                "lora.snr_threshold_db=[-7.5, -10, -12.5, -15, -17.5]",
            ]),
        &[
            "actions.nvec",
            "actions.sf: card [7, 8, 9, 10, 11, 12], scenario [7, 8, 9, 10, 11]",
        ],
    );
    let onnx = stand_in(&d, b"not onnx", |c| c.actions.tp_dbm[4] = 14.5);
    fails_with(
        glo().args(["episode", "--policy"]).arg(&onnx),
        &["actions.tp_dbm"],
    );
    let onnx = stand_in(&d, b"not onnx", |c| c.observation.version = 0);
    fails_with(
        glo().args(["episode", "--policy"]).arg(&onnx),
        &["observation.version: card 0, scenario 2"],
    );
}

#[test]
fn a_changed_onnx_file_is_refused() {
    let d = dir("sha");
    let onnx = stand_in(&d, b"not onnx", |_| {});
    std::fs::write(&onnx, b"not onnx!").unwrap();
    for args in [&["episode", "--policy"][..], &["policy", "check"][..]] {
        fails_with(
            glo().args(args).arg(&onnx),
            &["sha256", "differs from the model card's onnx.sha256"],
        );
    }
}

#[test]
fn a_file_that_is_not_onnx_is_an_error_on_every_backend_not_a_panic() {
    let d = dir("garbage");
    let onnx = stand_in(&d, b"not onnx", |_| {});
    fails_with(
        glo()
            .args(["episode", "--policy"])
            .arg(&onnx)
            .args(["--onnx-backend", "tract"]),
        &["backend tract: loading", "p.onnx"],
    );
    // No ONNX Runtime where ORT_DYLIB_PATH points: `ort` is refused with the path named, `auto`
    // falls back to tract.
    fails_with(
        glo()
            .env("ORT_DYLIB_PATH", "/nonexistent/libonnxruntime.so")
            .args(["policy", "check"])
            .arg(&onnx)
            .args(["--onnx-backend", "ort"]),
        &[
            "ONNX Runtime is not available",
            "/nonexistent/libonnxruntime.so",
        ],
    );
    fails_with(
        glo()
            .env("ORT_DYLIB_PATH", "/nonexistent/libonnxruntime.so")
            .args(["policy", "check"])
            .arg(&onnx),
        &["using tract", "backend tract: loading"],
    );
    fails_with(
        glo().args(["policy", "run"]).arg(&onnx).args([
            "--inputs",
            "/nonexistent.json",
            "--batch",
            "0",
        ]),
        &["--batch must be at least 1"],
    );
}

/// The project's Python, if it can export a policy (torch and glo_train installed).
fn python() -> Option<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let py = root.join(".venv/bin/python");
    let ok = Command::new(&py)
        .args(["-c", "import torch, glo_env, glo_train.export"])
        .output()
        .is_ok_and(|o| o.status.success());
    ok.then_some(py)
}

#[test]
fn an_exported_policy_flies_a_mission_on_both_backends() {
    let Some(py) = python() else {
        eprintln!("skipped: no .venv with torch and glo_train (bash scripts/setup.sh)");
        return;
    };
    let d = dir("export");
    let onnx = d.join("rand.onnx");
    let script = format!(
        "import torch, glo_env\n\
         from glo_train.actor import Actors\n\
         from glo_train.export import export_onnx, model_card, write_card\n\
         sc = glo_env.make_scenario(); torch.manual_seed(1)\n\
         a = Actors(sc.n_agents, sc.obs_dim, sc.action_nvec)\n\
         export_onnx(a, sc.obs_dim, {p:?})\n\
         write_card(model_card('rand', {p:?}, sc, a, {{}}), {c:?})\n",
        p = onnx.to_str().unwrap(),
        c = d.join("rand.json").to_str().unwrap(),
    );
    let out = Command::new(&py).args(["-c", &script]).output().unwrap();
    assert!(out.status.success(), "export failed: {}", stderr(&out));

    let mut summaries = Vec::new();
    for backend in ["tract", "ort"] {
        let out = glo()
            .args(["episode", "--policy"])
            .arg(&onnx)
            .args(["--onnx-backend", backend, "--json"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{backend}: {}", stderr(&out));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["policy"], "rand");
        assert_eq!(v["steps"], 400);
        summaries.push(v);
    }
    assert_eq!(
        summaries[0], summaries[1],
        "tract and ort fly the same mission"
    );

    // Batch runs: rows of mixed UAVs, in batches of 2 (the last one holds the rest).
    let obs: Vec<Vec<f32>> = (0..5)
        .map(|r| {
            (0..102)
                .map(|i| ((r * 102 + i) % 11) as f32 / 10.0 - 0.5)
                .collect()
        })
        .collect();
    let h: Vec<Vec<f32>> = (0..5)
        .map(|r| (0..128).map(|i| ((r + i) % 7) as f32 / 7.0 - 0.5).collect())
        .collect();
    let inputs = d.join("rows.json");
    std::fs::write(
        &inputs,
        serde_json::json!({"obs": obs, "h": h, "agent": [0, 1, 1, 0, 1]}).to_string(),
    )
    .unwrap();
    let mut runs = Vec::new();
    for (backend, batch) in [("tract", "2"), ("ort", "2"), ("tract", "1")] {
        let out = glo()
            .args(["policy", "run"])
            .arg(&onnx)
            .arg("--inputs")
            .arg(&inputs)
            .args(["--backend", backend, "--batch", batch])
            .output()
            .unwrap();
        assert!(out.status.success(), "{backend}: {}", stderr(&out));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["backend"], backend);
        assert_eq!(v["h_next"].as_array().unwrap().len(), 5);
        assert_eq!(v["direction"][0].as_array().unwrap().len(), 17);
        runs.push(v);
    }
    for k in ["direction", "speed", "sf", "tp", "h_next"] {
        for other in &runs[1..] {
            let a = runs[0][k].as_array().unwrap();
            let b = other[k].as_array().unwrap();
            for (x, y) in a
                .iter()
                .flat_map(|r| r.as_array().unwrap())
                .zip(b.iter().flat_map(|r| r.as_array().unwrap()))
            {
                let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
                assert!((x - y).abs() <= 1e-5, "{k}: {x} vs {y}");
            }
        }
    }
    assert_eq!(runs[0]["greedy"], runs[1]["greedy"]);
    assert_eq!(runs[0]["greedy"], runs[2]["greedy"]);
}

/// Train-deploy parity for every shipped policy: its model card records the greedy evaluation
/// that training ran (PyTorch actors in glo_env); flying the ONNX file with `glo episode` (Rust
/// environment, tract, the card's training scenario with the evaluation seed) gives the same
/// figures.
#[test]
fn shipped_policies_fly_as_their_cards_recorded() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../policies");
    let mut checked = 0;
    for entry in std::fs::read_dir(&root).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("onnx") {
            continue;
        }
        let card = ModelCard::read(&glo_policy::card_path(&path)).unwrap();
        let per_seed = card.evaluation["per_seed"]
            .as_object()
            .expect("the card has an evaluation");
        for (seed, expected) in per_seed {
            let out = glo()
                .args(["episode", "--policy"])
                .arg(&path)
                .args(["--onnx-backend", "tract", "--seed", seed, "--json"])
                .output()
                .unwrap();
            assert!(out.status.success(), "{}: {}", path.display(), stderr(&out));
            let got: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            for key in [
                "ee_mbit_per_j",
                "ee_global_mbit_per_j",
                "reward_sum",
                "associated_mean",
                "ed_tx_power_w",
            ] {
                let (a, b) = (got[key].as_f64().unwrap(), expected[key].as_f64().unwrap());
                assert!(
                    (a - b).abs() <= 1e-6 * a.abs().max(b.abs()).max(1e-9),
                    "{} seed {seed} {key}: glo {a} vs card {b}",
                    path.display()
                );
            }
            for key in ["collisions", "arrived"] {
                assert_eq!(
                    got[key].as_f64().unwrap(),
                    expected[key].as_f64().unwrap(),
                    "{} seed {seed} {key}",
                    path.display()
                );
            }
            checked += 1;
        }
    }
    assert!(checked >= 5, "no shipped policy was checked");
}

/// A policy trained on the version-1 observation whose card predates `observation.version`
/// flies from its card's scenario (pinned to version 1), and is refused by name where the
/// scenario builds version 2: the defaults, `--preset mission`, or the key set by hand.
#[test]
fn a_version_1_policy_is_refused_where_the_scenario_builds_observation_version_2() {
    let onnx =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../policies/glo_mappo_u2_v50_rth.onnx");
    let text = std::fs::read_to_string(glo_policy::card_path(&onnx)).unwrap();
    let raw: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert!(
        raw["scenario"]["observation"].get("version").is_none(),
        "this card was written before observation.version existed"
    );
    let card = ModelCard::read(&glo_policy::card_path(&onnx)).unwrap();
    assert_eq!(card.observation.version, 1);
    assert_eq!(card.scenario["observation"]["version"], 1, "pinned on read");
    let ok = glo()
        .args(["episode", "--policy"])
        .arg(&onnx)
        .args(["--seed", "1001", "--json"])
        .output()
        .unwrap();
    assert!(ok.status.success(), "{}", stderr(&ok));
    for flags in [
        vec!["--set", "observation.version=2"],
        vec!["--preset", "mission"],
    ] {
        fails_with(
            glo().args(["episode", "--policy"]).arg(&onnx).args(&flags),
            &[
                "does not fit the scenario",
                "observation.version: card 1, scenario 2",
            ],
        );
    }
    fails_with(
        glo().args(["policy", "check"]).arg(&onnx),
        &["observation.version: card 1, scenario 2"],
    );
}
