//! The node binaries' command lines as library functions (busybox style): `sim_node`,
//! `association_node` and `gateway_node` are one-line wrappers around [`sim::main_from`],
//! [`association::main_from`] and [`gateway::main_from`], and `glo node KIND ARGS...` runs the
//! same functions inside `glo` (which `glo mission` falls back to when a node binary is not
//! beside it). Either way a node parses the same flags, prints the same help, logs the same way
//! (`glo_ros::logging`), writes the same stdout and exits with the same code: 0, 1 after an
//! error (printed on stderr as `Error: ...`, as a `main` returning `Result` does), or clap's
//! code for `--help`/`--version` (0) and a bad command line (2).

pub mod association;
pub mod gateway;
pub mod sim;

use std::ffi::OsString;
use std::io::Write;
use std::process::ExitCode;

/// One node of the suite.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Node {
    Sim,
    Association,
    Gateway,
}

impl Node {
    /// Every node, in the suite's start order.
    pub const ALL: [Node; 3] = [Node::Sim, Node::Association, Node::Gateway];

    /// Its name in `glo node NAME`: `sim`, `association`, `gateway`.
    pub fn name(self) -> &'static str {
        match self {
            Node::Sim => "sim",
            Node::Association => "association",
            Node::Gateway => "gateway",
        }
    }

    /// Its binary's name (without `EXE_SUFFIX`): `sim_node`, `association_node`, `gateway_node`.
    pub fn executable(self) -> &'static str {
        match self {
            Node::Sim => "sim_node",
            Node::Association => "association_node",
            Node::Gateway => "gateway_node",
        }
    }

    /// The node called `name` in `glo node NAME`.
    pub fn from_name(name: &str) -> Option<Node> {
        Node::ALL.into_iter().find(|n| n.name() == name)
    }

    /// The node whose binary is `executable`.
    pub fn from_executable(executable: &str) -> Option<Node> {
        Node::ALL.into_iter().find(|n| n.executable() == executable)
    }

    /// Runs the node's `main` on `args` (the first is the program name, as in `std::env::args_os`)
    /// and returns the exit code its binary would exit with (see the module documentation).
    pub fn status_from<I, T>(self, args: I) -> u8
    where
        I: IntoIterator<Item = T>,
        T: Into<OsString> + Clone,
    {
        match self {
            Node::Sim => run_main(args, sim::run),
            Node::Association => run_main(args, association::run),
            Node::Gateway => run_main(args, gateway::run),
        }
    }
}

/// A node's `main`: logging first, then `C` parsed from `args` (clap prints its help, version
/// or error and its exit code is returned), then `body`; an error is printed as a `main`
/// returning `anyhow::Result` prints it (`Error: {e:?}`, on stderr) and gives 1.
fn run_main<C, I, T>(args: I, body: fn(C) -> anyhow::Result<()>) -> u8
where
    C: clap::Parser,
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    glo_ros::logging::init();
    let cli = match C::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            // Help and version on stdout, errors on stderr, as `clap::Error::exit` does.
            let _ = e.print();
            return u8::try_from(e.exit_code()).unwrap_or(1);
        }
    };
    match body(cli) {
        Ok(()) => 0,
        Err(e) => {
            let _ = writeln!(std::io::stderr(), "Error: {e:?}");
            1
        }
    }
}

/// The `ExitCode` of a status from [`Node::status_from`].
fn exit_code(status: u8) -> ExitCode {
    ExitCode::from(status)
}
