//! The plain launcher and supervisor behind `glo mission`: it starts the recorder of
//! `--record` (an observer: started first, ready once it writes its ready file, stopped last)
//! and the processes of the suite description (sim, association, one gateway per UAV), waits
//! for the main node (the sim) to finish the mission, then stops the other nodes with SIGINT,
//! then the observers, and collects the summary.
//!
//! Each node runs its binary (`sim_node`, ...) from the directory beside `glo` or `--bin-dir`;
//! when the binary is not beside `glo`, `glo` itself runs the node (`glo node sim ...`, the
//! same code: see `glo_nodes::cli`), so `cargo run -- mission`, which builds only `glo`, flies
//! a whole mission (`Binaries`). An explicit `--bin-dir` must hold every binary.
//!
//! The suite description is `nodes/glo-cli/suite.toml`, embedded at build time from this crate
//! (`DEFAULT_SUITE`), so `glo` needs no file beside it; `glo mission --suite FILE` reads another
//! one at run time, and `launch_scripts/glo.launch.py` reads the same file when it runs.
//!
//! A node that dies early stops the mission: the others are stopped and the error names the
//! node, its exit status and the tail of its log.
//!
//! Supervision: no child outlives the launcher.
//! - SIGINT, SIGTERM or SIGHUP to the launcher (`catch_stop_signals`, which `Supervisor::new`
//!   installs) stop everything as the mission's end does: SIGINT to every node (SIGKILL after a
//!   grace period), then to the observers, and the run fails with `Interrupted`, naming the
//!   signal and the processes it stopped.
//! - If the launcher dies without a chance to do so (SIGKILL, a crash), the kernel sends every
//!   child SIGTERM (`die_with_parent`: Linux `PR_SET_PDEATHSIG`, set between fork and exec, so
//!   there is no window in which the child runs without it; a child whose launcher died before
//!   that point does not start). The nodes stop on SIGTERM as on SIGINT, and the recorder closes
//!   its bag. This watches the launching *thread*: launch from a thread that lives as long as
//!   the launcher (glo uses its main thread).
//! - Each child's name and pid are appended to `RUN_DIR/pids` (`record_pid`), one `NAME PID`
//!   line each, for tools and tests; its stderr goes to `RUN_DIR/NAME.log`.
//! - A `Supervisor` dropped with processes still running (an error path) stops them.

use std::fs::File;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicI32, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use serde::Deserialize;

/// The suite description shipped with glo (`nodes/glo-cli/suite.toml`).
pub const DEFAULT_SUITE: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/suite.toml"));

/// Where `DEFAULT_SUITE` comes from, for messages.
pub const DEFAULT_SUITE_ORIGIN: &str = "nodes/glo-cli/suite.toml (built in)";

/// How long the nodes get to exit after SIGINT when the run is cut short (a failure, a signal).
const ABORT_GRACE: Duration = Duration::from_secs(2);

/// How long the nodes get to exit after SIGINT at the mission's end.
const END_GRACE: Duration = Duration::from_secs(5);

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
    /// A command the node runs under, as ROS 2 launch's `prefix` (e.g. `["ip", "netns",
    /// "exec", "glo-uav{uav}"]` to run each gateway in its own network namespace); `{config}`
    /// and `{uav}` are replaced. It must exec the node (keep its pid), so that the supervisor
    /// stops the node itself.
    #[serde(default)]
    pub prefix: Vec<String>,
}

/// The whole suite.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteSpec {
    /// Its processes, in start order.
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

    /// The suite description in `path`, or the built-in one.
    pub fn load(path: Option<&Path>) -> Result<SuiteSpec> {
        match path {
            Some(p) => SuiteSpec::parse(
                &std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
                &p.display().to_string(),
            ),
            None => SuiteSpec::parse(DEFAULT_SUITE, DEFAULT_SUITE_ORIGIN),
        }
    }
}

/// What a process is to a run.
#[derive(Debug, Clone, PartialEq)]
pub enum Role {
    /// The node whose exit ends the run; its stdout is the run's output.
    Main,
    /// A node of the suite: its early exit stops the run; stopped when the main one has ended.
    Node,
    /// Watches the suite (the recorder): started before it, ready once `ready_file` exists
    /// (within `ready_within`), stopped after it with `stop_within` to exit, successfully.
    Observer {
        ready_file: PathBuf,
        ready_within: Duration,
        stop_within: Duration,
    },
}

