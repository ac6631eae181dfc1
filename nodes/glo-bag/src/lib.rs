//! rosbag2 bags of the GLo node suite, without ROS 2: the MCAP bag writer and reader
//! (`bag`, `metadata`, `schema`, `types`), the recorder that subscribes to a running suite
//! like `ros2 bag record` (`record`), the player that publishes a bag back onto DDS like
//! `ros2 bag play` (`replay`), and the paper's Fig. 6 for any recorded mission or trace
//! (`plot`).
//!
//! A bag is what `ros2 bag record -s mcap` writes: a directory with `metadata.yaml` and an MCAP
//! file of profile `ros2`, schemas in `ros2msg` (full definitions), messages in CDR. The tests
//! read GLo's bags with two independent readers (rosbags and mcap-ros2-support) and replay
//! bags written by rosbags (`tests/python/test_bag.py`).

pub mod bag;
pub mod metadata;
pub mod plot;
pub mod record;
pub mod replay;
pub mod schema;
pub mod types;

pub use bag::{reindex, Bag, BagMessage, BagSummary, BagWriter, WriteOptions};
pub use metadata::{BagMetadata, OfferedQos};
pub use types::{Decoded, MsgType};
