//! Distance of a state to the nominal orbit on the zero-dynamics manifold: the invariance error
//! that the NMPC drives down at the end of each DS window and the env rewards.

use crate::control::hzd::output_error;
use crate::control::zero_dynamics::NominalOrbit;
use crate::model::state::BipedState;
use crate::model::Gait;

/// Time scale that puts velocity errors on the footing of angle errors \[s\] (0.1 s: a velocity error
/// of 1 rad/s counts as much as 0.1 rad of position error).
pub const INVARIANCE_TIME_SCALE: f64 = 0.1;

/// Parts of the invariance error of one state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InvarianceError {
    /// `|y|`, distance to the virtual constraints \[rad\].
    pub output: f64,
    /// `|y'|` [rad/s].
    pub output_rate: f64,
    /// `q1' - q1'_nominal(theta)` [rad/s].
    pub phase_velocity: f64,
    /// `sqrt(|y|^2 + (t_s |y'|)^2 + (t_s dq1')^2)` with `t_s` = [`INVARIANCE_TIME_SCALE`] \[rad\].
    pub total: f64,
}

/// The invariance error of `state` against `gait` and its nominal `orbit` (`Biped::invariance_error`
/// for a system's). The phase-velocity
/// part is NaN where the nominal orbit is not defined (outside its table, or past a stall).
pub fn invariance_error(gait: &Gait, orbit: &NominalOrbit, state: &BipedState) -> InvarianceError {
    let out = output_error(gait, &state.q(), &state.qd());
    let phase_velocity = orbit.phase_velocity_error(out.theta, state.qde[0]);
    let output = out.y.norm();
    let output_rate = out.y_dot.norm();
    let ts = INVARIANCE_TIME_SCALE;
    let total = (output * output + (ts * output_rate).powi(2) + (ts * phase_velocity).powi(2)).sqrt();
    InvarianceError { output, output_rate, phase_velocity, total }
}
