//! The plain launcher behind `glo mission`: starts the processes of `launch_scripts/suite.toml`
//! (sim, association, one gateway per UAV) on one config file, waits for the main node (the
//! sim) to finish the mission, then stops the others with SIGINT and collects the summary.
//!
//! A node that dies early stops the mission: the others are stopped and the error names the
//! node, its exit status and the tail of its log.
//!
//! Supervision: no child outlives the launcher.
//! - SIGINT, SIGTERM or SIGHUP to the launcher (`catch_stop_signals`, which `run` installs) stop
//!   the suite as its end does: SIGINT to every node, SIGKILL after a grace period, and `run`
//!   fails with `Interrupted`, naming the signal and the nodes it stopped.
//! - If the launcher dies without a chance to do so (SIGKILL, a crash), the kernel sends every
//!   child SIGTERM (`die_with_parent`: Linux `PR_SET_PDEATHSIG`, set between fork and exec, so
//!   there is no window in which the child runs without it; a child whose launcher died before
//!   that point does not start). The nodes stop on SIGTERM as on SIGINT. This watches the
//!   launching *thread*: launch from a thread that lives as long as the launcher (glo uses its
//!   main thread).
//! - Each child's name and pid are appended to `RUN_DIR/pids` (`record_pid`), one `NAME PID`
//!   line each, for tools and tests.

use std::fs::File;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicI32, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use serde::Deserialize;

/// The suite description shipped in `launch_scripts/suite.toml`.
pub const DEFAULT_SUITE: &str = include_str!("../../../launch_scripts/suite.toml");

/// The launcher was asked to stop by a signal; the processes it had started were stopped.
#[derive(Debug, Clone, thiserror::Error)]
#[error("interrupted by {signal}: stopped {}", names(.stopped))]
pub struct Interrupted {
    /// The signal's name (SIGINT, SIGTERM, SIGHUP).
    pub signal: &'static str,
    /// The processes that were stopped.
    pub stopped: Vec<String>,
}

fn names(stopped: &[String]) -> String {
    if stopped.is_empty() {
        "nothing (no process had started)".into()
    } else {
        stopped.join(", ")
    }
}

static STOP_SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_stop_signal(sig: libc::c_int) {
    // Only an atomic store: async-signal-safe.
    STOP_SIGNAL.store(sig, Ordering::SeqCst);
}

/// Makes SIGINT, SIGTERM and SIGHUP request a stop (`stop_requested`) instead of killing the
/// process at once, so that it can stop its children first; idempotent.
pub fn catch_stop_signals() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
            // SAFETY: the handler only stores to an atomic; the sigaction is fully initialised.
            unsafe {
                let mut sa: libc::sigaction = std::mem::zeroed();
                sa.sa_sigaction = on_stop_signal as extern "C" fn(libc::c_int) as usize;
                sa.sa_flags = libc::SA_RESTART;
                libc::sigemptyset(&mut sa.sa_mask);
                libc::sigaction(sig, &sa, std::ptr::null_mut());
            }
        }
    });
}

/// The name of the signal that requested a stop since `catch_stop_signals`, if one did.
pub fn stop_requested() -> Option<&'static str> {
    match STOP_SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        libc::SIGINT => Some("SIGINT"),
        libc::SIGTERM => Some("SIGTERM"),
        libc::SIGHUP => Some("SIGHUP"),
        _ => Some("a signal"),
    }
}

/// Makes the process `cmd` starts receive SIGTERM when the calling thread (the launcher) dies
/// (Linux `PR_SET_PDEATHSIG`; elsewhere a no-op).
pub fn die_with_parent(cmd: &mut Command) {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt;
        let parent = std::process::id() as libc::pid_t;
        // SAFETY: the closure runs between fork and exec and calls only async-signal-safe
        // functions (prctl, getppid) without allocating.
        unsafe {
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // The launcher died before the prctl: do not start an orphan.
                if libc::getppid() != parent {
                    return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
                }
                Ok(())
            });
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = cmd;
}

/// Appends `NAME PID` to `dir/pids`, the list of the processes a launcher started.
pub fn record_pid(dir: &Path, name: &str, pid: u32) -> Result<()> {
    let path = dir.join("pids");
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .with_context(|| format!("opening {}", path.display()))?;
    writeln!(f, "{name} {pid}").with_context(|| format!("writing {}", path.display()))
}

