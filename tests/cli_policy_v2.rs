//! Model card version 2 in the `glo` command: a flat-head Q network over the 3,060 joint actions
//! and a feed-forward actor, exported from PyTorch (`tests/python/policy_nets.py`, through
//! `glo_train.export`), fly through `glo episode` and through the gateway nodes of `glo mission`
//! on both ONNX backends, the same mission each time; cards that contradict themselves are
//! refused by name. Exporting needs the project's `.venv` (torch and glo_train); without one
//! those tests are skipped, saying so. That the actions flown are the ones Python decodes from
//! onnxruntime is `tests/python/test_onnx_parity.py`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use glo_model::{Model, Scenario};
use glo_policy::card::sha256_file;
use glo_policy::{Decoding, ModelCard};
use serde_json::Value;

fn glo() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_glo"));
    c.env_remove("ORT_DYLIB_PATH")
        .env_remove("ROS_DOMAIN_ID")
        .env("RUST_BACKTRACE", "0");
    c
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("glo-cli-policy-v2-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn fails_with(cmd: &mut Command, needles: &[&str]) -> String {
    let out = cmd.output().expect("glo runs");
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "an error, not a panic:\n{err}");
    assert!(out.stdout.is_empty(), "nothing on stdout");
    for n in needles {
        assert!(err.contains(n), "stderr does not mention `{n}`:\n{err}");
    }
    err
}

fn run_json(cmd: &mut Command) -> Value {
    let out = cmd.output().expect("glo runs");
    assert!(out.status.success(), "failed:\n{}", stderr(&out));
    serde_json::from_slice(&out.stdout).expect("one JSON object on stdout")
}

/// A stand-in policy (a file that is not ONNX) with the card of `decoding` and `hidden` for
/// the paper scenario, written as JSON and edited by `f`.
fn stand_in(
    dir: &Path,
    decoding: Decoding,
    hidden: Option<usize>,
    f: impl FnOnce(&mut Value),
) -> PathBuf {
    let onnx = dir.join("p.onnx");
    std::fs::write(&onnx, b"not onnx").unwrap();
    let model = Model::new(Scenario::default()).unwrap();
    let sha = sha256_file(&onnx).unwrap();
    let card = ModelCard::describe_as(&model, "stand-in", "p.onnx", &sha, decoding, hidden);
    let mut v = serde_json::to_value(&card).unwrap();
    f(&mut v);
    std::fs::write(dir.join("p.json"), v.to_string()).unwrap();
    onnx
}

#[test]
fn version_2_cards_that_contradict_themselves_are_refused_by_name() {
    let d = dir("refused");
    let onnx = stand_in(&d, Decoding::FlatArgmax, None, |v| {
        v["decoding"] = "softmax_sample".into()
    });
    fails_with(
        glo().args(["policy", "check"]).arg(&onnx),
        &[
            "p.json",
            "decoding `softmax_sample` is not a decoding this build knows (factorised_argmax, flat_argmax)",
        ],
    );
    let onnx = stand_in(&d, Decoding::FlatArgmax, None, |v| {
        v["heads"][0]["n"] = 3000.into()
    });
    fails_with(
        glo().args(["episode", "--policy"]).arg(&onnx),
        &["heads[0].n is 3000, but flat_argmax needs the product of actions.nvec [17, 6, 6, 5] = 3060"],
    );
    let onnx = stand_in(&d, Decoding::FactorisedArgmax, None, |v| {
        v["onnx"]["inputs"]["h"] = serde_json::json!(["batch", 128])
    });
    fails_with(
        glo().args(["policy", "check"]).arg(&onnx),
        &["onnx.inputs.h is a recurrent state, but the card declares none"],
    );
    let onnx = stand_in(&d, Decoding::FactorisedArgmax, Some(64), |v| {
        v["heads"].as_array_mut().unwrap().truncate(3)
    });
    fails_with(
        glo().args(["mission", "--policy"]).arg(&onnx),
        &["heads has 3 heads, but factorised_argmax needs 4"],
    );
    // A well-formed feed-forward card reaches the backend, which names the file.
    let onnx = stand_in(&d, Decoding::FlatArgmax, None, |_| {});
    fails_with(
        glo()
            .args(["policy", "check"])
            .arg(&onnx)
            .args(["--onnx-backend", "tract"]),
        &["backend tract: loading", "p.onnx"],
    );
    std::fs::remove_dir_all(&d).unwrap();
}

/// The project's Python, if it can export a policy (torch and glo_train installed).
fn python() -> Option<PathBuf> {
    let py = root().join(".venv/bin/python");
    let ok = Command::new(&py)
        .args(["-c", "import torch, glo_env, glo_train.export"])
        .output()
        .is_ok_and(|o| o.status.success());
    ok.then_some(py)
}

/// Exports a randomly initialised policy of `kind` (`flat_q`, `feedforward`) to `dir`.
fn export(py: &Path, kind: &str, dir: &Path) -> PathBuf {
    let onnx = dir.join(format!("{kind}.onnx"));
    let out = Command::new(py)
        .arg(root().join("tests/python/policy_nets.py"))
        .arg(kind)
        .arg(&onnx)
        .arg("5")
        .output()
        .unwrap();
    assert!(out.status.success(), "export failed: {}", stderr(&out));
    onnx
}

