//! Supervision of `glo mission`: no process of the suite outlives glo, whether glo is asked to
//! stop (SIGTERM, SIGINT: it stops every node and fails naming the signal) or is killed
//! outright (SIGKILL: the kernel's parent-death signal stops the nodes), and a node that dies
//! mid-mission stops the rest.
//!
//! The node binaries must sit beside `glo` (`cargo test --workspace --all-targets` builds them).
//! Each test uses its own DDS domain. Every process a test starts or learns of is killed by pid
//! when the test ends, whatever happens.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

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

/// A realtime mission of 2 UAVs long enough to be interrupted (20 s), logs in `run_dir`.
fn start_mission(domain: u16, run_dir: &Path, extra: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_glo"))
        .env("RUST_BACKTRACE", "0")
        .env_remove("ROS_DOMAIN_ID")
        .args([
            "mission",
            "--policy",
            "heuristic",
            "--realtime",
            "--eds",
            "20",
        ])
        .args(["--set", "time.t_total_s=20", "--set", "time.steps=40"])
        .args(["--domain-id", &domain.to_string()])
        .arg("--log-dir")
        .arg(run_dir)
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("glo starts")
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
