//! `gateway_node --uav N`: one UAV's gateway flying a policy (see `glo_nodes::gateway`); its
//! command line is `glo_nodes::cli::gateway`.

fn main() -> std::process::ExitCode {
    glo_nodes::cli::gateway::main_from(std::env::args_os())
}