/// One process of the suite.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSpec {
    /// Process name for logs; `{uav}` is replaced for per-UAV nodes.
    pub name: String,
    /// Binary name, looked up in the launcher's binary directory.
    pub executable: String,
    /// Arguments; `{config}` and `{uav}` are replaced.
    #[serde(default)]
    pub args: Vec<String>,
    /// One process per UAV.
    #[serde(default)]
    pub per_uav: bool,
    /// The node whose exit ends the mission and whose stdout is the summary.
    #[serde(default)]
    pub main: bool,
}

/// The whole suite.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteSpec {
    pub node: Vec<NodeSpec>,
}

impl SuiteSpec {
    /// Parses a suite description; exactly one node must be `main`.
    pub fn parse(text: &str, origin: &str) -> Result<SuiteSpec> {
        let s: SuiteSpec =
            toml::from_str(text).with_context(|| format!("suite description {origin}"))?;
        let mains = s.node.iter().filter(|n| n.main).count();
        if mains != 1 {
            bail!("suite description {origin}: {mains} nodes are marked main, exactly one must be");
        }
        if s.node.iter().any(|n| n.main && n.per_uav) {
            bail!("suite description {origin}: the main node cannot be per_uav");
        }
        Ok(s)
    }
}

/// One process to start.
#[derive(Debug, Clone)]
pub struct Process {
    pub name: String,
    pub program: PathBuf,
    pub args: Vec<String>,
    pub main: bool,
}

/// The processes of a suite for `uavs` UAVs on `config`, binaries from `bin_dir`; `main_args`
/// are appended to the main node's arguments.
pub fn plan(
    spec: &SuiteSpec,
    bin_dir: &Path,
    config: &Path,
    uavs: usize,
    main_args: &[String],
) -> Result<Vec<Process>> {
    let mut out = Vec::new();
    for n in &spec.node {
        let program = bin_dir.join(format!("{}{}", n.executable, std::env::consts::EXE_SUFFIX));
        if !program.is_file() {
            bail!(
                "{} not found in {} (build the workspace: cargo build --release)",
                n.executable,
                bin_dir.display()
            );
        }
        let instances: Vec<Option<usize>> = if n.per_uav {
            (0..uavs).map(Some).collect()
        } else {
            vec![None]
        };
        for u in instances {
            let sub = |s: &str| {
                let s = s.replace("{config}", &config.display().to_string());
                match u {
                    Some(u) => s.replace("{uav}", &u.to_string()),
                    None => s,
                }
            };
            let mut args: Vec<String> = n.args.iter().map(|a| sub(a)).collect();
            if n.main {
                args.extend(main_args.iter().cloned());
            }
            out.push(Process {
                name: sub(&n.name),
                program: program.clone(),
                args,
                main: n.main,
            });
        }
    }
    Ok(out)
}

/// What a finished suite produced.
#[derive(Debug)]
pub struct Outcome {
    /// The main node's stdout.
    pub main_stdout: String,
    /// Where each process's stderr went.
    pub logs: Vec<(String, PathBuf)>,
}

struct Running {
    name: String,
    child: Child,
    log: PathBuf,
    main: bool,
}

fn tail(path: &Path, lines: usize) -> String {
    let mut s = String::new();
    if let Ok(mut f) = File::open(path) {
        let _ = f.read_to_string(&mut s);
    }
    let v: Vec<&str> = s.lines().collect();
    v[v.len().saturating_sub(lines)..].join("\n")
}

fn interrupt(child: &Child) {
    // SAFETY: kill(2) with a pid we own and a valid signal number has no memory effects.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGINT);
    }
}

fn stop_all(running: &mut [Running], grace: Duration) -> Vec<(String, Option<ExitStatus>)> {
    // An exited child not yet waited for keeps its pid (a zombie), so signalling is safe.
    for r in running.iter() {
        interrupt(&r.child);
    }
    let until = Instant::now() + grace;
    let mut out = Vec::new();
    for r in running.iter_mut() {
        let status = loop {
            match r.child.try_wait() {
                Ok(Some(s)) => break Some(s),
                Ok(None) if Instant::now() < until => std::thread::sleep(Duration::from_millis(10)),
                _ => {
                    tracing::warn!(node = %r.name, "did not stop on SIGINT; killing it");
                    let _ = r.child.kill();
                    break r.child.wait().ok();
                }
            }
        };
        out.push((r.name.clone(), status));
    }
    out
}

