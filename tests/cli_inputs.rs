//! Hostile numbers on the command line: a scenario value that would make the model non-finite,
//! run unbounded or allocate without limit is refused with its key named, never a panic, a
//! `null` in the summary or an endless run; seeds are refused or kept exactly, TOML round trip
//! included.

use std::process::{Command, Output};

fn glo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_glo"))
        .env("RUST_BACKTRACE", "0")
        .args(args)
        .output()
        .expect("glo runs")
}

/// Runs `glo ARGS`, which must fail with every one of `needles` in its stderr and no panic.
fn refused(args: &[&str], needles: &[&str]) {
    let out = glo(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "{args:?} succeeded:\n{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(!err.contains("panicked"), "{args:?} panicked:\n{err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: no `{n}` in:\n{err}");
    }
}

#[test]
fn values_that_make_the_model_non_finite_are_refused_by_key() {
    for (sets, needles) in [
        // The area's distances squared overflow (was a panic on the model's gains).
        (
            &["area.x_max_m=1e200"][..],
            &["area.x_max_m", "overflow"][..],
        ),
        (&["area.y_max_m=1e300"], &["area.y_max_m", "overflow"]),
        (&["uav.altitude_m=1e160"], &["uav.altitude_m", "overflow"]),
        // 0 W of noise (was EE `null` with exit 0), noise so low the SNR overflows, or so
        // high it is infinite.
        (&["channel.noise_dbm=-1e300"], &["channel.noise_dbm", "0 W"]),
        (&["channel.noise_dbm=-3200"], &["channel.noise_dbm", "SNR"]),
        (
            &["channel.noise_dbm=1e300"],
            &["channel.noise_dbm", "inf W"],
        ),
        (&["lora.tp_dbm=[8.0, -1e300]"], &["lora.tp_dbm[1]", "0 W"]),
        (
            &["channel.bandwidth_hz=1e308"],
            &["channel.bandwidth_hz", "rate"],
        ),
        (
            &[
                "channel.frequency_hz=1e-300",
                "channel.speed_of_light_mps=1e300",
            ],
            &["channel.frequency_hz", "path loss"],
        ),
        (
            &["time.t_total_s=1e5", "time.steps=1", "uav.s_max_mps=1e306"],
            &["uav.s_max_mps", "longest move"],
        ),
        (&["time.t_total_s=1e-323"], &["time.t_total_s", "dt"]),
        // Sizes with documented bounds (was an unbounded run).
        (&["time.steps=100000000"], &["time.steps", "at most 100000"]),
        (&["ed.count=200000"], &["ed.count", "at most 100000"]),
        (&["uav.count=5000"], &["uav.count", "at most 1000"]),
        (
            &["mobility.direction_steps=100000"],
            &["mobility.direction_steps", "at most 1000"],
        ),
    ] {
        let mut args = vec!["episode", "--json"];
        for s in sets {
            args.extend(["--set", s]);
        }
        refused(&args, needles);
    }
    refused(
        &["episode", "--uavs", "1000", "--eds", "100000"],
        &["ed.count", "10000000"],
    );
    // The bounds themselves still run (a short mission at the largest T).
    let out = glo(&[
        "episode",
        "--json",
        "--set",
        "time.steps=100000",
        "--set",
        "time.t_total_s=1000",
        "--eds",
        "5",
        "--policy",
        "random",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["ee_mbit_per_j"].is_f64(), "{v}");
}

#[test]
fn seeds_are_kept_exactly_or_refused_by_name() {
    // The largest seed a scenario (TOML) holds round-trips through `glo scenario`.
    let max = i64::MAX.to_string();
    let out = glo(&["scenario", "--seed", &max]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let toml_text = String::from_utf8(out.stdout).unwrap();
    assert!(toml_text.contains(&format!("seed = {max}")), "{toml_text}");
    let dir = std::env::temp_dir().join(format!("glo-cli-inputs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("scenario.toml");
    std::fs::write(&file, &toml_text).unwrap();
    let again = glo(&["scenario", "--scenario", file.to_str().unwrap()]);
    assert!(again.status.success());
    assert_eq!(String::from_utf8(again.stdout).unwrap(), toml_text);
    let _ = std::fs::remove_dir_all(&dir);
    // Above it: refused naming the key and the limit (was a TOML type error).
    let above = (i64::MAX as u64 + 1).to_string();
    refused(
        &["scenario", "--seed", &above],
        &[
            "`seed`",
            "at most 9223372036854775807",
            "--seed 9223372036854775808",
        ],
    );
    let err = String::from_utf8_lossy(&glo(&["episode", "--seed", &above]).stderr).into_owned();
    assert!(!err.contains("invalid type"), "{err}");
    refused(&["episode", "--seed", &u64::MAX.to_string()], &["`seed`"]);
}
