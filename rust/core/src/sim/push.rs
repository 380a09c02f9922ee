//! External pushes in single support.

use nalgebra::{Vector2, Vector3};

use crate::error::BipedError;
use crate::model::params::BipedModel;
use crate::physics::dynamics::pinned_dynamics;
use crate::physics::kinematics::sin_cos;

/// First phase `theta` of single support at which the env's random pushes happen.
pub const PUSH_PHASE_START: f64 = 0.2;
/// Width of the phase interval of the env's random pushes: `theta` is drawn in
/// `[PUSH_PHASE_START, PUSH_PHASE_START + PUSH_PHASE_SPAN]` = [0.2, 0.8].
pub const PUSH_PHASE_SPAN: f64 = 0.6;

/// A push: an impulse on the hip at the single-support phase `theta` (the stance foot is pinned, so
/// the ground takes the reaction impulse).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Push {
    /// Phase at which the push happens.
    pub theta: f64,
    /// Impulse on the hip `(x, y)` [N s].
    pub impulse: Vector2<f64>,
}

/// The velocity jump of a push on the pinned model: `dq' = D_s^-1 J_hip^T P`.
pub(crate) fn push_velocity_change(
    model: &BipedModel,
    q: &Vector3<f64>,
    qd: &Vector3<f64>,
    impulse: &Vector2<f64>,
) -> Result<Vector3<f64>, BipedError> {
    let l = model.leg_length;
    let (s, c) = sin_cos(q[0]);
    // d hip / d q on the pinned manifold: only q1 moves the hip.
    let generalized = Vector3::new(l * (c * impulse[0] - s * impulse[1]), 0.0, 0.0);
    let mass = pinned_dynamics(model, q, qd).mass;
    Ok(mass.cholesky().ok_or(BipedError::Singular { what: "pinned mass matrix" })?.solve(&generalized))
}
