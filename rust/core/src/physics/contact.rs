//! Unilateral point-foot contact with Coulomb friction, and the constrained (KKT) dynamics that
//! give the ground reaction forces.
//!
//! With the feet in `contacts` held on the ground, `D q'' - J^T lambda = Q - H` and
//! `J q'' = -J' q' - (2/tau) J q' - (1/tau^2) (p - p_anchor)` (Baumgarte stabilisation, the paper's
//! "damping term" made explicit). Solved by the Schur complement `J D^-1 J^T`.

use nalgebra::{SMatrix, SVector};

use crate::error::BipedError;
use crate::model::params::BipedModel;
use crate::model::state::Vector5;
use crate::model::ContactState;
use crate::physics::dynamics::{floating_dynamics_at, FloatingSolver};
use crate::physics::kinematics::{foot_bias_acceleration_at, foot_jacobian_at, foot_position_at, Angles, Foot};

/// Ground reaction force at one foot, or an impact impulse: tangential along +x, normal along +y
/// \[N\] (or [N s] for impulses).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GroundForce {
    /// Tangential component, positive forward \[N\].
    pub tangential: f64,
    /// Normal component, positive pushing the foot up \[N\].
    pub normal: f64,
}

impl GroundForce {
    /// `mu * lambda_N - |lambda_T|`: positive inside the friction cone \[N\].
    pub fn friction_margin(&self, mu: f64) -> f64 {
        mu * self.normal - self.tangential.abs()
    }
    /// `|lambda_T| / lambda_N` (infinite when the normal force is not positive).
    pub fn friction_ratio(&self) -> f64 {
        if self.normal > 0.0 {
            self.tangential.abs() / self.normal
        } else {
            f64::INFINITY
        }
    }
    /// Inside the closed friction cone with a non-negative normal component.
    pub fn in_cone(&self, mu: f64) -> bool {
        self.normal >= 0.0 && self.friction_margin(mu) >= 0.0
    }
}

/// Ground reaction forces; `None` for a foot not in contact.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactForces {
    /// Force on the stance foot.
    pub stance: Option<GroundForce>,
    /// Force on the swing (rear) foot.
    pub swing: Option<GroundForce>,
}

impl ContactForces {
    /// Smallest friction margin over the feet in contact (`+inf` with none).
    pub fn min_friction_margin(&self, mu: f64) -> f64 {
        [self.stance, self.swing].iter().flatten().map(|f| f.friction_margin(mu)).fold(f64::INFINITY, f64::min)
    }
    /// Sum of the forces in contact, as a vector (x, y) \[N\].
    pub fn total(&self) -> nalgebra::Vector2<f64> {
        [self.stance, self.swing].iter().flatten().map(|f| nalgebra::Vector2::new(f.tangential, f.normal)).sum()
    }
}

/// Horizontal positions of the contact points the Baumgarte term holds the feet at \[m\].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Anchors {
    /// Stance-foot contact point x \[m\].
    pub stance: f64,
    /// Swing-foot contact point x \[m\] (used only when that foot is in contact).
    pub swing: f64,
}

/// Result of the constrained dynamics.
#[derive(Clone, Copy, Debug)]
pub struct ConstrainedMotion {
    /// Floating accelerations `q_e''`.
    pub qdd: Vector5,
    /// Ground reaction forces at the feet in contact \[N\].
    pub forces: ContactForces,
}

fn solve_kkt<const N: usize>(
    chol: &FloatingSolver,
    free_accel: &Vector5,
    jac: &SMatrix<f64, N, 5>,
    gamma: &SVector<f64, N>,
) -> Option<(Vector5, SVector<f64, N>)> {
    let dinv_jt = chol.solve(&jac.transpose());
    let schur = jac * dinv_jt;
    let lambda = crate::physics::linalg::Cholesky::new(&schur)?.solve(&(gamma - jac * free_accel));
    Some((free_accel + dinv_jt * lambda, lambda))
}

/// The feet the constrained dynamics hold on the ground, where, and how stiffly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactHold {
    /// The feet held.
    pub contacts: ContactState,
    /// Where each held foot is held.
    pub anchors: Anchors,
    /// Baumgarte time constant of the constraint stabilisation \[s\].
    pub time_constant: f64,
}

