//! Supervision of `glo mission`: no process of the suite outlives glo, whether glo is asked to
//! stop (SIGTERM, SIGINT: it stops every node and fails naming the signal) or is killed
//! outright (SIGKILL: the kernel's parent-death signal stops the nodes); a dead sim stops the
//! rest, and a gateway killed mid-mission is respawned by the built-in suite while the mission
//! flies on and completes (exit 0) with the loss, the re-association and the rejoin in its
//! summary.
//!
//! The node binaries must sit beside `glo` (`cargo test --workspace --all-targets` builds them).
//! Each test uses its own DDS domain. Every process a test starts or learns of is killed by pid
//! when the test ends, whatever happens.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::lost_then_rejoined;

/// Pids to kill (SIGKILL, by pid) when a test ends, passed or failed.
struct Reaper(Vec<u32>);

impl Drop for Reaper {
    fn drop(&mut self) {
        for &pid in &self.0 {
            if alive(pid) {
                signal(pid, "KILL");
            }
        }
    }
}

/// Sends SIGNAME to one pid.
fn signal(pid: u32, name: &str) {
    let _ = Command::new("kill")
        .args([&format!("-{name}"), &pid.to_string()])
        .status();
}

/// Whether `pid` is a live process (a zombie, dead but not yet reaped, counts as gone).
fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state follows the parenthesised command name.
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X"),
        Err(_) => false,
    }
}

/// `glo mission` of 2 UAVs and 20 EDs (heuristic) on `domain` with `args`, logs in `run_dir`,
/// stdout and stderr piped.
fn spawn_mission(domain: u16, run_dir: &Path, args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_glo"))
        .env("RUST_BACKTRACE", "0")
        .env_remove("ROS_DOMAIN_ID")
        .args(["mission", "--policy", "heuristic", "--eds", "20"])
        .args(["--domain-id", &domain.to_string()])
        .arg("--log-dir")
        .arg(run_dir)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("glo starts")
}

/// A realtime mission long enough to be interrupted (20 s), logs in `run_dir`.
fn start_mission(domain: u16, run_dir: &Path, extra: &[&str]) -> Child {
    let realtime = [
        "--realtime",
        "--set",
        "time.t_total_s=20",
        "--set",
        "time.steps=40",
    ];
    spawn_mission(domain, run_dir, &[&realtime[..], extra].concat())
}

