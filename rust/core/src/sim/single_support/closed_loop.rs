//! The single-support closed loop at one instant: the pinned model under the HZD controller and
//! its ERG, with the thrust as a generalized force; its right-hand side, the probe of the guards'
//! quantities, and the stance response a look-ahead thrust law asks for.

use nalgebra::{SVector, Vector2, Vector3};

use crate::control::erg::{self, GovernedLaw, GovernorEval};
use crate::control::hzd::{hzd_target, output_error, saturate, PinnedResponse};
use crate::error::BipedError;
use crate::model::params::BipedModel;
use crate::model::state::{BipedState, Phase, Vector5};
use crate::physics::contact::GroundForce;
use crate::physics::dynamics::{pinned_dynamics_at, thrust_load_at};
use crate::physics::kinematics::{
    com_acceleration_at, foot_jacobian_at, foot_position_at, pinned_accel_to_floating_at, pinned_to_floating_at, restrict_to_pinned_at,
    Angles, Foot,
};
use crate::sim::push::push_velocity_change;
use crate::sim::system::Biped;

/// `(q, q', w)` of the pinned model with the ERG's reference [rad, rad/s, rad/s].
pub(super) type Vector8 = SVector<f64, 8>;

/// `(x', q'', applied torque, commanded torque, governor figures, net thrust force)` of [`ss_rhs`].
type SsRhs = (Vector8, Vector3<f64>, Vector2<f64>, Vector2<f64>, Option<GovernorEval>, Vector2<f64>);

/// Closed-loop single-support right-hand side on `x = (q, q', w)` with the thrusters at `thrust`
/// [N] (saturated; `None`: off): the derivative, `q''`, the applied and commanded torques, the
/// governor's figures when it is on, and the thrusters' net force. With the governor off, the plain
/// HZD law with saturation and `w' = 0` (the `(q, q')` part is then exactly the ungoverned
/// simulator's).
pub(super) fn ss_rhs(sys: &Biped, x: &Vector8, thrust: Option<&[f64]>) -> Result<SsRhs, BipedError> {
    ss_rhs_at(sys, x, &Angles::of(&Vector3::new(x[0], x[1], x[2])), false, thrust)
}

/// [`ss_rhs`] with the configuration's angles already evaluated; `margins`: also the governor's
/// constraint margins at the state (the probes report them; the RK4 stages do not need them).
///
/// The thrust enters as the generalized force `Q = J^T F` restricted to the pinned coordinates,
/// moved into the bias (`H - Q`): the feedback linearisation, the ERG's torque map and its
/// threshold then see the dynamics with the thrust, as the window's controller does.
#[inline(always)]
fn ss_rhs_at(sys: &Biped, x: &Vector8, angles: &Angles, margins: bool, thrust: Option<&[f64]>) -> Result<SsRhs, BipedError> {
    let q = Vector3::new(x[0], x[1], x[2]);
    let qd = Vector3::new(x[3], x[4], x[5]);
    let mut pinned = pinned_dynamics_at(sys.model(), angles, &qd);
    let mut thrust_force = Vector2::zeros();
    if let Some(thrust) = thrust {
        let load = thrust_load_at(sys.model(), angles, thrust);
        pinned.bias -= restrict_to_pinned_at(sys.model(), angles, &load.generalized);
        thrust_force = load.force;
    }
    let (torque, commanded, qdd, eval) = if sys.governor().enabled {
        let w = Vector2::new(x[6], x[7]);
        let law = GovernedLaw {
            governor: sys.governor(),
            gains: sys.control(),
            gait: sys.gait(),
            torque_limit: sys.single_support_torque_limit(),
        };
        let ev = if margins { erg::evaluate(&law, &pinned, &q, &qd, &w)? } else { erg::evaluate_law(&law, &pinned, &q, &qd, &w)?.0 };
        // `ev.torque` is within the limit already and `ev.target.accel` is the `q_a''` it produces;
        // the unactuated row `D1 q1'' + D2 q_a'' + H1 = 0` completes `q''` (no second solve).
        let torque = ev.torque;
        let qa_dd = ev.target.accel;
        let (d, h) = (&pinned.mass, &pinned.bias);
        let q1_dd = -(d[(0, 1)] * qa_dd[0] + d[(0, 2)] * qa_dd[1] + h[0]) / d[(0, 0)];
        (torque, ev.torque, Vector3::new(q1_dd, qa_dd[0], qa_dd[1]), Some(ev))
    } else {
        let response = PinnedResponse::new(&pinned, &Vector3::zeros())?;
        let commanded = response.torque_for(&hzd_target(sys.gait(), sys.control(), &q, &qd))?;
        let torque = saturate(&commanded, sys.single_support_torque_limit());
        (torque, commanded, response.accel(&torque), None)
    };
    let mut dx = Vector8::zeros();
    dx.fixed_rows_mut::<3>(0).copy_from(&qd);
    dx.fixed_rows_mut::<3>(3).copy_from(&qdd);
    if let Some(ev) = &eval {
        dx[6] = ev.w_dot[0];
        dx[7] = ev.w_dot[1];
    }
    Ok((dx, qdd, torque, commanded, eval, thrust_force))
}

