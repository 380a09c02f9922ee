//! Layer 4, the simulator: the system (parameters validated once, the nominal orbit derived),
//! the integrators, one DS control interval, single support with pushes, whole gait steps, starting
//! states and recording. The phase functions are pure: the system by `&`, the state by `&` in and
//! a new state out. Uses the layers below.

pub mod hybrid;
pub mod integrate;
pub mod push;
pub mod record;
pub mod single_support;
pub mod start;
pub mod system;
pub mod window;

use nalgebra::Vector2;

/// Mechanical power of the hip motors `|u2 q2'| + |u3 q3'|` [W]: motors that do not recover
/// energy, so negative work costs as much as positive (docs/MODEL.md, cost of transport).
pub(crate) fn hip_power(torque: &Vector2<f64>, qd2: f64, qd3: f64) -> f64 {
    (torque[0] * qd2).abs() + (torque[1] * qd3).abs()
}
