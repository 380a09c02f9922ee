//! Single support: the pinned model under the HZD controller and its ERG, from the end of a DS
//! window to the swing-foot impact (applied with the relabelling), with pushes and the
//! termination events located in time.

use nalgebra::{SVector, Vector2, Vector3};

use crate::control::erg::{self, GovernorEval, GovernorSample};
use crate::control::hzd::{hzd_target, output_error, saturate, PinnedResponse};
use crate::error::BipedError;
use crate::model::params::{BipedModel, Thruster};
use crate::model::state::{BipedState, Phase, Vector5};
use crate::physics::contact::{ContactForces, GroundForce};
use crate::physics::dynamics::{pinned_dynamics_at, thrust_load_at};
use crate::physics::impact::{apply_swing_impact, ImpactKind, ImpactOutcome};
use crate::physics::kinematics::{
    com_acceleration_at, foot_jacobian_at, foot_position_at, pinned_accel_to_floating_at, pinned_to_floating, pinned_to_floating_at,
    restrict_to_pinned_at, Angles, Foot,
};
use crate::sim::hip_power;
use crate::sim::integrate::{locate_event, rk4_step_with_slope};
use crate::sim::push::{push_velocity_change, Push};
use crate::sim::record::{EventKind, PhaseTag, TerminationReason, Trajectory};
use crate::sim::system::{Biped, SimSettings};

type Vector8 = SVector<f64, 8>;

/// Result of [`single_support`].
#[derive(Clone, Debug)]
pub struct SsOutcome {
    /// Post-impact, relabelled state at the start of the next window (or the state at termination).
    pub state: BipedState,
    /// The swing-foot impact that ended the phase.
    pub impact: Option<ImpactOutcome>,
    /// Set when the phase ended the rollout.
    pub termination: Option<TerminationReason>,
    /// Duration of the phase [s].
    pub duration: f64,
    /// Largest applied hip torque magnitude [N m].
    pub peak_torque: f64,
    /// Largest unsaturated (commanded) hip torque magnitude [N m].
    pub peak_commanded_torque: f64,
    /// Largest output error `max |q_a - h_d(theta)|` over the phase [rad].
    pub peak_output_error: f64,
    /// Governor figures of the phase (absent when the governor is off).
    pub governor: Option<GovernorSummary>,
    /// Smallest stance friction margin [N].
    pub min_friction_margin: f64,
    /// Step length, landing foot minus stance foot [m].
    pub step_length: f64,
    /// Mechanical work of the hip motors over the phase, `integral |u2 q2'| + |u3 q3'| dt` [J]
    /// (trapezoidal over the integration steps).
    pub hip_work: f64,
}

impl SsOutcome {
    /// The figures of a phase starting at `state`, before its first step.
    fn starting(sys: &Biped, state: BipedState) -> Self {
        Self {
            state,
            impact: None,
            termination: None,
            duration: 0.0,
            peak_torque: 0.0,
            peak_commanded_torque: 0.0,
            peak_output_error: 0.0,
            governor: if sys.governor().enabled { Some(GovernorSummary::new()) } else { None },
            min_friction_margin: f64::INFINITY,
            step_length: 0.0,
            hip_work: 0.0,
        }
    }
}

/// Governor figures of one single-support phase, over its integration steps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GovernorSummary {
    /// Largest `V - Gamma` [rad^2/s^2] (`<= 0` while the governor stays feasible).
    pub max_lyapunov_excess: f64,
    /// Smallest threshold `Gamma` [rad^2/s^2].
    pub min_gamma: f64,
    /// Largest `|w - d h_d / dt|` [rad/s].
    pub max_reference_gap: f64,
    /// Smallest value of each constraint row, in the order of [`erg::CONSTRAINT_NAMES`].
    pub min_margins: [f64; erg::N_CONSTRAINTS],
    /// `w` at the end of the phase [rad/s].
    pub final_reference: Vector2<f64>,
    /// Evaluated points (the start and every integration step's end).
    pub samples: u64,
    /// Of those, the points with `V <= Gamma`.
    pub feasible_samples: u64,
}

