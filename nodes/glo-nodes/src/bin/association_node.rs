//! `association_node`: Algorithm 1 on every gain update (see `glo_nodes::associator`); its
//! command line is `glo_nodes::cli::association`.

fn main() -> std::process::ExitCode {
    glo_nodes::cli::association::main_from(std::env::args_os())
}
