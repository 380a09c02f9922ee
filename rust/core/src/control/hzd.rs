//! Virtual-constraint controller: feedback linearisation plus PD on `y = q_a - h_d(theta)`.
//!
//! Every joint-level law in the crate is written as an [`OutputTarget`]: "make
//! `q_a'' - coupling * q1'' = accel`". The HZD law of the paper is one target
//! ([`hzd_target`]); a reference governor supplies another. The torque that realises a target on the
//! pinned dynamics is [`feedback_linearizing_torque`] (the paper's `u = -(LgLfh)^-1 (Lf^2 h + v)`).

use nalgebra::{Matrix2, SMatrix, Vector2, Vector3};

use crate::error::{require_positive, BipedError};
use crate::model::gait::{ConstraintEval, Gait};
use crate::physics::dynamics::{actuation_pinned, PinnedDynamics};

/// Parameters of the single-support joint controller: the gains of the output PD loop
/// `v = kp y + kd y'` (the same for both outputs) and its hip-torque limit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlParams {
    /// Proportional gain [1/s^2] (default: 400, natural frequency 20 rad/s).
    pub kp: f64,
    /// Derivative gain [1/s] (default: 40, critical damping).
    pub kd: f64,
    /// Hip-torque limit of the single-support controller [N m], each of u2, u3: the saturation of
    /// the plain law and the governor's `u_max` (default: `f64::INFINITY`, i.e. the actuator limit
    /// `BipedModel::torque_limit` alone applies). The effective single-support limit is
    /// `min(single_support_torque_limit, BipedModel::torque_limit)`
    /// ([`crate::Biped::single_support_torque_limit`]); the DS window is held to the actuator limit
    /// only. Read it as the actuator's continuous rating (the ~0.23 s stance) against its peak
    /// rating for the 20 ms window: the ERG presets of the paper's Fig. 9 set this field
    /// (`studies::fig9::preset_system`, docs/MODEL.md §12, "ERG presets"). Must be > 0 (not NaN).
    pub single_support_torque_limit: f64,
}

impl Default for ControlParams {
    fn default() -> Self {
        Self { kp: 400.0, kd: 40.0, single_support_torque_limit: f64::INFINITY }
    }
}

impl ControlParams {
    /// Checks the gains (finite, > 0) and the single-support torque limit (> 0, not NaN; `inf` means
    /// no limit beyond the actuator's).
    pub fn validate(&self) -> Result<(), BipedError> {
        require_positive(&[("kp", self.kp), ("kd", self.kd)])?;
        let u = self.single_support_torque_limit;
        if u.is_nan() || u <= 0.0 {
            return Err(BipedError::InvalidParameter {
                name: "single_support_torque_limit",
                reason: format!("must be > 0 [N m] (inf: the actuator limit torque_limit applies), got {u}"),
            });
        }
        Ok(())
    }
}

/// Joint-level goal: `q_a'' - coupling * q1'' = accel`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutputTarget {
    /// Coefficient of the unactuated acceleration `q1''` [rad/rad].
    pub coupling: Vector2<f64>,
    /// Right-hand side [rad/s^2].
    pub accel: Vector2<f64>,
}

/// Output of the virtual constraints at a state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutputError {
    /// Phase `theta`.
    pub theta: f64,
    /// Phase velocity `theta'` [1/s].
    pub theta_dot: f64,
    /// `y = q_a - h_d(theta)` \[rad\].
    pub y: Vector2<f64>,
    /// `y' = q_a' - h_d'(theta) theta'` [rad/s].
    pub y_dot: Vector2<f64>,
}

/// Evaluates the virtual-constraint outputs.
pub fn output_error(gait: &Gait, q: &Vector3<f64>, qd: &Vector3<f64>) -> OutputError {
    output_with_constraints(gait, q, qd).0
}