/// Stance-foot ground force of a pinned motion, from Newton's law on the centre of mass,
/// `F_ground = M (a_com + g) - F_thrust` (exactly the KKT multiplier of the floating model
/// restricted to the pinned manifold).
fn pinned_ground_force(
    model: &BipedModel,
    angles: &Angles,
    qde: &Vector5,
    qd: &Vector3<f64>,
    qdd: &Vector3<f64>,
    thrust_force: &Vector2<f64>,
) -> GroundForce {
    let qdde = pinned_accel_to_floating_at(model, angles, qd, qdd);
    let f = model.total_mass() * (com_acceleration_at(model, angles, qde, &qdde) + Vector2::new(0.0, model.gravity)) - thrust_force;
    GroundForce { tangential: f[0], normal: f[1] }
}

/// The closed loop's quantities at one state that the integrator, the guards and the records read.
#[derive(Clone, Copy, Debug)]
pub(super) struct SsProbe {
    /// Right-hand side at the probed state (the next RK4 step's first slope).
    pub derivative: Vector8,
    /// Stance-foot ground force [N].
    pub force: GroundForce,
    /// Applied hip torques [N m].
    pub torque: Vector2<f64>,
    /// Commanded (unsaturated) hip torques [N m].
    pub commanded: Vector2<f64>,
    /// Swing-foot height [m].
    pub swing_height: f64,
    /// Swing foot ahead of the stance foot [m].
    pub swing_ahead: f64,
    /// Swing-foot vertical velocity [m/s].
    pub swing_vertical_velocity: f64,
    /// Hip height [m].
    pub hip_height: f64,
    /// Gait phase `theta` [1].
    pub theta: f64,
    /// Stance-leg velocity `q1'` [rad/s].
    pub q1_dot: f64,
    /// Largest output error `|q_a - h_d(theta)|` [rad].
    pub output_error: f64,
    /// The governor's figures (absent when it is off).
    pub governor: Option<GovernorEval>,
    /// Net force of the thrusters [N].
    pub thrust_force: Vector2<f64>,
}

impl SsProbe {
    /// A probe of no state (of a run that ended before its first step).
    pub(super) fn nan() -> Self {
        let nan2 = Vector2::repeat(f64::NAN);
        Self {
            derivative: Vector8::repeat(f64::NAN),
            force: GroundForce { tangential: f64::NAN, normal: f64::NAN },
            torque: nan2,
            commanded: nan2,
            swing_height: f64::NAN,
            swing_ahead: f64::NAN,
            swing_vertical_velocity: f64::NAN,
            hip_height: f64::NAN,
            theta: f64::NAN,
            q1_dot: f64::NAN,
            output_error: f64::NAN,
            governor: None,
            thrust_force: nan2,
        }
    }
}

