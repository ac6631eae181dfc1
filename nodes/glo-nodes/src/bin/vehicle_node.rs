//! `vehicle_node`: stand-in autopilots, one per UAV (see `glo_nodes::standin`); its command
//! line is `glo_nodes::cli::vehicle`.

fn main() -> std::process::ExitCode {
    glo_nodes::cli::vehicle::main_from(std::env::args_os())
}
