//! Logs through `tracing` to stderr; `RUST_LOG` filters (default `DEFAULT_FILTER`: `info`,
//! RustDDS and ros2-client at `error`). Every process that runs DDS uses it: the node binaries
//! and `glo` (whose `record` and `replay` run DDS in process).
//!
//! The default filter silences one RustDDS error that every node logs once: ros2-client 0.12.1's
//! spinner subscribes to `/clock` as `builtin_interfaces/Time` (rclcpp uses
//! `rosgraph_msgs/Clock`, which the sim node publishes; both are the same CDR bytes), and
//! RustDDS's discovery database reports the two type names of one topic as "Inconsistent topic
//! update". It also silences RustDDS's UDP listener, which on a loopback-only participant
//! (`--loopback`; `lo` has no multicast here) logs failed multicast joins and leaves that do not
//! matter: same-host peers are found through RustDDS's localhost unicast discovery. A socket that
//! cannot be opened still fails the node's start. `RUST_LOG=info` shows everything again.

/// The filter when `RUST_LOG` is unset or invalid.
pub const DEFAULT_FILTER: &str = "info,ort=warn,ros2_client=error,rustdds=error,\
                                  rustdds::discovery::discovery_db=off,\
                                  rustdds::network::udp_listener=off";

/// Installs the stderr subscriber (once per process; later calls do nothing).
pub fn init() {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| DEFAULT_FILTER.into()),
        )
        .with_writer(std::io::stderr)
        // Colours only on a terminal: `glo mission` sends each node's log to a file.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_filter_parses_and_silences_the_dds_noise() {
        assert!(!DEFAULT_FILTER.contains(' '), "{DEFAULT_FILTER}");
        tracing_subscriber::EnvFilter::try_new(DEFAULT_FILTER).unwrap();
        for d in [
            "rustdds=error",
            "rustdds::discovery::discovery_db=off",
            "rustdds::network::udp_listener=off",
        ] {
            assert!(DEFAULT_FILTER.split(',').any(|x| x == d), "{d}");
        }
    }
}