pub(super) fn ss_probe(sys: &Biped, x: &Vector8, thrust: Option<&[f64]>) -> Result<SsProbe, BipedError> {
    let q = Vector3::new(x[0], x[1], x[2]);
    let qd = Vector3::new(x[3], x[4], x[5]);
    let angles = Angles::of(&q);
    let (derivative, qdd, torque, commanded, governor, thrust_force) = ss_rhs_at(sys, x, &angles, true, thrust)?;
    let (qe, qde) = pinned_to_floating_at(sys.model(), &angles, &q, &qd, 0.0);
    let swing = foot_position_at(sys.model(), &angles, &qe, Foot::Swing);
    Ok(SsProbe {
        derivative,
        force: pinned_ground_force(sys.model(), &angles, &qde, &qd, &qdd, &thrust_force),
        torque,
        commanded,
        swing_height: swing[1],
        swing_ahead: swing[0],
        swing_vertical_velocity: (foot_jacobian_at(sys.model(), &angles, Foot::Swing) * qde)[1],
        hip_height: qe[4],
        theta: sys.gait().phase(q[0]),
        q1_dot: qd[0],
        output_error: governor.map_or_else(|| output_error(sys.gait(), &q, &qd).y.amax(), |g| g.y.amax()),
        governor,
        thrust_force,
    })
}

/// `(q, q', w)` of a state in single support: the pinned model's point with the ERG's reference.
pub(super) fn pinned_point(state: &BipedState) -> Vector8 {
    let (qe, qde, w) = (&state.qe, &state.qde, &state.governor);
    Vector8::from_column_slice(&[qe[0], qe[1], qe[2], qde[0], qde[1], qde[2], w[0], w[1]])
}

/// What the single-support closed loop does at one instant: the stance ground force and the zero
/// dynamics' acceleration `q1''` [rad/s^2], for a thrust law that looks ahead (the NMPC's in
/// single support, `policies::stance_guard`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StanceResponse {
    /// Stance-foot ground force.
    pub force: GroundForce,
    /// Acceleration of the stance-leg angle `q1` [rad/s^2].
    pub q1_accel: f64,
}

/// The closed loop's [`StanceResponse`] at `state` (in single support; its `governor` is the
/// ERG's reference `w`) with the thrusters at `thrust` \[N\] (saturated to each thruster's range;
/// one entry per thruster), right after a push of `impulse` [N s] on the hip when given: the
/// velocity jump of `push::push_velocity_change` and the controller's answer to it at the same instant.
pub fn stance_response(
    sys: &Biped,
    state: &BipedState,
    thrust: &[f64],
    impulse: Option<&Vector2<f64>>,
) -> Result<StanceResponse, BipedError> {
    let thrusters = &sys.model().thrusters;
    if thrust.len() != thrusters.len() {
        return Err(BipedError::WrongLength { what: "thrust", expected: thrusters.len(), got: thrust.len() });
    }
    if state.phase != Phase::SingleSupport {
        return Err(BipedError::WrongPhase("the stance response is of a state in single support".into()));
    }
    let held: Vec<f64> = thrusters.iter().zip(thrust).map(|(t, &f)| t.saturate(f)).collect();
    let mut x = pinned_point(state);
    if let Some(impulse) = impulse {
        let dq = push_velocity_change(sys.model(), &Vector3::new(x[0], x[1], x[2]), &Vector3::new(x[3], x[4], x[5]), impulse)?;
        for i in 0..3 {
            x[3 + i] += dq[i];
        }
    }
    let probe = ss_probe(sys, &x, Some(&held))?;
    Ok(StanceResponse { force: probe.force, q1_accel: probe.derivative[3] })
}