impl GovernorSummary {
    fn new() -> Self {
        Self {
            max_lyapunov_excess: f64::NEG_INFINITY,
            min_gamma: f64::INFINITY,
            max_reference_gap: 0.0,
            min_margins: [f64::INFINITY; erg::N_CONSTRAINTS],
            final_reference: Vector2::zeros(),
            samples: 0,
            feasible_samples: 0,
        }
    }
    fn add(&mut self, w: &Vector2<f64>, ev: &GovernorEval) {
        self.max_lyapunov_excess = self.max_lyapunov_excess.max(ev.lyapunov - ev.gamma);
        self.min_gamma = self.min_gamma.min(ev.gamma);
        self.max_reference_gap = self.max_reference_gap.max((w - ev.reference).amax());
        for (m, v) in self.min_margins.iter_mut().zip(&ev.margins) {
            *m = m.min(*v);
        }
        self.final_reference = *w;
        self.samples += 1;
        self.feasible_samples += u64::from(ev.lyapunov <= ev.gamma);
    }
}

// ---------------------------------------------------------------------------------------------
// Single support

/// `(x', q'', applied torque, commanded torque, governor figures, net thrust force)` of [`ss_rhs`].
type SsRhs = (Vector8, Vector3<f64>, Vector2<f64>, Vector2<f64>, Option<GovernorEval>, Vector2<f64>);