/// The `NAME PID` lines of `run_dir/pids` once `n` processes are listed (at most 30 s).
fn wait_for_pids(run_dir: &Path, n: usize, glo: &mut Child) -> Vec<(String, u32)> {
    let until = Instant::now() + Duration::from_secs(30);
    loop {
        let text = std::fs::read_to_string(run_dir.join("pids")).unwrap_or_default();
        let pids: Vec<(String, u32)> = text
            .lines()
            .filter_map(|l| {
                let (name, pid) = l.split_once(' ')?;
                Some((name.to_string(), pid.parse().ok()?))
            })
            .collect();
        if pids.len() >= n {
            return pids;
        }
        if let Some(s) = glo.try_wait().unwrap() {
            panic!("glo exited ({s}) before its {n} processes were listed: {pids:?}");
        }
        assert!(Instant::now() < until, "only {pids:?} started within 30 s");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits (at most `within`) until none of `pids` is alive; panics naming the survivors.
fn assert_all_gone(pids: &[(String, u32)], within: Duration) {
    let until = Instant::now() + within;
    loop {
        let left: Vec<_> = pids.iter().filter(|(_, p)| alive(*p)).collect();
        if left.is_empty() {
            return;
        }
        assert!(
            Instant::now() < until,
            "still running {:.1} s after glo was stopped: {left:?}",
            within.as_secs_f64()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits for `glo` to exit (at most 20 s); returns its exit code (None: killed) and stderr.
fn wait_exit(mut glo: Child) -> (Option<i32>, String) {
    let until = Instant::now() + Duration::from_secs(20);
    while glo.try_wait().unwrap().is_none() {
        if Instant::now() > until {
            let _ = glo.kill();
            panic!("glo did not exit within 20 s of the signal");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = glo.wait_with_output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn run_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("glo-supervision-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// SIGTERM or SIGINT to glo: every node (and the recorder) is stopped, glo fails naming the
/// signal, and the recorder closes its bag.
fn stop_signal_stops_the_suite(domain: u16, name: &str) {
    let dir = run_dir(&name.to_lowercase());
    let bag = dir.join("bag");
    let mut glo = start_mission(
        domain,
        &dir,
        &["--record", bag.to_str().expect("a UTF-8 temp dir")],
    );
    let mut reaper = Reaper(vec![glo.id()]);
    // sim, association, 2 gateways and the recorder.
    let pids = wait_for_pids(&dir, 5, &mut glo);
    reaper.0.extend(pids.iter().map(|(_, p)| *p));
    // Into the mission: the nodes are up and flying.
    std::thread::sleep(Duration::from_secs(3));
    assert!(glo.try_wait().unwrap().is_none(), "glo ended early");
    for (n, p) in &pids {
        assert!(alive(*p), "{n} ({p}) is not running before the signal");
    }
    signal(glo.id(), name);
    let (code, stderr) = wait_exit(glo);
    assert_all_gone(&pids, Duration::from_secs(10));
    assert!(
        code.is_some_and(|c| c != 0),
        "glo exited with {code:?}:\n{stderr}"
    );
    assert!(
        stderr.contains(&format!("interrupted by SIG{name}"))
            && ["sim", "association", "gateway_0", "gateway_1"]
                .iter()
                .all(|n| stderr.contains(n)),
        "{stderr}"
    );
    // The recorder closed the bag: metadata.yaml is written at the end only.
    assert!(bag.join("metadata.yaml").is_file(), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sigterm_to_glo_stops_every_node_and_the_recorder() {
    stop_signal_stops_the_suite(210, "TERM");
}

#[test]
fn sigint_to_glo_stops_every_node_and_the_recorder() {
    stop_signal_stops_the_suite(211, "INT");
}

#[test]
fn sigkill_of_glo_stops_every_node_through_the_parent_death_signal() {
    let dir = run_dir("kill");
    let bag = dir.join("bag");
    let mut glo = start_mission(
        212,
        &dir,
        &["--record", bag.to_str().expect("a UTF-8 temp dir")],
    );
    let mut reaper = Reaper(vec![glo.id()]);
    let pids = wait_for_pids(&dir, 5, &mut glo);
    reaper.0.extend(pids.iter().map(|(_, p)| *p));
    std::thread::sleep(Duration::from_secs(3));
    for (n, p) in &pids {
        assert!(alive(*p), "{n} ({p}) is not running before the kill");
    }
    signal(glo.id(), "KILL");
    let (code, _) = wait_exit(glo);
    assert_eq!(code, None, "glo was killed by a signal");
    assert_all_gone(&pids, Duration::from_secs(10));
    // The recorder got SIGTERM and closed its bag.
    let until = Instant::now() + Duration::from_secs(5);
    while !bag.join("metadata.yaml").is_file() {
        assert!(Instant::now() < until, "the recorder left no metadata.yaml");
        std::thread::sleep(Duration::from_millis(20));
    }
    // The sim, its stdout gone, failed without a panic.
    let sim_log = std::fs::read_to_string(dir.join("sim.log")).unwrap();
    assert!(!sim_log.contains("panicked"), "{sim_log}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_killed_sim_stops_the_rest_of_the_suite() {
    let dir = run_dir("sim");
    let mut glo = start_mission(213, &dir, &[]);
    let mut reaper = Reaper(vec![glo.id()]);
    let pids = wait_for_pids(&dir, 4, &mut glo);
    reaper.0.extend(pids.iter().map(|(_, p)| *p));
    std::thread::sleep(Duration::from_secs(3));
    let sim = pids.iter().find(|(n, _)| n == "sim").expect("a sim").1;
    signal(sim, "KILL");
    let (code, stderr) = wait_exit(glo);
    assert_all_gone(&pids, Duration::from_secs(10));
    assert!(code.is_some_and(|c| c != 0), "{code:?}:\n{stderr}");
    assert!(
        stderr.contains("sim failed") && stderr.contains("signal: 9"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_sim_whose_stdout_is_closed_fails_without_a_panic() {
    let bin = |name: &str| Path::new(env!("CARGO_BIN_EXE_glo")).with_file_name(name);
    let common = [
        "--uavs",
        "2",
        "--eds",
        "10",
        "--set",
        "time.steps=20",
        "--set",
        "time.t_total_s=10",
        "--domain-id",
        "214",
        "--loopback",
    ];
    let spawn = |name: &str, extra: &[&str], stdout: Stdio| {
        Command::new(bin(name))
            .env("RUST_BACKTRACE", "0")
            .env_remove("ROS_DOMAIN_ID")
            .args(common)
            .args(extra)
            .stdin(Stdio::null())
            .stdout(stdout)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("{name} starts: {e}"))
    };
    let mut sim = spawn("sim_node", &[], Stdio::piped());
    // The reader is gone before the summary is written (as when glo is killed).
    drop(sim.stdout.take());
    let mut others = vec![spawn("association_node", &[], Stdio::null())];
    for u in ["0", "1"] {
        others.push(spawn(
            "gateway_node",
            &["--uav", u, "--policy", "heuristic"],
            Stdio::null(),
        ));
    }
    let mut reaper = Reaper(vec![sim.id()]);
    reaper.0.extend(others.iter().map(Child::id));
    let (code, stderr) = wait_exit(sim);
    for p in &others {
        signal(p.id(), "INT");
    }
    for p in others {
        let _ = wait_exit(p);
    }
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(code, Some(1), "{stderr}");
    assert!(
        stderr.contains("writing the mission summary to stdout"),
        "{stderr}"
    );
}

/// `glo mission --json` of 2 UAVs and 20 EDs (heuristic) with `flags`, logs in `run_dir`;
/// gateway_1 is killed (SIGKILL, by pid) `kill_after` after the 4 nodes are listed. Returns
/// the summary, gateway_1's pids (the killed one first) and glo's stderr.
fn fly_and_kill_gateway_1(
    domain: u16,
    run_dir: &Path,
    flags: &[&str],
    kill_after: Duration,
) -> (serde_json::Value, Vec<u32>, String) {
    let mut glo = spawn_mission(domain, run_dir, &[&["--json"][..], flags].concat());
    let mut reaper = Reaper(vec![glo.id()]);
    let pids = wait_for_pids(run_dir, 4, &mut glo);
    reaper.0.extend(pids.iter().map(|(_, p)| *p));
    std::thread::sleep(kill_after);
    assert!(
        glo.try_wait().unwrap().is_none(),
        "the mission ended before the kill"
    );
    let victim = pids
        .iter()
        .find(|(n, _)| n == "gateway_1")
        .expect("gateway_1")
        .1;
    signal(victim, "KILL");
    let until = Instant::now() + Duration::from_secs(240);
    while glo.try_wait().unwrap().is_none() {
        assert!(
            Instant::now() < until,
            "glo did not end the mission within 240 s"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = glo.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    // Every process the run listed, the respawned gateway too, is gone with glo.
    let all = wait_for_pids(run_dir, 5, &mut Command::new("true").spawn().unwrap());
    reaper.0.extend(all.iter().map(|(_, p)| *p));
    assert_all_gone(&all, Duration::from_secs(10));
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stdout)));
    let gw1 = all
        .iter()
        .filter(|(n, _)| n == "gateway_1")
        .map(|(_, p)| *p)
        .collect();
    (summary, gw1, stderr)
}

/// Checks the respawn of a summary: gateway_1 killed by SIGKILL, started again once, at least
/// the built-in suite's 1 s later, as the second gateway_1 pid of the run.
fn assert_respawned_once(summary: &serde_json::Value, gw1: &[u32]) {
    let r = summary["respawns"].as_array().expect("respawns");
    assert_eq!(r.len(), 1, "{r:?}");
    assert_eq!(r[0]["process"], "gateway_1");
    assert!(r[0]["exit"].as_str().unwrap().contains("SIGKILL"), "{r:?}");
    let (died, again) = (
        r[0]["exited_at_s"].as_f64().unwrap(),
        r[0]["restarted_at_s"].as_f64().expect("started again"),
    );
    assert!(again - died >= 1.0, "{r:?}");
    assert_eq!(gw1.len(), 2, "{gw1:?}");
    assert_eq!(r[0]["pid"].as_u64(), Some(u64::from(gw1[1])));
}

#[test]
fn a_gateway_killed_in_lock_step_is_respawned_and_the_mission_completes() {
    let dir = run_dir("respawn-lockstep");
    let steps = 30_000u64;
    let scenario = ["--set", "time.steps=30000", "--set", "time.t_total_s=15000"];
    let (summary, gw1, stderr) =
        fly_and_kill_gateway_1(215, &dir, &scenario, Duration::from_secs(4));
    assert_eq!(summary["steps"], steps, "{stderr}");
    assert_respawned_once(&summary, &gw1);
    // The sim saw the loss and the rejoin, and counted gateway 1 down in between.
    let (lost, back) = lost_then_rejoined(&summary, 1);
    assert_eq!(
        summary["gateways"]["up_steps"],
        serde_json::json!([steps, steps - (back - lost)])
    );
    // Meanwhile its EDs were re-associated: against the same mission without a loss (`glo
    // episode`, which a clean mission equals), UAV 0 served more EDs on average and UAV 1
    // fewer.
    let out = Command::new(env!("CARGO_BIN_EXE_glo"))
        .args([
            "episode",
            "--guard",
            "on",
            "--policy",
            "heuristic",
            "--eds",
            "20",
            "--json",
        ])
        .args(scenario)
        .output()
        .unwrap();
    assert!(out.status.success());
    let clean: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let per = |s: &serde_json::Value, u: usize| s["associated_mean_per_uav"][u].as_f64().unwrap();
    assert!(per(&summary, 0) > per(&clean, 0), "{summary} vs {clean}");
    assert!(per(&summary, 1) < per(&clean, 1), "{summary} vs {clean}");
    println!(
        "lock step, {steps} steps: gateway 1 lost at step {lost}, back at {back}; EDs served per \
         UAV {:.3}, {:.3} (without the loss {:.3}, {:.3}); respawn {}",
        per(&summary, 0),
        per(&summary, 1),
        per(&clean, 0),
        per(&clean, 1),
        summary["respawns"]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_gateway_killed_in_real_time_is_respawned_and_the_mission_completes() {
    let dir = run_dir("respawn-realtime");
    let scenario = [
        "--realtime",
        "--set",
        "time.steps=40",
        "--set",
        "time.t_total_s=20",
    ];
    let (summary, gw1, stderr) =
        fly_and_kill_gateway_1(216, &dir, &scenario, Duration::from_secs(5));
    assert_eq!(summary["steps"], 40, "{stderr}");
    assert_respawned_once(&summary, &gw1);
    // Killed about 5 s (10 steps of 0.5 s) into the mission, back after the 1 s delay and its
    // start-up, before the end.
    let (lost, back) = lost_then_rejoined(&summary, 1);
    let up = &summary["gateways"]["up_steps"];
    assert_eq!(up[0], 40);
    let up1 = up[1].as_u64().unwrap();
    assert!(
        up1 >= lost && up1 <= 40 - (back - lost),
        "{up1}: lost at {lost}, back at {back}"
    );
    println!("real time, 40 steps of 0.5 s: gateway 1 lost at step {lost}, back at {back}, up {up1} steps");
    let _ = std::fs::remove_dir_all(&dir);
}