/// One process to start.
#[derive(Debug, Clone)]
pub struct Process {
    /// Its name: logs, `pids`, messages.
    pub name: String,
    /// The program.
    pub program: PathBuf,
    /// Its arguments.
    pub args: Vec<String>,
    /// What it is to the run.
    pub role: Role,
}

/// Where the suite's programs come from.
#[derive(Debug, Clone)]
pub struct Binaries {
    /// The directory of the node binaries (`sim_node`, ...).
    pub dir: PathBuf,
    /// `glo` itself, which runs a node whose binary `dir` lacks as `glo node KIND` (see
    /// `glo_nodes::cli`); `None` when `dir` was given explicitly (`--bin-dir`) and must hold
    /// every binary.
    pub fallback: Option<PathBuf>,
}

impl Binaries {
    /// The node binaries beside `glo` (the executable `glo`), else `glo` itself.
    pub fn beside(glo: &Path) -> Result<Binaries> {
        Ok(Binaries {
            dir: glo
                .parent()
                .with_context(|| format!("the directory of {}", glo.display()))?
                .to_path_buf(),
            fallback: Some(glo.to_path_buf()),
        })
    }

    /// The node binaries in `dir` and nowhere else.
    pub fn only_in(dir: &Path) -> Binaries {
        Binaries {
            dir: dir.to_path_buf(),
            fallback: None,
        }
    }

    /// The program that runs `executable` and the arguments that come before the node's own:
    /// `DIR/EXECUTABLE`, else (for a node of the suite, with a fallback) `glo node KIND`.
    fn find(&self, executable: &str) -> Result<(PathBuf, Vec<String>)> {
        let program = self
            .dir
            .join(format!("{executable}{}", std::env::consts::EXE_SUFFIX));
        let node = glo_nodes::cli::Node::from_executable(executable);
        if program.is_file() {
            // Beside glo (no --bin-dir), a node binary older than glo itself is stale (e.g.
            // `cargo run -- mission` rebuilt only glo): glo's own copy of the node is used.
            let stale = match (&self.fallback, node) {
                (Some(glo), Some(_)) => older_than(&program, glo),
                _ => false,
            };
            if !stale {
                tracing::info!(node = executable, program = %program.display(), "node binary");
                return Ok((program, Vec::new()));
            }
            tracing::warn!(
                node = executable,
                program = %program.display(),
                "{executable} is older than glo: running glo's own copy of the node instead"
            );
        }
        match (&self.fallback, node) {
            (Some(glo), Some(node)) => {
                tracing::info!(
                    node = executable,
                    program = %glo.display(),
                    "{executable} is not in {}: running it inside glo (glo node {})",
                    self.dir.display(),
                    node.name()
                );
                Ok((glo.clone(), vec!["node".into(), node.name().into()]))
            }
            _ => bail!(
                "{executable} not found in {} (build the node binaries: cargo build --workspace --release)",
                self.dir.display()
            ),
        }
    }
}

/// Whether file `a` was modified before file `b` (false when either time is unknown).
fn older_than(a: &Path, b: &Path) -> bool {
    let m = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    matches!((m(a), m(b)), (Some(x), Some(y)) if x < y)
}

/// The processes of a suite for `uavs` UAVs on `config`, programs from `bins`; `main_args`
/// are appended to the main node's arguments.
pub fn plan(
    spec: &SuiteSpec,
    bins: &Binaries,
    config: &Path,
    uavs: usize,
    main_args: &[String],
) -> Result<Vec<Process>> {
    let mut out = Vec::new();
    for n in &spec.node {
        let (program, prefix) = bins.find(&n.executable)?;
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
            let mut args = prefix.clone();
            args.extend(n.args.iter().map(|a| sub(a)));
            if n.main {
                args.extend(main_args.iter().cloned());
            }
            let (program, args) = match n.prefix.split_first() {
                None => (program.clone(), args),
                Some((wrapper, before)) => {
                    let mut all: Vec<String> = before.iter().map(|a| sub(a)).collect();
                    all.push(program.display().to_string());
                    all.extend(args);
                    (PathBuf::from(sub(wrapper)), all)
                }
            };
            out.push(Process {
                name: sub(&n.name),
                program,
                args,
                role: if n.main { Role::Main } else { Role::Node },
            });
        }
    }
    Ok(out)
}