/// Closed-loop single-support right-hand side on `x = (q, q', w)` with the thrusters at `thrust`
/// [N] (saturated; `None`: off): the derivative, `q''`, the applied and commanded torques, the
/// governor's figures when it is on, and the thrusters' net force. With the governor off, the plain
/// HZD law with saturation and `w' = 0` (the `(q, q')` part is then exactly the ungoverned
/// simulator's).
fn ss_rhs(sys: &Biped, x: &Vector8, thrust: Option<&[f64]>) -> Result<SsRhs, BipedError> {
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
        let (params, gains, gait, u_max) = (&sys.governor(), &sys.control(), &sys.gait(), sys.single_support_torque_limit());
        let ev = if margins {
            erg::evaluate(params, gains, gait, u_max, &pinned, &q, &qd, &w)?
        } else {
            erg::evaluate_law(params, gains, gait, u_max, &pinned, &q, &qd, &w)?.0
        };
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

#[derive(Clone, Copy, Debug)]
struct SsProbe {
    /// Right-hand side at the probed state (the next RK4 step's first slope).
    derivative: Vector8,
    force: GroundForce,
    torque: Vector2<f64>,
    commanded: Vector2<f64>,
    swing_height: f64,
    swing_ahead: f64,
    swing_vertical_velocity: f64,
    hip_height: f64,
    theta: f64,
    q1_dot: f64,
    output_error: f64,
    governor: Option<GovernorEval>,
    /// Net force of the thrusters [N].
    thrust_force: Vector2<f64>,
}

impl SsProbe {
    /// A probe of no state (of a run that ended before its first step).
    fn nan() -> Self {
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

fn ss_probe(sys: &Biped, x: &Vector8, thrust: Option<&[f64]>) -> Result<SsProbe, BipedError> {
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
fn pinned_point(state: &BipedState) -> Vector8 {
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
/// ERG's reference `w`) with the thrusters at `thrust` [N] (saturated to each thruster's range;
/// one entry per thruster), right after a push of `impulse` [N s] on the hip when given: the
/// velocity jump of [`push_velocity_change`] and the controller's answer to it at the same instant.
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

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum SsEvent {
    Push,
    Touchdown,
    Liftoff,
    Slip,
    Stall,
    Fall,
}

fn ss_guard(event: SsEvent, p: &SsProbe, sys: &Biped, push: Option<&Push>) -> f64 {
    match event {
        SsEvent::Push => push.map_or(f64::INFINITY, |push| push.theta - p.theta),
        SsEvent::Touchdown => p.swing_height,
        SsEvent::Liftoff => p.force.normal,
        SsEvent::Slip => p.force.friction_margin(sys.model().friction),
        SsEvent::Stall => p.q1_dot,
        SsEvent::Fall => p.hip_height - sys.settings().min_hip_height,
    }
}

/// The impact guard fires only for a swing foot coming down ahead of the stance foot, after it was
/// armed by rising above `touchdown_arm_height` in the second half of the step.
fn touchdown_fires(p: &SsProbe, armed: bool) -> bool {
    armed && p.swing_ahead > 0.0 && p.swing_vertical_velocity < 0.0 && p.swing_height <= 0.0
}

fn arms_touchdown(p: &SsProbe, settings: &SimSettings) -> bool {
    p.theta > 0.5 && p.swing_ahead > 0.0 && p.swing_height > settings.touchdown_arm_height
}

/// Single support from the end of a DS window (a state in [`Phase::SingleSupport`]) to the swing-foot
/// impact, which is applied together with the relabelling: the returned state is the first of the
/// next DS window. Integrates the pinned model with RK4 at `ss_step`, thrusters off; touchdown,
/// stance lift-off, slip, stall and fall are located to `event_tolerance`.
pub fn single_support(sys: &Biped, state: &BipedState, recorder: Option<&mut Trajectory>) -> Result<SsOutcome, BipedError> {
    single_support_with_push(sys, state, None, recorder)
}

/// [`single_support`] with an optional push on the hip at the push's phase.
pub fn single_support_with_push(
    sys: &Biped,
    state: &BipedState,
    push: Option<Push>,
    mut recorder: Option<&mut Trajectory>,
) -> Result<SsOutcome, BipedError> {
    let mut run = SsRun::begin(sys, state, push, recorder.as_deref_mut())?;
    run.advance(sys, u64::MAX, recorder)?;
    Ok(run.into_outcome())
}

/// The figures of one [`SsRun::advance`] call.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SsIntervalFigures {
    /// Smallest stance friction margin `mu N - |T|` at the steps' ends [N] (`+inf` before any step).
    pub min_friction_margin: f64,
    /// Smallest stance normal force at the steps' ends [N] (`+inf` before any step).
    pub min_stance_normal: f64,
    /// Stance ground force at the last point reached.
    pub stance_force: GroundForce,
    /// Mechanical work of the hip motors [J].
    pub hip_work: f64,
    /// Simulated time advanced [s].
    pub duration: f64,
}

impl SsIntervalFigures {
    fn new(force: GroundForce) -> Self {
        Self { min_friction_margin: f64::INFINITY, min_stance_normal: f64::INFINITY, stance_force: force, hip_work: 0.0, duration: 0.0 }
    }
}

/// A single-support phase in progress, advanced in pieces: the whole phase at once
/// ([`single_support_with_push`]), or one control interval at a time with a thrust the caller
/// chooses before each piece (the env's `thrust_phases="gait"`). The RK4 grid, the event location
/// and the termination rules are the same either way, so a run advanced in pieces with the thrusters
/// off is the whole-phase run.
#[derive(Clone, Debug)]
pub struct SsRun {
    /// `(q, q', w)` of the pinned model.
    x: Vector8,
    /// The right-hand side and the guards at `x` under `thrust`.
    probe: SsProbe,
    /// The floating state at `x`.
    current: BipedState,
    outcome: SsOutcome,
    /// The touchdown guard is armed (see [`arms_touchdown`]).
    armed: bool,
    /// The push still to come.
    push: Option<Push>,
    /// Time of the phase's start [s].
    start: f64,
    /// RK4 steps taken.
    steps: u64,
    /// Sum of `tau - ss_step` over the steps a push cut short [s]: the step grid's time is
    /// `start + steps ss_step + time_shift` (0 without pushes).
    time_shift: f64,
    /// Thrust of each thruster, saturated [N] (empty: off).
    thrust: Vec<f64>,
    finished: bool,
    interval: SsIntervalFigures,
}

impl SsRun {
    /// Starts single support at `state` (in [`Phase::SingleSupport`]) with the thrusters off and
    /// `push` to come. Singular dynamics at the start end the run at once (`Numerical`).
    pub fn begin(sys: &Biped, state: &BipedState, push: Option<Push>, mut recorder: Option<&mut Trajectory>) -> Result<Self, BipedError> {
        state.check_finite()?;
        if let Some(p) = &push {
            if !p.theta.is_finite() || p.impulse.iter().any(|v| !v.is_finite()) {
                return Err(BipedError::NonFinite { what: "push" });
            }
        }
        if state.phase != Phase::SingleSupport {
            return Err(BipedError::WrongPhase("single_support needs a state in single support (the window has not ended)".into()));
        }
        // The governor state restarts with each single support (see `erg::initial_reference`).
        let w0 = erg::initial_reference(sys.governor(), sys.gait(), &state.q(), &state.qd());
        let x =
            Vector8::from_column_slice(&[state.qe[0], state.qe[1], state.qe[2], state.qde[0], state.qde[1], state.qde[2], w0[0], w0[1]]);
        let mut current = state.clone();
        current.rear_anchor = None;
        current.governor = w0;
        let outcome = SsOutcome::starting(sys, state.clone());
        let probe = match ss_probe(sys, &x, None) {
            Ok(p) => p,
            Err(BipedError::Singular { .. }) => {
                return Ok(Self::ended_at_start(x, current, outcome, push, TerminationReason::Numerical, &mut recorder))
            }
            Err(e) => return Err(e),
        };
        let mut run = Self {
            x,
            probe,
            current,
            outcome,
            armed: false,
            push,
            start: state.time,
            steps: 0,
            time_shift: 0.0,
            thrust: Vec::new(),
            finished: false,
            interval: SsIntervalFigures::new(probe.force),
        };
        run.sync(sys, state.time);
        // The torque and friction extremes are taken over the steps' end points (as before the
        // governor existed); the output error and the governor figures include the start.
        run.summarize(false);
        run.record(&mut recorder);
        run.armed = arms_touchdown(&run.probe, sys.settings());
        Ok(run)
    }

    /// A run that ended before its first step (its probe is never read).
    fn ended_at_start(
        x: Vector8,
        current: BipedState,
        outcome: SsOutcome,
        push: Option<Push>,
        reason: TerminationReason,
        recorder: &mut Option<&mut Trajectory>,
    ) -> Self {
        let probe = SsProbe::nan();
        let start = current.time;
        let outcome = ss_terminated(outcome, current.clone(), reason, recorder);
        let interval = SsIntervalFigures::new(GroundForce::default());
        Self {
            x,
            probe,
            current,
            outcome,
            armed: false,
            push,
            start,
            steps: 0,
            time_shift: 0.0,
            thrust: Vec::new(),
            finished: true,
            interval,
        }
    }

    /// Resumes a run from a state it reached (in single support), for an env's saved state: the
    /// integration continues bit for bit; the phase's peak figures restart from that state.
    pub(crate) fn resume(sys: &Biped, state: &BipedState, progress: SsProgress, thrust: &[f64]) -> Result<Self, BipedError> {
        state.check_finite()?;
        if state.phase != Phase::SingleSupport {
            return Err(BipedError::WrongPhase("a single-support run resumes from a state in single support".into()));
        }
        let x = pinned_point(state);
        let thrust_opt = (!thrust.is_empty()).then_some(thrust);
        let probe = ss_probe(sys, &x, thrust_opt)?;
        let mut outcome = SsOutcome::starting(sys, BipedState { time: progress.start, ..state.clone() });
        outcome.duration = state.time - progress.start;
        Ok(Self {
            x,
            probe,
            current: state.clone(),
            outcome,
            armed: progress.armed,
            push: progress.push,
            start: progress.start,
            steps: progress.steps,
            time_shift: progress.time_shift,
            thrust: thrust.to_vec(),
            finished: false,
            interval: SsIntervalFigures::new(probe.force),
        })
    }

    /// What [`SsRun::resume`] needs besides the state and the thrust.
    pub(crate) fn progress(&self) -> SsProgress {
        SsProgress { start: self.start, steps: self.steps, time_shift: self.time_shift, armed: self.armed, push: self.push }
    }

    /// The state reached (after the run ended: the post-impact state, or the state at termination).
    pub fn state(&self) -> &BipedState {
        if self.finished {
            &self.outcome.state
        } else {
            &self.current
        }
    }

    /// The run has ended: impact (with relabelling) or termination.
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// The thrust in use, saturated [N] (empty: off).
    pub fn thrust(&self) -> &[f64] {
        &self.thrust
    }

    /// The phase's figures so far (complete once [`SsRun::finished`]).
    pub fn outcome(&self) -> &SsOutcome {
        &self.outcome
    }

    /// The phase's figures; an unfinished run is reported as it stands.
    pub fn into_outcome(self) -> SsOutcome {
        self.outcome
    }

    /// The figures of the last [`SsRun::advance`] call.
    pub fn interval(&self) -> &SsIntervalFigures {
        &self.interval
    }

    /// Sets the thrust of the coming steps: each entry saturated to its thruster's range [N]. A
    /// thrust that takes the stance foot out of its friction cone or off the ground at once ends the
    /// run there (slip or lift-off; the force jumps with the thrust, so there is no crossing to
    /// locate). Wrong length or non-finite entries are an error, and nothing changes.
    pub fn set_thrust(&mut self, sys: &Biped, thrust: &[f64], mut recorder: Option<&mut Trajectory>) -> Result<(), BipedError> {
        let thrusters = &sys.model().thrusters;
        if thrust.len() != thrusters.len() {
            return Err(BipedError::WrongLength { what: "thrust", expected: thrusters.len(), got: thrust.len() });
        }
        if thrust.iter().any(|v| !v.is_finite()) {
            return Err(BipedError::NonFinite { what: "thrust" });
        }
        if self.finished {
            return Ok(());
        }
        let held = |(t, &f): (&Thruster, &f64)| t.saturate(f);
        if self.thrust.len() == thrust.len() && thrusters.iter().zip(thrust).map(held).eq(self.thrust.iter().copied()) {
            return Ok(());
        }
        // Refilled in place: the env sets a thrust every control interval.
        self.thrust.clear();
        self.thrust.extend(thrusters.iter().zip(thrust).map(held));
        let probe = match ss_probe(sys, &self.x, Some(&self.thrust)) {
            Ok(p) => p,
            Err(BipedError::Singular { .. }) => return self.terminate(TerminationReason::Numerical, &mut recorder),
            Err(e) => return Err(e),
        };
        self.probe = probe;
        self.record(&mut recorder); // the torques and forces jump with the thrust, at the same time
        if probe.force.normal < 0.0 {
            return self.terminate(TerminationReason::StanceLiftoff, &mut recorder);
        }
        if probe.force.friction_margin(sys.model().friction) < 0.0 {
            return self.terminate(TerminationReason::Slip, &mut recorder);
        }
        Ok(())
    }

    fn thrust_arg(&self) -> Option<&[f64]> {
        (!self.thrust.is_empty()).then_some(self.thrust.as_slice())
    }

    /// Writes `x` into the floating state at `time`.
    fn sync(&mut self, sys: &Biped, time: f64) {
        let x = &self.x;
        let anchor = self.current.stance_anchor;
        let (qe, qde) = pinned_to_floating(sys.model(), &Vector3::new(x[0], x[1], x[2]), &Vector3::new(x[3], x[4], x[5]), anchor);
        self.current.qe = qe;
        self.current.qde = qde;
        self.current.time = time;
        self.current.governor = Vector2::new(x[6], x[7]);
    }

    fn summarize(&mut self, step_end: bool) {
        let (probe, outcome) = (&self.probe, &mut self.outcome);
        if step_end {
            outcome.peak_torque = outcome.peak_torque.max(probe.torque.amax());
            outcome.peak_commanded_torque = outcome.peak_commanded_torque.max(probe.commanded.amax());
        }
        outcome.peak_output_error = outcome.peak_output_error.max(probe.output_error);
        if let (Some(summary), Some(ev)) = (outcome.governor.as_mut(), probe.governor.as_ref()) {
            summary.add(&self.current.governor, ev);
        }
    }

    fn record(&self, recorder: &mut Option<&mut Trajectory>) {
        if let Some(r) = recorder.as_deref_mut() {
            let p = &self.probe;
            let governor = p.governor.map(|eval| GovernorSample { w: self.current.governor, eval });
            r.push(
                &self.current,
                PhaseTag::SingleSupport,
                p.torque,
                p.thrust_force,
                &self.thrust,
                ContactForces { stance: Some(p.force), swing: None },
                governor,
            );
        }
    }

    fn terminate(&mut self, reason: TerminationReason, recorder: &mut Option<&mut Trajectory>) -> Result<(), BipedError> {
        self.outcome = ss_terminated(self.outcome.clone(), self.current.clone(), reason, recorder);
        self.finished = true;
        Ok(())
    }

    /// Takes up to `steps` RK4 steps of `ss_step` under the current thrust, fewer when the phase
    /// ends (impact or termination; a phase longer than `max_step_duration` has stalled).
    pub fn advance(&mut self, sys: &Biped, steps: u64, mut recorder: Option<&mut Trajectory>) -> Result<(), BipedError> {
        self.interval = SsIntervalFigures::new(self.probe.force);
        let max_steps = (sys.settings().max_step_duration / sys.settings().ss_step).ceil() as u64;
        let mut taken = 0;
        while !self.finished && taken < steps {
            if self.steps >= max_steps {
                return self.terminate(TerminationReason::Stalled, &mut recorder);
            }
            self.step(sys, &mut recorder)?;
            taken += 1;
        }
        Ok(())
    }

    /// One RK4 step, its events located and handled.
    fn step(&mut self, sys: &Biped, recorder: &mut Option<&mut Trajectory>) -> Result<(), BipedError> {
        let model = sys.model();
        let h = sys.settings().ss_step;
        let (x, k) = (self.x, self.steps);
        let grid_start = self.start + self.time_shift;
        let thrust = self.thrust_arg();
        let slope = self.probe.derivative;
        let advance = |tau: f64| rk4_step_with_slope(&x, &slope, tau, |y| ss_rhs(sys, y, thrust).map(|r| r.0));
        let stepped = advance(h).and_then(|xe| Ok((xe, ss_probe(sys, &xe, thrust)?)));
        let (x_end, probe_end) = match stepped {
            Ok((xe, pe)) if xe.iter().all(|v| v.is_finite()) => (xe, pe),
            Ok(_) | Err(BipedError::Singular { .. }) => return self.terminate(TerminationReason::Numerical, recorder),
            Err(e) => return Err(e),
        };
        let push = self.push.as_ref();
        let mut fired: Option<(SsEvent, f64)> = None;
        for ev in [SsEvent::Push, SsEvent::Touchdown, SsEvent::Liftoff, SsEvent::Slip, SsEvent::Stall, SsEvent::Fall] {
            let g_end = ss_guard(ev, &probe_end, sys, push);
            let triggered = if ev == SsEvent::Touchdown { touchdown_fires(&probe_end, self.armed) } else { g_end < 0.0 };
            if !triggered {
                continue;
            }
            let g0 = ss_guard(ev, &self.probe, sys, push);
            let tau = locate_event(h, g0, g_end, sys.settings().event_tolerance, |tau| {
                Ok(ss_guard(ev, &ss_probe(sys, &advance(tau)?, thrust)?, sys, push))
            })?;
            if fired.is_none_or(|(_, t)| tau < t) {
                fired = Some((ev, tau));
            }
        }
        let (x_next, probe_next, time) = match fired {
            Some((_, tau)) if tau < h => {
                let xt = advance(tau)?;
                (xt, ss_probe(sys, &xt, thrust)?, grid_start + k as f64 * h + tau)
            }
            _ => (x_end, probe_end, grid_start + (k + 1) as f64 * h),
        };
        let step_time = time - (self.start + self.outcome.duration);
        let work = 0.5 * step_time * (hip_power(&self.probe.torque, x[4], x[5]) + hip_power(&probe_next.torque, x_next[4], x_next[5]));
        // Far outside the model's domain (a huge push) a finite state can still overflow the
        // torques' power: the step is then as unusable as a non-finite one.
        if !work.is_finite() || !x_next.iter().all(|v| v.is_finite()) {
            return self.terminate(TerminationReason::Numerical, recorder);
        }
        self.outcome.hip_work += work;
        self.interval.hip_work += work;
        self.interval.duration += step_time;
        self.x = x_next;
        self.probe = probe_next;
        self.steps += 1;
        self.armed |= arms_touchdown(&self.probe, sys.settings());
        self.sync(sys, time);
        self.summarize(true);
        let margin = self.probe.force.friction_margin(model.friction);
        self.outcome.min_friction_margin = self.outcome.min_friction_margin.min(margin);
        self.interval.min_friction_margin = self.interval.min_friction_margin.min(margin);
        self.interval.min_stance_normal = self.interval.min_stance_normal.min(self.probe.force.normal);
        self.interval.stance_force = self.probe.force;
        self.record(recorder);
        self.outcome.duration = time - self.start;
        match fired {
            None => Ok(()),
            Some((SsEvent::Push, _)) => {
                let p = self.push.take().expect("a push event needs a pending push");
                // The step ended at the push: later steps start from its time, not the grid's.
                self.time_shift += time - (grid_start + (k + 1) as f64 * h);
                let x = &mut self.x;
                let dq = push_velocity_change(model, &Vector3::new(x[0], x[1], x[2]), &Vector3::new(x[3], x[4], x[5]), &p.impulse)?;
                for i in 0..3 {
                    x[3 + i] += dq[i];
                }
                self.probe = ss_probe(sys, &self.x, self.thrust_arg())?;
                self.sync(sys, time);
                if let Some(r) = recorder.as_deref_mut() {
                    r.event(&self.current, EventKind::Push(p.impulse));
                }
                self.record(recorder); // the post-push state, at the same time
                Ok(())
            }
            Some((SsEvent::Touchdown, _)) => {
                let (post, impact) = match apply_swing_impact(model, &self.current) {
                    // No admissible contact mode (outside the model's domain), or a foot slides
                    // through the impact: the model has no sliding contact to continue with.
                    Ok((_, impact)) if !impact.consistent || impact.kind == ImpactKind::Sliding => {
                        if let Some(r) = recorder.as_deref_mut() {
                            r.event(&self.current, EventKind::SwingTouchdown(impact));
                        }
                        self.outcome.impact = Some(impact);
                        let reason = if impact.consistent { TerminationReason::Slip } else { TerminationReason::Numerical };
                        return self.terminate(reason, recorder);
                    }
                    Ok(r) => r,
                    Err(BipedError::Singular { .. }) => return self.terminate(TerminationReason::Numerical, recorder),
                    Err(e) => return Err(e),
                };
                self.outcome.step_length = post.stance_anchor - self.current.stance_anchor;
                if let Some(r) = recorder.as_deref_mut() {
                    r.event(&post, EventKind::SwingTouchdown(impact));
                }
                self.outcome.state = post;
                self.outcome.impact = Some(impact);
                self.finished = true;
                Ok(())
            }
            Some((ev, _)) => {
                let reason = match ev {
                    SsEvent::Liftoff => TerminationReason::StanceLiftoff,
                    SsEvent::Slip => TerminationReason::Slip,
                    SsEvent::Stall => TerminationReason::Stalled,
                    _ => TerminationReason::Fall,
                };
                self.terminate(reason, recorder)
            }
        }
    }
}

/// Where a single-support run stands besides its state (see [`SsRun::resume`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct SsProgress {
    /// Time of the phase's start [s].
    pub start: f64,
    /// RK4 steps taken.
    pub steps: u64,
    /// See [`SsRun`]'s field of that name [s].
    pub time_shift: f64,
    /// The touchdown guard is armed.
    pub armed: bool,
    /// The push still to come.
    pub push: Option<Push>,
}

fn ss_terminated(
    mut outcome: SsOutcome,
    state: BipedState,
    reason: TerminationReason,
    recorder: &mut Option<&mut Trajectory>,
) -> SsOutcome {
    if let Some(r) = recorder.as_deref_mut() {
        r.event(&state, EventKind::Termination(reason));
    }
    outcome.duration = state.time - outcome.state.time;
    outcome.state = state;
    outcome.termination = Some(reason);
    outcome
}
