//! `glo node sim|association|gateway|vehicle ARGS...` (hidden from `glo --help`): one node of the suite
//! inside `glo`, with the node binary's own command line (`glo_nodes::cli`). `glo mission` runs
//! a node this way when its binary is not beside `glo` (see `mission::launch::plan`), so that
//! `cargo run -- mission`, which builds only `glo`, flies a whole mission.

use std::ffi::OsString;

use anyhow::Result;
use clap::Args;
use glo_nodes::cli::Node;

#[derive(Args)]
pub struct NodeArgs {
    /// The node.
    #[arg(value_name = "sim|association|gateway|vehicle", value_parser = ["sim", "association", "gateway", "vehicle"])]
    node: String,
    /// The node's own arguments, passed to it untouched (`glo node sim --help` lists them).
    #[arg(
        value_name = "ARGS",
        trailing_var_arg = true,
        allow_hyphen_values = true
    )]
    args: Vec<OsString>,
}

/// Runs the node on its arguments as its binary would (`sim_node` ... as the program name) and
/// exits with the binary's exit code.
pub fn node(a: NodeArgs) -> Result<()> {
    let node = Node::from_name(&a.node).expect("clap checked the name");
    let argv = std::iter::once(OsString::from(node.executable())).chain(a.args);
    match node.status_from(argv) {
        0 => Ok(()),
        // The node has printed its error (or clap's usage message) already.
        status => std::process::exit(i32::from(status)),
    }
}