/// Starts the processes with stderr to `log_dir/NAME.log` (and their pids in `log_dir/pids`),
/// waits for the main one (at most `timeout`), stops the others, and returns the main node's
/// stdout. SIGINT, SIGTERM or SIGHUP meanwhile stop every process and fail with `Interrupted`;
/// if the launcher dies, the kernel sends them SIGTERM (see the module documentation).
pub fn run(processes: &[Process], log_dir: &Path, timeout: Duration) -> Result<Outcome> {
    catch_stop_signals();
    std::fs::create_dir_all(log_dir)
        .with_context(|| format!("creating the log directory {}", log_dir.display()))?;
    let mut running: Vec<Running> = Vec::new();
    let interrupted = |running: &mut Vec<Running>, signal: &'static str| {
        stop_all(running, Duration::from_secs(2));
        Interrupted {
            signal,
            stopped: running.iter().map(|r| r.name.clone()).collect(),
        }
    };
    for p in processes {
        if let Some(sig) = stop_requested() {
            return Err(interrupted(&mut running, sig).into());
        }
        let log = log_dir.join(format!("{}.log", p.name));
        let err = File::create(&log).with_context(|| format!("creating {}", log.display()))?;
        let mut cmd = Command::new(&p.program);
        cmd.args(&p.args)
            .stdin(Stdio::null())
            .stderr(Stdio::from(err))
            .stdout(if p.main {
                Stdio::piped()
            } else {
                Stdio::null()
            });
        die_with_parent(&mut cmd);
        tracing::debug!(node = %p.name, program = %p.program.display(), args = ?p.args, "starting");
        match cmd.spawn() {
            Ok(child) => {
                let pid = child.id();
                running.push(Running {
                    name: p.name.clone(),
                    child,
                    log,
                    main: p.main,
                });
                if let Err(e) = record_pid(log_dir, &p.name, pid) {
                    stop_all(&mut running, Duration::from_secs(2));
                    return Err(e);
                }
            }
            Err(e) => {
                stop_all(&mut running, Duration::from_secs(2));
                return Err(e).with_context(|| format!("starting {}", p.program.display()));
            }
        }
    }
    let logs: Vec<(String, PathBuf)> = running
        .iter()
        .map(|r| (r.name.clone(), r.log.clone()))
        .collect();
    let main_idx = running.iter().position(|r| r.main).expect("one main node");
    // The main node's stdout, read on a thread so that a large output cannot block it.
    let mut stdout = running[main_idx].child.stdout.take().expect("piped");
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stdout.read_to_string(&mut s);
        s
    });
    let deadline = Instant::now() + timeout;
    let main_status = loop {
        if let Some(sig) = stop_requested() {
            let e = interrupted(&mut running, sig);
            let _ = reader.join();
            return Err(e.into());
        }
        if let Some(s) = running[main_idx]
            .child
            .try_wait()
            .context("waiting for the main node")?
        {
            break s;
        }
        for (i, r) in running.iter_mut().enumerate() {
            if i == main_idx {
                continue;
            }
            if let Some(s) = r.child.try_wait().context("watching the nodes")? {
                let (name, log) = (r.name.clone(), r.log.clone());
                stop_all(&mut running, Duration::from_secs(2));
                bail!(
                    "{name} exited ({s}) before the mission ended; the suite was stopped. \
                     Its log ({}):\n{}",
                    log.display(),
                    tail(&log, 15)
                );
            }
        }
        if Instant::now() > deadline {
            stop_all(&mut running, Duration::from_secs(2));
            bail!(
                "the mission did not end within {:.0} s; the suite was stopped (logs in {})",
                timeout.as_secs_f64(),
                log_dir.display()
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let main_out = reader.join().unwrap_or_default();
    let (main_name, main_log) = (
        running[main_idx].name.clone(),
        running[main_idx].log.clone(),
    );
    let others: Vec<Running> = running.drain(..).filter(|r| !r.main).collect();
    let mut others = others;
    for (name, status) in stop_all(&mut others, Duration::from_secs(5)) {
        match status {
            Some(s) if s.success() => {}
            Some(s) => tracing::warn!(node = %name, status = %s, "node did not exit cleanly"),
            None => tracing::warn!(node = %name, "node's exit status is unknown"),
        }
    }
    if !main_status.success() {
        bail!(
            "{main_name} failed ({main_status}); its log ({}):\n{}",
            main_log.display(),
            tail(&main_log, 15)
        );
    }
    Ok(Outcome {
        main_stdout: main_out,
        logs,
    })
}