/// Asserts two summaries agree: every number to `rel` relative, everything else exactly.
fn assert_same(a: &Value, b: &Value, rel: f64, path: &str) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            let tol = rel * x.abs().max(y.abs()).max(1e-300);
            assert!((x - y).abs() <= tol, "{path}: {x} vs {y}");
        }
        (Value::Object(x), Value::Object(y)) => {
            let kx: Vec<_> = x.keys().collect();
            let ky: Vec<_> = y.keys().collect();
            assert_eq!(kx, ky, "{path}: keys");
            for k in x.keys() {
                assert_same(&x[k], &y[k], rel, &format!("{path}.{k}"));
            }
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{path}: length");
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                assert_same(p, q, rel, &format!("{path}[{i}]"));
            }
        }
        _ => assert_eq!(a, b, "{path}"),
    }
}

/// Flies `kind` with `glo episode` (with a trace) and `glo mission` (the gateway nodes over DDS)
/// on both backends: the four summaries agree, and so do the two traces.
fn flies_through_episode_and_gateways(kind: &str, domains: [u16; 2]) {
    let Some(py) = python() else {
        eprintln!("skipped: no .venv with torch and glo_train (bash scripts/setup.sh)");
        return;
    };
    let d = dir(kind);
    let onnx = export(&py, kind, &d);
    let card = ModelCard::read(&glo_policy::card_path(&onnx)).unwrap();
    assert_eq!((card.file_version, card.recurrent), (2, None));
    let mut traces = Vec::new();
    let mut first: Option<Value> = None;
    for (backend, domain) in ["ort", "tract"].into_iter().zip(domains) {
        let trace = d.join(format!("{backend}.jsonl"));
        let episode = run_json(
            glo()
                .current_dir(root())
                .args(["episode", "--json", "--guard", "on", "--policy"])
                .arg(&onnx)
                .args(["--onnx-backend", backend, "--trace"])
                .arg(&trace),
        );
        assert_eq!(episode["policy"], kind);
        assert_eq!(episode["steps"], 400);
        let mission = run_json(
            glo()
                .current_dir(root())
                .args(["mission", "--json", "--domain-id", &domain.to_string()])
                .args(["--policy"])
                .arg(&onnx)
                .args(["--onnx-backend", backend]),
        );
        // The mission's isolation and liveness fields are checked by tests/cli_mission.rs.
        let mut mission = mission;
        for k in ["mission", "dropped", "gateways", "respawns"] {
            mission.as_object_mut().unwrap().remove(k);
        }
        assert_same(
            &mission,
            &episode,
            1e-9,
            &format!("{kind} {backend} mission"),
        );
        if let Some(f) = &first {
            assert_eq!(f, &episode, "{kind}: ort and tract fly the same episode");
        }
        first = Some(episode);
        traces.push(std::fs::read_to_string(&trace).unwrap());
    }
    assert!(
        traces[0] == traces[1],
        "{kind}: the traces of ort and tract differ"
    );
    // The policy steers: the UAVs do not all hover in place.
    let steps: Vec<Value> = traces[0]
        .lines()
        .skip(1)
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let positions: std::collections::BTreeSet<String> = steps
        .iter()
        .map(|s| format!("{} {}", s["uav"][0]["x"], s["uav"][0]["y"]))
        .collect();
    assert!(
        positions.len() > 20,
        "{kind}: UAV 0 visits {} positions",
        positions.len()
    );

    // `glo policy run` takes no state for a feed-forward policy, and refuses one.
    let rows = d.join("rows.json");
    let obs: Vec<Vec<f32>> = (0..3)
        .map(|r| {
            (0..102)
                .map(|i| ((r * 7 + i) % 13) as f32 / 6.0 - 1.0)
                .collect()
        })
        .collect();
    std::fs::write(
        &rows,
        serde_json::json!({"obs": obs, "agent": [0, 1, 0]}).to_string(),
    )
    .unwrap();
    let out = run_json(
        glo()
            .args(["policy", "run"])
            .arg(&onnx)
            .arg("--inputs")
            .arg(&rows)
            .args(["--backend", "tract", "--batch", "2"]),
    );
    assert!(out.get("h_next").is_none());
    for h in &card.heads {
        assert_eq!(out[&h.name].as_array().unwrap().len(), 3);
        assert_eq!(out[&h.name][0].as_array().unwrap().len(), h.n);
    }
    std::fs::write(
        &rows,
        serde_json::json!({"obs": obs, "h": [[0.0], [0.0], [0.0]], "agent": [0, 1, 0]}).to_string(),
    )
    .unwrap();
    fails_with(
        glo()
            .args(["policy", "run"])
            .arg(&onnx)
            .arg("--inputs")
            .arg(&rows),
        &["has \"h\", but policy", "is feed-forward"],
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_flat_q_policy_flies_through_episode_and_the_gateway_nodes() {
    flies_through_episode_and_gateways("flat_q", [121, 122]);
}

#[test]
fn a_feed_forward_policy_flies_through_episode_and_the_gateway_nodes() {
    flies_through_episode_and_gateways("feedforward", [123, 124]);
}