/// The outputs together with the constraint evaluation they used (the controller needs both;
/// evaluating the Bezier polynomials once is worth it in the inner loop).
fn output_with_constraints(gait: &Gait, q: &Vector3<f64>, qd: &Vector3<f64>) -> (OutputError, ConstraintEval) {
    let inv_span = 1.0 / gait.phase_span();
    let theta = (q[0] - gait.q1_start) * inv_span;
    let theta_dot = qd[0] * inv_span;
    let h = gait.constraints(theta);
    let out = OutputError {
        theta,
        theta_dot,
        y: Vector2::new(q[1] - h.value[0], q[2] - h.value[1]),
        y_dot: Vector2::new(qd[1] - h.d1[0] * theta_dot, qd[2] - h.d1[1] * theta_dot),
    };
    (out, h)
}

/// The paper's HZD law: `y'' = -kp y - kd y'`, with `y'' = q_a'' - h_d' theta'' - h_d'' theta'^2`.
pub fn hzd_target(gait: &Gait, gains: &ControlParams, q: &Vector3<f64>, qd: &Vector3<f64>) -> OutputTarget {
    let (out, h) = output_with_constraints(gait, q, qd);
    let inv_span = 1.0 / gait.phase_span();
    let td2 = out.theta_dot * out.theta_dot;
    OutputTarget {
        coupling: Vector2::new(h.d1[0], h.d1[1]) * inv_span,
        accel: Vector2::new(h.d2[0], h.d2[1]) * td2 - gains.kp * out.y - gains.kd * out.y_dot,
    }
}

/// The pinned dynamics solved for the accelerations as an affine function of the hip torques:
/// `q'' = free + gain u`, with `free = D^-1 (external - H)` and `gain = D^-1 B` (one Cholesky
/// factorisation, shared by the controller and the integrator).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PinnedResponse {
    /// Accelerations with zero torque [rad/s^2].
    pub free: Vector3<f64>,
    /// Acceleration per unit torque [rad/s^2 / N m].
    pub gain: SMatrix<f64, 3, 2>,
}

impl PinnedResponse {
    /// Solves `pinned` with the extra generalized force `external` (the thrust, pinned coordinates).
    pub fn new(pinned: &PinnedDynamics, external: &Vector3<f64>) -> Result<Self, BipedError> {
        let chol = pinned.mass.cholesky().ok_or(BipedError::Singular { what: "pinned mass matrix" })?;
        Ok(Self { free: chol.solve(&(external - pinned.bias)), gain: chol.solve(&actuation_pinned()) })
    }

    /// Accelerations under the torques `u`.
    pub fn accel(&self, u: &Vector2<f64>) -> Vector3<f64> {
        self.free + self.gain * u
    }

    /// Hip torques that realise `target` exactly, before saturation [N m].
    pub fn torque_for(&self, target: &OutputTarget) -> Result<Vector2<f64>, BipedError> {
        // Output map H_y = [-coupling, I]: q_a'' - coupling q1''.
        let mut hy = SMatrix::<f64, 2, 3>::zeros();
        hy[(0, 0)] = -target.coupling[0];
        hy[(1, 0)] = -target.coupling[1];
        hy[(0, 1)] = 1.0;
        hy[(1, 2)] = 1.0;
        let decoupling: Matrix2<f64> = hy * self.gain; // L_g L_f h
        let inverse = decoupling.try_inverse().ok_or(BipedError::Singular { what: "decoupling matrix LgLfh" })?;
        Ok(inverse * (target.accel - hy * self.free))
    }
}

/// Hip torques that realise `target` exactly on the pinned dynamics with the extra generalized
/// force `external` (the thrust, in pinned coordinates), before saturation [N m].
pub fn feedback_linearizing_torque(
    pinned: &PinnedDynamics,
    external: &Vector3<f64>,
    target: &OutputTarget,
) -> Result<Vector2<f64>, BipedError> {
    PinnedResponse::new(pinned, external)?.torque_for(target)
}

/// Saturates each torque to `[-limit, limit]`.
pub fn saturate(u: &Vector2<f64>, limit: f64) -> Vector2<f64> {
    u.map(|v| v.clamp(-limit, limit))
}