/// The `vehicle_node` process of a closed-loop mission (`glo mission --vehicle`): the stand-in
/// autopilots, configured by the `[vehicle]` table of `config`.
pub fn vehicle_process(bins: &Binaries, config: &Path) -> Result<Process> {
    let (program, mut args) = bins.find(glo_nodes::cli::Node::Vehicle.executable())?;
    args.extend(["--config".to_string(), config.display().to_string()]);
    Ok(Process {
        name: "vehicle".into(),
        program,
        args,
        role: Role::Node,
    })
}

struct Running {
    name: String,
    child: Child,
    log: PathBuf,
    role: Role,
}

impl Running {
    fn is_observer(&self) -> bool {
        matches!(self.role, Role::Observer { .. })
    }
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

/// SIGINT to each of `running` (children not yet waited for: an exited one is a zombie that
/// keeps its pid, so signalling is safe), then waits for each until `grace` has passed and
/// kills what is left.
fn stop_all(running: &mut [Running], grace: Duration) -> Vec<(String, Option<ExitStatus>)> {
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
                    tracing::warn!(process = %r.name, "did not stop on SIGINT; killing it");
                    let _ = r.child.kill();
                    break r.child.wait().ok();
                }
            }
        };
        out.push((r.name.clone(), status));
    }
    out
}

/// Starts processes, watches them and stops them in order: the nodes of the suite, then the
/// observers (see the module documentation).
pub struct Supervisor {
    run_dir: PathBuf,
    /// In start order; a process leaves once it has been waited for.
    running: Vec<Running>,
}

impl Supervisor {
    /// A supervisor writing logs and `pids` to `run_dir` (created); catches stop signals.
    pub fn new(run_dir: &Path) -> Result<Supervisor> {
        catch_stop_signals();
        std::fs::create_dir_all(run_dir)
            .with_context(|| format!("creating the log directory {}", run_dir.display()))?;
        Ok(Supervisor {
            run_dir: run_dir.to_path_buf(),
            running: Vec::new(),
        })
    }

    /// Starts `p` with stderr to `RUN_DIR/NAME.log` and its pid in `RUN_DIR/pids`; for an
    /// observer, waits until it is ready. On failure or a stop signal, everything started so
    /// far is stopped.
    pub fn start(&mut self, p: &Process) -> Result<()> {
        if let Some(signal) = stop_requested() {
            return Err(self.interrupted(signal).into());
        }
        if let Err(e) = self.spawn(p) {
            return Err(self.abort(e));
        }
        if let Role::Observer {
            ready_file,
            ready_within,
            ..
        } = &p.role
        {
            self.wait_ready(ready_file, *ready_within)?;
            tracing::info!(process = %p.name, "ready");
        }
        Ok(())
    }

    fn spawn(&mut self, p: &Process) -> Result<()> {
        let log = self.run_dir.join(format!("{}.log", p.name));
        let err = File::create(&log).with_context(|| format!("creating {}", log.display()))?;
        if let Role::Observer { ready_file, .. } = &p.role {
            let _ = std::fs::remove_file(ready_file);
        }
        let mut cmd = Command::new(&p.program);
        cmd.args(&p.args)
            .stdin(Stdio::null())
            .stderr(Stdio::from(err))
            .stdout(if p.role == Role::Main {
                Stdio::piped()
            } else {
                Stdio::null()
            });
        die_with_parent(&mut cmd);
        tracing::debug!(process = %p.name, program = %p.program.display(), args = ?p.args, "starting");
        let child = cmd
            .spawn()
            .with_context(|| format!("starting {}", p.program.display()))?;
        let pid = child.id();
        self.running.push(Running {
            name: p.name.clone(),
            child,
            log,
            role: p.role.clone(),
        });
        record_pid(&self.run_dir, &p.name, pid)
    }

