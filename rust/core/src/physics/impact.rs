//! Inelastic foot impacts (Hurmuzlu and Marghitu) as the complementarity problem of the two
//! contacts, and the leg relabelling.
//!
//! When the swing foot lands while the stance foot is on the ground, the two-point impact
//! `[D -J^T; J 0] [q'+; Lambda] = [D q'-; 0]` with both feet in `J` is tried first. It holds if
//! both normal impulses push. Otherwise the foot that was already down separates and the
//! single-contact impact (landing foot only) applies, which holds if the landing impulse pushes and
//! the released foot does not move into the ground. These two sticking laws are the impact model
//! wherever one of them holds (their friction-cone check is reported, `in_friction_cone`). When
//! neither holds, the impact is the solution of the inelastic Coulomb complementarity problem of
//! the two contacts (each foot sticks inside the cone, slides with its impulse on the cone's edge,
//! or separates), found by enumerating the contact modes; such an impact always has a foot sliding
//! ([`ImpactKind::Sliding`]). See docs/MODEL.md §5.

use nalgebra::{Const, Matrix4, SMatrix, SVector, Vector3, Vector4};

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
    /// Neither sticking law is admissible: the Coulomb complementarity problem's solution, in
    /// which at least one foot slides (see [`ImpactOutcome::landing_mode`] and
    /// [`ImpactOutcome::other_mode`]).
    Sliding,
}

/// What one foot does through an impact.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ContactMode {
    /// The foot stops: zero velocity after the impact, its impulse inside the friction cone (the
    /// sticking laws do not require the cone, see [`ImpactOutcome::in_friction_cone`]).
    Stick,
    /// The foot slides forward (+x) after the impact, its impulse on the cone's backward edge.
    SlideForward,
    /// The foot slides backward after the impact, its impulse on the cone's forward edge.
    SlideBackward,
    /// The foot leaves (or stays off) the ground: no impulse, upward or zero normal velocity after.
    Separate,
}

impl ContactMode {
    /// Lower-case name (`"stick"`, `"slide_forward"`, `"slide_backward"`, `"separate"`).
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Stick => "stick",
            Self::SlideForward => "slide_forward",
            Self::SlideBackward => "slide_backward",
            Self::Separate => "separate",
        }
    }

    /// `+1` sliding forward, `-1` sliding backward, `0` otherwise.
    fn slide_direction(&self) -> f64 {
        match self {
            Self::SlideForward => 1.0,
            Self::SlideBackward => -1.0,
            Self::Stick | Self::Separate => 0.0,
        }
    }

    /// The foot slides.
    pub fn slides(&self) -> bool {
        matches!(self, Self::SlideForward | Self::SlideBackward)
    }
}

/// Result of a touchdown impact of the swing foot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImpactOutcome {
    /// Impact law that applied.
    pub kind: ImpactKind,
    /// What the landing (swing) foot does.
    pub landing_mode: ContactMode,
    /// What the foot that was already down (the stance foot) does.
    pub other_mode: ContactMode,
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
    /// moving into the ground; for [`ImpactKind::Sliding`] also the Coulomb conditions). `false`
    /// only if no contact mode is admissible, which the complementarity problem's theory excludes
    /// for a stance foot at rest (docs/MODEL.md §5); the simulator then ends the rollout.
    pub consistent: bool,
}

/// Slack on the released foot's normal velocity in the consistency check [m/s].
const RELEASE_VELOCITY_TOLERANCE: f64 = 1e-9;

/// Slack on the impulse conditions of the Coulomb modes (normal impulse, cone) [N s].
const IMPULSE_TOLERANCE: f64 = 1e-12;

/// Modes of the Coulomb problem tried after the sticking laws, in order: `(other foot, landing
/// foot)`, each with a sliding foot (the two sticking pairs are the sticking laws, already
/// rejected). The landing foot holds (it comes down; with the other foot at rest it cannot rebound,
/// docs/MODEL.md §5), sticking first, then sliding; the other foot sticks, separates or slides.
const COULOMB_MODES: [(ContactMode, ContactMode); 10] = {
    use ContactMode::*;
    [
        (SlideForward, Stick),
        (SlideBackward, Stick),
        (Stick, SlideForward),
        (Stick, SlideBackward),
        (Separate, SlideForward),
        (Separate, SlideBackward),
        (SlideForward, SlideForward),
        (SlideForward, SlideBackward),
        (SlideBackward, SlideForward),
        (SlideBackward, SlideBackward),
    ]
};

/// A solution of the Coulomb impact problem in one mode pair.
struct CoulombSolution {
    /// Impulses `(T_other, N_other, T_landing, N_landing)` [N s].
    impulses: Vector4<f64>,
    modes: (ContactMode, ContactMode),
}

