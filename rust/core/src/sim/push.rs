//! External pushes in single support.

use nalgebra::{Vector2, Vector3};

use crate::error::BipedError;
use crate::model::params::BipedModel;
use crate::physics::dynamics::pinned_dynamics;
use crate::physics::kinematics::sin_cos;

/// `theta` (the stance foot is pinned, so the ground takes the reaction impulse).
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