/// Jacobian and right-hand side `J q'' = gamma` of `foot`'s contact held by `hold`.
fn constraint_row(
    model: &BipedModel,
    angles: &Angles,
    qe: &Vector5,
    qde: &Vector5,
    foot: Foot,
    hold: &ContactHold,
) -> (SMatrix<f64, 2, 5>, nalgebra::Vector2<f64>) {
    let anchor_x = match foot {
        Foot::Stance => hold.anchors.stance,
        Foot::Swing => hold.anchors.swing,
    };
    let time_constant = hold.time_constant;
    let jac = foot_jacobian_at(model, angles, foot);
    let position_error = foot_position_at(model, angles, qe, foot) - nalgebra::Vector2::new(anchor_x, 0.0);
    let velocity = jac * qde;
    let rate = 1.0 / time_constant;
    let gamma = -foot_bias_acceleration_at(model, angles, qde, foot) - (2.0 * rate) * velocity - position_error * (rate * rate);
    (jac, gamma)
}

/// Accelerations and ground forces of the floating model with `contacts` enforced.
///
/// `generalized` is the applied generalized force `B u + Q_thrust`. `time_constant` \[s\] is the
/// Baumgarte time constant of the constraint stabilisation.
pub fn constrained_dynamics(
    model: &BipedModel,
    qe: &Vector5,
    qde: &Vector5,
    generalized: &Vector5,
    contacts: ContactState,
    anchors: &Anchors,
    time_constant: f64,
) -> Result<ConstrainedMotion, BipedError> {
    constrained_dynamics_at(
        model,
        &Angles::of_floating(qe),
        qe,
        qde,
        generalized,
        &ContactHold { contacts, anchors: *anchors, time_constant },
    )
}

/// [`constrained_dynamics`] with the configuration's angles already evaluated and the contacts
/// held by `hold`.
pub(crate) fn constrained_dynamics_at(
    model: &BipedModel,
    angles: &Angles,
    qe: &Vector5,
    qde: &Vector5,
    generalized: &Vector5,
    hold: &ContactHold,
) -> Result<ConstrainedMotion, BipedError> {
    let contacts = hold.contacts;
    let dynamics = floating_dynamics_at(model, angles, qde);
    let chol = FloatingSolver::new(&dynamics.mass).ok_or(BipedError::Singular { what: "floating mass matrix" })?;
    let free_accel = chol.solve(&(generalized - dynamics.bias));
    let singular = BipedError::Singular { what: "contact Schur complement" };
    let force = |t: f64, n: f64| Some(GroundForce { tangential: t, normal: n });
    match (contacts.stance, contacts.swing) {
        (false, false) => Ok(ConstrainedMotion { qdd: free_accel, forces: ContactForces::default() }),
        (true, true) => {
            let (j1, g1) = constraint_row(model, angles, qe, qde, Foot::Stance, hold);
            let (j2, g2) = constraint_row(model, angles, qe, qde, Foot::Swing, hold);
            let jac = SMatrix::<f64, 4, 5>::from_rows(&[j1.row(0), j1.row(1), j2.row(0), j2.row(1)]);
            let gamma = SVector::<f64, 4>::new(g1[0], g1[1], g2[0], g2[1]);
            let (qdd, lambda) = solve_kkt(&chol, &free_accel, &jac, &gamma).ok_or(singular)?;
            Ok(ConstrainedMotion { qdd, forces: ContactForces { stance: force(lambda[0], lambda[1]), swing: force(lambda[2], lambda[3]) } })
        }
        (stance, _) => {
            let foot = if stance { Foot::Stance } else { Foot::Swing };
            let (jac, gamma) = constraint_row(model, angles, qe, qde, foot, hold);
            let (qdd, lambda) = solve_kkt(&chol, &free_accel, &jac, &gamma).ok_or(singular)?;
            let f = force(lambda[0], lambda[1]);
            let forces = if stance { ContactForces { stance: f, swing: None } } else { ContactForces { stance: None, swing: f } };
            Ok(ConstrainedMotion { qdd, forces })
        }
    }
}
