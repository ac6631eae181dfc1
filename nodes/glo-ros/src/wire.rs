//! Conversions between the model's quantities and the messages: sim-time stamps of steps,
//! poses in the `map` frame (ENU, REP-103: x east, y north, z up, metres).

use glo_msgs::builtin_interfaces::Time;
use glo_msgs::geometry_msgs::{Point, Pose, PoseStamped, Quaternion};
use glo_msgs::std_msgs::Header;
use nalgebra::Vector2;

/// The frame of every pose: the scenario's area, origin at its corner (0, 0), ENU.
pub const MAP_FRAME: &str = "map";

/// The sim time of step `t`: t dt seconds.
pub fn stamp(t: usize, dt_s: f64) -> Time {
    Time::from_secs_f64(t as f64 * dt_s)
}

/// The step whose sim time a stamp carries (within 1 us), if any.
pub fn step_of(stamp: &Time, dt_s: f64) -> Option<u32> {
    let ns = stamp.as_nanos();
    let dt_ns = dt_s * 1e9;
    if ns < 0 || dt_ns <= 0.0 {
        return None;
    }
    let k = (ns as f64 / dt_ns).round();
    ((ns as f64 - k * dt_ns).abs() <= 1e3 && k <= f64::from(u32::MAX)).then_some(k as u32)
}

/// A header for step `t` in `frame`.
pub fn header(t: usize, dt_s: f64, frame: &str) -> Header {
    Header {
        stamp: stamp(t, dt_s),
        frame_id: frame.to_string(),
    }
}

/// A point of the map at height `z`.
pub fn point(p: &Vector2<f64>, z: f64) -> Point {
    Point { x: p.x, y: p.y, z }
}

/// The pose of a UAV at `p`, altitude `z`, heading `yaw` (ENU, radians from east), at step `t`.
pub fn pose_stamped(p: &Vector2<f64>, z: f64, yaw: f64, t: usize, dt_s: f64) -> PoseStamped {
    PoseStamped {
        header: header(t, dt_s, MAP_FRAME),
        pose: Pose {
            position: point(p, z),
            orientation: Quaternion::from_yaw(yaw),
        },
    }
}

/// The horizontal position of a pose.
pub fn horizontal(p: &PoseStamped) -> Vector2<f64> {
    Vector2::new(p.pose.position.x, p.pose.position.y)
}

/// Whether a pose's frame is the map frame (an empty frame is taken as the map too).
pub fn in_map_frame(h: &Header) -> bool {
    h.frame_id.is_empty() || h.frame_id == MAP_FRAME || h.frame_id == "/map"
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_and_stamps_round_trip() {
        for t in [0usize, 1, 2, 399, 400] {
            assert_eq!(step_of(&stamp(t, 0.5), 0.5), Some(t as u32));
        }
        assert_eq!(
            stamp(3, 0.5),
            Time {
                sec: 1,
                nanosec: 500_000_000
            }
        );
        // A stamp between steps is no step.
        assert_eq!(
            step_of(
                &Time {
                    sec: 1,
                    nanosec: 250_000_000
                },
                0.5
            ),
            None
        );
        // dt = 0.1 s is not exact in binary; steps still round trip.
        for t in [0usize, 7, 1999] {
            assert_eq!(step_of(&stamp(t, 0.1), 0.1), Some(t as u32));
        }
    }
}
