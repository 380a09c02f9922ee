//! Inelastic foot impacts (Hurmuzlu and Marghitu) with a unilateral check, and the leg relabelling.
//!
//! When the swing foot lands while the stance foot is on the ground, the two-point impact
//! `[D -J^T; J 0] [q'+; Lambda] = [D q'-; 0]` with both feet in `J` is tried first. It holds if
//! both normal impulses push. Otherwise the foot that was already down separates and the
//! single-contact impact (landing foot only) applies, which holds if the landing impulse pushes and
//! the released foot does not move into the ground. These are the complementarity conditions of an
//! inelastic impact with sticking feet; when neither law meets them the outcome is flagged
//! inconsistent (it happens far from any gait) and the simulator ends the rollout as `numerical`.
//! See docs/MODEL.md §5.

use nalgebra::{Const, SMatrix, SVector, Vector3};

use crate::error::BipedError;
use crate::model::params::BipedModel;
use crate::model::state::Vector5;
use crate::model::{BipedState, Phase};
use crate::physics::contact::GroundForce;
use crate::physics::dynamics::{floating_dynamics, FloatingSolver};
use crate::physics::kinematics::foot_position;
use crate::physics::kinematics::{foot_jacobian, Foot};

/// Which impact law applied.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ImpactKind {
    /// Both feet stay on the ground after the impact.
    TwoPoint,
    /// The foot that was already down separates; only the landing foot is held.
    SingleContact,
}

/// Result of a touchdown impact of the swing foot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImpactOutcome {
    /// Impact law that applied.
    pub kind: ImpactKind,
    /// Post-impact floating velocities `q_e'+` (labels of the pre-impact step).
    pub qde_post: Vector5,
    /// Impulse on the landing (swing) foot [N s].
    pub landing_impulse: GroundForce,
    /// Impulse on the stance foot [N s]: zero in the single-contact case.
    pub other_impulse: GroundForce,
    /// Normal impulse the rejected two-point impact would have applied at the stance foot [N s]
    /// (negative: pulling); `None` when the two-point impact was admissible.
    pub rejected_pull: Option<f64>,
    /// Both applied impulses lie inside the friction cone.
    pub in_friction_cone: bool,
    /// The applied law meets the unilateral conditions (pushing normal impulses, released foot not
    /// moving into the ground).
    pub consistent: bool,
}

/// Slack on the released foot's normal velocity in the consistency check [m/s].
const RELEASE_VELOCITY_TOLERANCE: f64 = 1e-9;

fn impulse<const N: usize>(
    chol: &FloatingSolver,
    jac: &SMatrix<f64, N, 5>,
    qde_pre: &Vector5,
) -> Result<(Vector5, SVector<f64, N>), BipedError>
where
    Const<N>: nalgebra::DimMin<Const<N>, Output = Const<N>>,
{
    let dinv_jt = chol.solve(&jac.transpose());
    let schur = jac * dinv_jt;
    let lambda = schur.cholesky().ok_or(BipedError::Singular { what: "impact Schur complement" })?.solve(&(-jac * qde_pre));
    Ok((qde_pre + dinv_jt * lambda, lambda))
}

/// Impact of the swing foot landing while the stance foot is on the ground.
pub fn swing_foot_impact(model: &BipedModel, qe: &Vector5, qde_pre: &Vector5) -> Result<ImpactOutcome, BipedError> {
    let dynamics = floating_dynamics(model, qe, qde_pre);
    let chol = FloatingSolver::new(&dynamics.mass).ok_or(BipedError::Singular { what: "floating mass matrix" })?;
    let j1 = foot_jacobian(model, qe, Foot::Stance);
    let j2 = foot_jacobian(model, qe, Foot::Swing);
    let mu = model.friction;
    let both = SMatrix::<f64, 4, 5>::from_rows(&[j1.row(0), j1.row(1), j2.row(0), j2.row(1)]);
    let (qde_post, lambda) = impulse(&chol, &both, qde_pre)?;
    if lambda[1] >= 0.0 && lambda[3] >= 0.0 {
        let other = GroundForce { tangential: lambda[0], normal: lambda[1] };
        let landing = GroundForce { tangential: lambda[2], normal: lambda[3] };
        return Ok(ImpactOutcome {
            kind: ImpactKind::TwoPoint,
            qde_post,
            landing_impulse: landing,
            other_impulse: other,
            rejected_pull: None,
            in_friction_cone: landing.in_cone(mu) && other.in_cone(mu),
            consistent: true,
        });
    }
    let (qde_post, lambda_single) = impulse(&chol, &j2, qde_pre)?;
    let landing = GroundForce { tangential: lambda_single[0], normal: lambda_single[1] };
    let released_velocity = (j1 * qde_post)[1];
    Ok(ImpactOutcome {
        kind: ImpactKind::SingleContact,
        qde_post,
        landing_impulse: landing,
        other_impulse: GroundForce::default(),
        rejected_pull: Some(lambda[1]),
        in_friction_cone: landing.in_cone(mu),
        consistent: landing.normal >= 0.0 && released_velocity >= -RELEASE_VELOCITY_TOLERANCE,
    })
}

/// Leg relabelling `R`: the landing leg becomes the stance leg. Joint part
/// `q+ = (q1 + q2, -q2, q2 + q3)` (absolute swing angle becomes the stance angle, the absolute torso
/// angle is unchanged); the hip coordinates are unchanged. `R R = I`.
pub fn relabel_joints(q: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(q[0] + q[1], -q[1], q[1] + q[2])
}

/// [`relabel_joints`] applied to floating coordinates (or velocities: the map is linear).
pub fn relabel(qe: &Vector5) -> Vector5 {
    let q = relabel_joints(&Vector3::new(qe[0], qe[1], qe[2]));
    Vector5::new(q[0], q[1], q[2], qe[3], qe[4])
}

/// Applies the swing-foot impact and the relabelling to a pre-impact single-support state.
pub fn apply_swing_impact(model: &BipedModel, pre: &BipedState) -> Result<(BipedState, ImpactOutcome), BipedError> {
    let impact = swing_foot_impact(model, &pre.qe, &pre.qde)?;
    let landing_x = foot_position(model, &pre.qe, Foot::Swing)[0];
    let mut post = pre.clone();
    post.qe = relabel(&pre.qe);
    post.qde = relabel(&impact.qde_post);
    post.rear_anchor = if impact.kind == ImpactKind::TwoPoint { Some(pre.stance_anchor) } else { None };
    post.stance_anchor = landing_x;
    post.phase = Phase::Window { interval: 0 };
    post.gait_steps += 1;
    Ok((post, impact))
}
