//! `sim_node`: the ground truth of a GLo mission (see `glo_nodes::sim`); its command line is
//! `glo_nodes::cli::sim`.

fn main() -> std::process::ExitCode {
    glo_nodes::cli::sim::main_from(std::env::args_os())
}