/// The impulses of the mode pair `modes` (other foot, landing foot), if they meet its conditions.
/// `delassus` is `W = J D^-1 J^T` and `approach` the pre-impact contact velocities `J q'-`, both
/// in the order `(T_other, N_other, T_landing, N_landing)`.
///
/// Per foot: sticking, `v_T+ = v_N+ = 0` with `N >= 0` and `|T| <= mu N`; sliding in direction `s`,
/// `T = -s mu N`, `v_N+ = 0` with `N >= 0` and `s v_T+ >= 0`; separating, `T = N = 0` with `v_N+ >= 0`,
/// where `v+ = J q'- + W Lambda`.
fn coulomb_mode(delassus: &Matrix4<f64>, approach: &Vector4<f64>, mu: f64, modes: (ContactMode, ContactMode)) -> Option<Vector4<f64>> {
    // Lambda = B y: the free unknowns y, one tangential and one normal per foot (a pinned unknown
    // gets the equation y = 0).
    let mut basis = Matrix4::<f64>::zeros();
    let mut equations = Matrix4::<f64>::zeros();
    let mut rhs = Vector4::<f64>::zeros();
    let feet = [modes.0, modes.1];
    for (i, mode) in feet.iter().enumerate() {
        let (t, n) = (2 * i, 2 * i + 1);
        match mode {
            ContactMode::Stick => {
                basis[(t, t)] = 1.0;
                basis[(n, n)] = 1.0;
            }
            ContactMode::SlideForward | ContactMode::SlideBackward => {
                basis[(t, n)] = -mode.slide_direction() * mu;
                basis[(n, n)] = 1.0;
            }
            ContactMode::Separate => {}
        }
    }
    let wb = delassus * basis;
    for (i, mode) in feet.iter().enumerate() {
        let (t, n) = (2 * i, 2 * i + 1);
        let (tangential_held, normal_held) = match mode {
            ContactMode::Stick => (true, true),
            ContactMode::SlideForward | ContactMode::SlideBackward => (false, true),
            ContactMode::Separate => (false, false),
        };
        for (row, held) in [(t, tangential_held), (n, normal_held)] {
            if held {
                equations.set_row(row, &wb.row(row));
                rhs[row] = -approach[row];
            } else {
                equations[(row, row)] = 1.0;
            }
        }
    }
    let y = equations.lu().solve(&rhs)?;
    let impulses = basis * y;
    if !impulses.iter().all(|v| v.is_finite()) {
        return None;
    }
    let velocity = approach + delassus * impulses;
    let admissible = feet.iter().enumerate().all(|(i, mode)| {
        let (t, n) = (impulses[2 * i], impulses[2 * i + 1]);
        let (vt, vn) = (velocity[2 * i], velocity[2 * i + 1]);
        match mode {
            ContactMode::Stick => n >= -IMPULSE_TOLERANCE && t.abs() <= mu * n + IMPULSE_TOLERANCE,
            ContactMode::SlideForward | ContactMode::SlideBackward => {
                n >= -IMPULSE_TOLERANCE && mode.slide_direction() * vt >= -RELEASE_VELOCITY_TOLERANCE
            }
            ContactMode::Separate => vn >= -RELEASE_VELOCITY_TOLERANCE,
        }
    });
    admissible.then_some(impulses)
}

/// The first mode pair of [`COULOMB_MODES`] whose impulses meet its conditions.
fn coulomb_impact(delassus: &Matrix4<f64>, approach: &Vector4<f64>, mu: f64) -> Option<CoulombSolution> {
    COULOMB_MODES.iter().find_map(|&modes| coulomb_mode(delassus, approach, mu, modes).map(|impulses| CoulombSolution { impulses, modes }))
}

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

/// Impact of the swing foot landing while the stance foot is on the ground (at rest there: the
/// callers hold it). The two sticking laws first, then the Coulomb complementarity problem.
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
            landing_mode: ContactMode::Stick,
            other_mode: ContactMode::Stick,
            qde_post,
            landing_impulse: landing,
            other_impulse: other,
            rejected_pull: None,
            in_friction_cone: landing.in_cone(mu) && other.in_cone(mu),
            consistent: true,
        });
    }
    let lambda_two_point_normal = lambda[1];
    let (qde_post, lambda_single) = impulse(&chol, &j2, qde_pre)?;
    let landing = GroundForce { tangential: lambda_single[0], normal: lambda_single[1] };
    let released_velocity = (j1 * qde_post)[1];
    let single = ImpactOutcome {
        kind: ImpactKind::SingleContact,
        landing_mode: ContactMode::Stick,
        other_mode: ContactMode::Separate,
        qde_post,
        landing_impulse: landing,
        other_impulse: GroundForce::default(),
        rejected_pull: Some(lambda[1]),
        in_friction_cone: landing.in_cone(mu),
        consistent: landing.normal >= 0.0 && released_velocity >= -RELEASE_VELOCITY_TOLERANCE,
    };
    if single.consistent {
        return Ok(single);
    }
    let dinv_jt = chol.solve(&both.transpose());
    let delassus: Matrix4<f64> = both * dinv_jt;
    let approach: Vector4<f64> = both * qde_pre;
    let Some(solution) = coulomb_impact(&delassus, &approach, mu) else { return Ok(single) };
    let lambda = solution.impulses;
    let other = GroundForce { tangential: lambda[0], normal: lambda[1] };
    let landing = GroundForce { tangential: lambda[2], normal: lambda[3] };
    Ok(ImpactOutcome {
        kind: ImpactKind::Sliding,
        other_mode: solution.modes.0,
        landing_mode: solution.modes.1,
        qde_post: qde_pre + dinv_jt * lambda,
        landing_impulse: landing,
        other_impulse: other,
        rejected_pull: Some(lambda_two_point_normal),
        in_friction_cone: true,
        consistent: true,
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