    /// Waits until the last started process (an observer) has written `ready`.
    fn wait_ready(&mut self, ready: &Path, within: Duration) -> Result<()> {
        let until = Instant::now() + within;
        while !ready.exists() {
            if let Some(signal) = stop_requested() {
                return Err(self.interrupted(signal).into());
            }
            let r = self.running.last_mut().expect("just started");
            if let Some(s) = r.child.try_wait()? {
                let e = anyhow::anyhow!(
                    "{} exited ({s}) before it was ready; its log ({}):\n{}",
                    r.name,
                    r.log.display(),
                    tail(&r.log, 15)
                );
                self.running.pop();
                return Err(self.abort(e));
            }
            if Instant::now() > until {
                let _ = r.child.kill();
                let _ = r.child.wait();
                let e = anyhow::anyhow!(
                    "{} was not ready within {} s; its log ({})",
                    r.name,
                    within.as_secs_f64(),
                    r.log.display()
                );
                self.running.pop();
                return Err(self.abort(e));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok(())
    }

    /// Stops the nodes (SIGINT, `grace`), then the observers; their names, in that order, and
    /// the first observer's failure.
    fn stop(&mut self, grace: Duration) -> (Vec<String>, Result<()>) {
        let (mut observers, mut nodes): (Vec<Running>, Vec<Running>) =
            self.running.drain(..).partition(Running::is_observer);
        let mut stopped: Vec<String> = stop_all(&mut nodes, grace)
            .into_iter()
            .map(|(name, _)| name)
            .collect();
        let mut verdict = Ok(());
        // The last started first.
        for r in observers.iter_mut().rev() {
            let r2 = stop_observer(r);
            stopped.push(r.name.clone());
            if verdict.is_ok() {
                verdict = r2;
            }
        }
        (stopped, verdict)
    }

    /// Stops everything after a failure; returns `e` (an observer's own failure is logged).
    fn abort(&mut self, e: anyhow::Error) -> anyhow::Error {
        if let (_, Err(o)) = self.stop(ABORT_GRACE) {
            tracing::warn!(error = %format!("{o:#}"), "while stopping after an error");
        }
        e
    }

    /// Stops everything after a stop signal.
    fn interrupted(&mut self, signal: &'static str) -> Interrupted {
        let (stopped, verdict) = self.stop(ABORT_GRACE);
        if let Err(o) = verdict {
            tracing::warn!(error = %format!("{o:#}"), "while stopping on {signal}");
        }
        Interrupted { signal, stopped }
    }

    /// Starts `processes` (the suite: one `Role::Main`), waits for the main one (at most
    /// `timeout`), then stops the other nodes and the observers, and returns the main node's
    /// stdout. Fails naming the process when a node dies early, the main one fails or an
    /// observer does not stop cleanly; fails with `Interrupted` on a stop signal.
    pub fn run(mut self, processes: &[Process], timeout: Duration) -> Result<String> {
        let mains = processes.iter().filter(|p| p.role == Role::Main).count();
        if mains != 1
            || processes
                .iter()
                .any(|p| matches!(p.role, Role::Observer { .. }))
        {
            bail!("a run needs exactly one main process and no observer among its nodes");
        }
        for p in processes {
            self.start(p)?;
        }
        let main_idx = self
            .running
            .iter()
            .position(|r| r.role == Role::Main)
            .expect("one main node");
        // The main node's stdout, read on a thread so that a large output cannot block it.
        let mut stdout = self.running[main_idx].child.stdout.take().expect("piped");
        let reader = std::thread::spawn(move || {
            let mut s = String::new();
            let _ = stdout.read_to_string(&mut s);
            s
        });
        let deadline = Instant::now() + timeout;
        let main_status = loop {
            if let Some(signal) = stop_requested() {
                let e = self.interrupted(signal);
                let _ = reader.join();
                return Err(e.into());
            }
            if let Some(s) = self.running[main_idx]
                .child
                .try_wait()
                .context("waiting for the main node")?
            {
                break s;
            }
            let mut died = None;
            for (i, r) in self.running.iter_mut().enumerate() {
                if r.role != Role::Node {
                    continue;
                }
                if let Some(s) = r.child.try_wait().context("watching the nodes")? {
                    died = Some((i, s));
                    break;
                }
            }
            if let Some((i, s)) = died {
                // Waited for: it leaves the list, its pid is no longer ours to signal.
                let Running { name, log, .. } = self.running.remove(i);
                let e = anyhow::anyhow!(
                    "{name} exited ({s}) before the mission ended; the suite was stopped. \
                     Its log ({}):\n{}",
                    log.display(),
                    tail(&log, 15)
                );
                return Err(self.abort(e));
            }
            if Instant::now() > deadline {
                let e = anyhow::anyhow!(
                    "the mission did not end within {:.0} s; the suite was stopped (logs in {})",
                    timeout.as_secs_f64(),
                    self.run_dir.display()
                );
                return Err(self.abort(e));
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        let main_out = reader.join().unwrap_or_default();
        let main = self.running.remove(main_idx);
        let mut nodes: Vec<Running> = Vec::new();
        let mut observers: Vec<Running> = Vec::new();
        for r in self.running.drain(..) {
            if r.is_observer() {
                observers.push(r);
            } else {
                nodes.push(r);
            }
        }
        for (name, status) in stop_all(&mut nodes, END_GRACE) {
            match status {
                Some(s) if s.success() => {}
                Some(s) => tracing::warn!(node = %name, status = %s, "node did not exit cleanly"),
                None => tracing::warn!(node = %name, "node's exit status is unknown"),
            }
        }
        self.running = observers;
        let (_, observed) = self.stop(END_GRACE);
        if !main_status.success() {
            if let Err(o) = observed {
                tracing::warn!(error = %format!("{o:#}"), "while stopping after the main node failed");
            }
            bail!(
                "{} failed ({main_status}); its log ({}):\n{}",
                main.name,
                main.log.display(),
                tail(&main.log, 15)
            );
        }
        observed?;
        Ok(main_out)
    }
}

/// SIGINT to an observer, then waits for it to exit successfully within its `stop_within`
/// (killing it after that).
fn stop_observer(r: &mut Running) -> Result<()> {
    let Role::Observer { stop_within, .. } = r.role else {
        unreachable!("only observers")
    };
    interrupt(&r.child);
    let until = Instant::now() + stop_within;
    let status = loop {
        if let Some(s) = r.child.try_wait()? {
            break s;
        }
        if Instant::now() > until {
            let _ = r.child.kill();
            let _ = r.child.wait();
            bail!(
                "{} did not stop within {} s of SIGINT and was killed; its log ({}):\n{}",
                r.name,
                stop_within.as_secs_f64(),
                r.log.display(),
                tail(&r.log, 15)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    if !status.success() {
        bail!(
            "{} failed ({status}); its log ({}):\n{}",
            r.name,
            r.log.display(),
            tail(&r.log, 15)
        );
    }
    tracing::info!(process = %r.name, "stopped");
    Ok(())
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        if !self.running.is_empty() {
            let _ = self.stop(ABORT_GRACE);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `/bin/sh -c SCRIPT` process.
    fn sh(name: &str, script: &str, role: Role) -> Process {
        Process {
            name: name.into(),
            program: "/bin/sh".into(),
            args: vec!["-c".into(), script.into()],
            role,
        }
    }

    /// The pids a run recorded.
    fn pids(dir: &Path) -> Vec<(String, i32)> {
        std::fs::read_to_string(dir.join("pids"))
            .unwrap_or_default()
            .lines()
            .map(|l| {
                let (n, p) = l.split_once(' ').unwrap();
                (n.to_string(), p.parse().unwrap())
            })
            .collect()
    }

    /// Whether `pid` is a live process (a zombie counts as gone).
    fn alive(pid: i32) -> bool {
        std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
            s.rsplit_once(')')
                .and_then(|(_, r)| r.split_whitespace().next())
                .is_some_and(|st| st != "Z" && st != "X")
        })
    }

    fn observer(dir: &Path) -> Process {
        let ready = dir.join("obs.ready");
        // Ready at once; on SIGINT it notes the time it stopped and exits 0.
        let script = format!(
            "trap 'date +%s%N > {d}/obs.stopped; exit 0' INT; touch {r}; while :; do sleep 0.05; done",
            d = dir.display(),
            r = ready.display()
        );
        sh(
            "obs",
            &script,
            Role::Observer {
                ready_file: ready,
                ready_within: Duration::from_secs(10),
                stop_within: Duration::from_secs(5),
            },
        )
    }

    fn node(dir: &Path, name: &str) -> Process {
        // NAME.up once its trap is set.
        let script = format!(
            "trap 'date +%s%N > {d}/{name}.stopped; exit 0' INT; touch {d}/{name}.up; \
             while :; do sleep 0.05; done",
            d = dir.display()
        );
        sh(name, &script, Role::Node)
    }

    #[test]
    fn the_suite_description_is_built_in_and_checked() {
        let s = SuiteSpec::load(None).unwrap();
        let names: Vec<&str> = s.node.iter().map(|n| n.executable.as_str()).collect();
        assert_eq!(names, ["sim_node", "association_node", "gateway_node"]);
        let e = SuiteSpec::parse("[[node]]\nname='a'\nexecutable='a'\n", "x.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.toml: 0 nodes are marked main"), "{e}");
        let e = SuiteSpec::parse(
            "[[node]]\nname='a'\nexecutable='a'\nmain=true\nper_uav=true\n",
            "y.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("cannot be per_uav"), "{e}");
        // The plan substitutes {config} and {uav} and finds the binaries.
        let tmp = tempfile::tempdir().unwrap();
        for b in ["sim_node", "association_node", "gateway_node"] {
            std::fs::write(tmp.path().join(b), "").unwrap();
        }
        let cfg = tmp.path().join("c.toml");
        let p = plan(&s, &Binaries::only_in(tmp.path()), &cfg, 2, &["--x".into()]).unwrap();
        let names: Vec<&str> = p.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["sim", "association", "gateway_0", "gateway_1"]);
        assert_eq!(p[0].role, Role::Main);
        assert_eq!(p[0].args.last().unwrap(), "--x");
        assert_eq!(p[3].args, ["--config", cfg.to_str().unwrap(), "--uav", "1"]);
        assert_eq!(p[0].program, tmp.path().join("sim_node"));
        // An explicit directory must hold every binary.
        let e = plan(
            &s,
            &Binaries::only_in(&tmp.path().join("none")),
            &cfg,
            2,
            &[],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("sim_node not found"), "{e}");
    }

    #[test]
    fn a_node_with_a_prefix_runs_under_it() {
        let s = SuiteSpec::parse(
            "[[node]]\nname='sim'\nexecutable='sim_node'\nmain=true\nargs=['--config','{config}']\n\
             [[node]]\nname='gateway_{uav}'\nexecutable='gateway_node'\nper_uav=true\n\
             args=['--uav','{uav}']\nprefix=['ip','netns','exec','glo-uav{uav}']\n",
            "p.toml",
        )
        .unwrap();
        let tmp = tempfile::tempdir().unwrap();
        for b in ["sim_node", "gateway_node"] {
            std::fs::write(tmp.path().join(b), "").unwrap();
        }
        let cfg = tmp.path().join("c.toml");
        let p = plan(&s, &Binaries::only_in(tmp.path()), &cfg, 2, &[]).unwrap();
        assert_eq!(p[0].program, tmp.path().join("sim_node"));
        assert_eq!(p[0].args, ["--config", cfg.to_str().unwrap()]);
        let gw = tmp.path().join("gateway_node");
        assert_eq!(p[2].program, PathBuf::from("ip"));
        assert_eq!(
            p[2].args,
            [
                "netns",
                "exec",
                "glo-uav1",
                gw.to_str().unwrap(),
                "--uav",
                "1"
            ]
        );
    }

    #[test]
    fn a_node_binary_not_beside_glo_runs_inside_glo() {
        let s = SuiteSpec::load(None).unwrap();
        let tmp = tempfile::tempdir().unwrap();
        let glo = tmp.path().join("glo");
        std::fs::write(&glo, "").unwrap();
        // Only the association node's binary is beside glo.
        std::fs::write(tmp.path().join("association_node"), "").unwrap();
        let cfg = tmp.path().join("c.toml");
        let p = plan(
            &s,
            &Binaries::beside(&glo).unwrap(),
            &cfg,
            2,
            &["--x".into()],
        )
        .unwrap();
        let c = cfg.to_str().unwrap();
        assert_eq!(p[0].program, glo);
        assert_eq!(p[0].args, ["node", "sim", "--config", c, "--x"]);
        assert_eq!(p[0].role, Role::Main);
        assert_eq!(p[1].program, tmp.path().join("association_node"));
        assert_eq!(p[1].args, ["--config", c]);
        for (u, g) in p[2..].iter().enumerate() {
            assert_eq!(g.program, glo);
            let u = u.to_string();
            assert_eq!(g.args, ["node", "gateway", "--config", c, "--uav", &u]);
        }
        // A program that is no node of glo's is still looked for in the directory only.
        let other = SuiteSpec::parse(
            "[[node]]\nname='a'\nexecutable='other_node'\nmain=true\n",
            "x.toml",
        )
        .unwrap();
        let e = plan(&other, &Binaries::beside(&glo).unwrap(), &cfg, 2, &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("other_node not found in"), "{e}");
        // A node binary older than glo (stale after rebuilding glo alone) is passed over for
        // glo's own copy; under --bin-dir it is used whatever its age.
        let old = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
        std::fs::File::options()
            .write(true)
            .open(tmp.path().join("association_node"))
            .unwrap()
            .set_modified(old)
            .unwrap();
        let p = plan(&s, &Binaries::beside(&glo).unwrap(), &cfg, 2, &[]).unwrap();
        assert_eq!(p[1].program, glo);
        assert_eq!(p[1].args, ["node", "association", "--config", c]);
        for b in ["sim_node", "gateway_node"] {
            std::fs::write(tmp.path().join(b), "").unwrap();
        }
        let p = plan(&s, &Binaries::only_in(tmp.path()), &cfg, 2, &[]).unwrap();
        assert_eq!(p[1].program, tmp.path().join("association_node"));
    }

    #[test]
    fn a_run_stops_the_nodes_then_the_observer_and_returns_the_main_output() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let mut sup = Supervisor::new(dir).unwrap();
        sup.start(&observer(dir)).unwrap();
        assert!(dir.join("obs.ready").exists());
        let suite = [
            sh("main", "sleep 0.3; echo done", Role::Main),
            node(dir, "a"),
            node(dir, "b"),
        ];
        let out = sup.run(&suite, Duration::from_secs(20)).unwrap();
        assert_eq!(out, "done\n");
        for n in ["obs", "main", "a", "b"] {
            assert!(dir.join(format!("{n}.log")).is_file(), "{n}");
        }
        let t = |f: &str| -> u128 {
            std::fs::read_to_string(dir.join(f))
                .unwrap()
                .trim()
                .parse()
                .unwrap()
        };
        // Every node had stopped when the observer was told to.
        assert!(t("a.stopped") <= t("obs.stopped") && t("b.stopped") <= t("obs.stopped"));
        let p = pids(dir);
        assert_eq!(
            p.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>(),
            ["obs", "main", "a", "b"]
        );
        assert!(p.iter().all(|(_, pid)| !alive(*pid)), "{p:?}");
    }

    #[test]
    fn a_node_that_dies_stops_the_run_naming_it_with_its_log() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let mut sup = Supervisor::new(dir).unwrap();
        sup.start(&observer(dir)).unwrap();
        let suite = [
            node(dir, "main").clone_as(Role::Main),
            node(dir, "a"),
            // It dies once the others can take SIGINT (their traps set), not before.
            sh(
                "b",
                &format!(
                    "while [ ! -e {d}/main.up ] || [ ! -e {d}/a.up ]; do sleep 0.01; done; \
                     echo 'b: bad flag --bogus' >&2; exit 3",
                    d = dir.display()
                ),
                Role::Node,
            ),
        ];
        let e = format!(
            "{:#}",
            sup.run(&suite, Duration::from_secs(20)).unwrap_err()
        );
        assert!(
            e.contains("b exited (exit status: 3) before the mission ended")
                && e.contains("b: bad flag --bogus"),
            "{e}"
        );
        // The others were stopped, the observer last.
        assert!(dir.join("main.stopped").exists() && dir.join("obs.stopped").exists());
        let p = pids(dir);
        assert_eq!(p.len(), 4);
        assert!(p.iter().all(|(_, pid)| !alive(*pid)), "{p:?}");
    }

    #[test]
    fn an_observer_that_exits_before_it_is_ready_is_named() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let mut sup = Supervisor::new(dir).unwrap();
        let obs = sh(
            "obs",
            "echo 'cannot open the bag' >&2; exit 1",
            Role::Observer {
                ready_file: dir.join("never"),
                ready_within: Duration::from_secs(10),
                stop_within: Duration::from_secs(5),
            },
        );
        let e = format!("{:#}", sup.start(&obs).unwrap_err());
        assert!(
            e.contains("obs exited (exit status: 1) before it was ready")
                && e.contains("cannot open the bag"),
            "{e}"
        );
        // One that never gets ready is killed after its time.
        let slow = sh(
            "slow",
            "while :; do sleep 0.05; done",
            Role::Observer {
                ready_file: dir.join("never"),
                ready_within: Duration::from_millis(200),
                stop_within: Duration::from_secs(5),
            },
        );
        let e = sup.start(&slow).unwrap_err().to_string();
        assert!(e.contains("slow was not ready within 0.2 s"), "{e}");
        let p = pids(dir);
        assert_eq!(p.len(), 2);
        assert!(p.iter().all(|(_, pid)| !alive(*pid)), "{p:?}");
    }

    impl Process {
        fn clone_as(&self, role: Role) -> Process {
            Process {
                role,
                ..self.clone()
            }
        }
    }
}
