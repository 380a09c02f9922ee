//! Single support: the pinned model under the HZD controller and its ERG, from the end of a DS
//! window to the swing-foot impact (applied with the relabelling), with pushes and the
//! termination events located in time.

use nalgebra::{SVector, Vector2, Vector3};

use crate::control::erg::{self, GovernorEval, GovernorSample};
use crate::control::hzd::{hzd_target, output_error, saturate, PinnedResponse};
use crate::error::BipedError;
use crate::model::params::BipedModel;
use crate::model::state::{BipedState, Phase, Vector5};
use crate::physics::contact::{ContactForces, GroundForce};
use crate::physics::dynamics::pinned_dynamics_at;
use crate::physics::impact::{apply_swing_impact, ImpactOutcome};
use crate::physics::kinematics::{
    com_acceleration_at, foot_jacobian_at, foot_position_at, pinned_accel_to_floating_at, pinned_to_floating, pinned_to_floating_at,
    Angles, Foot,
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

/// `(x', q'', applied torque, commanded torque, governor figures)` of [`ss_rhs`].
type SsRhs = (Vector8, Vector3<f64>, Vector2<f64>, Vector2<f64>, Option<GovernorEval>);

/// Closed-loop single-support right-hand side on `x = (q, q', w)`: the derivative, `q''`, the
/// applied and commanded torques, and the governor's figures when it is on. With the governor off,
/// the plain HZD law with saturation and `w' = 0` (the `(q, q')` part is then exactly the
/// ungoverned simulator's).
fn ss_rhs(sys: &Biped, x: &Vector8) -> Result<SsRhs, BipedError> {
    ss_rhs_at(sys, x, &Angles::of(&Vector3::new(x[0], x[1], x[2])), false)
}

/// [`ss_rhs`] with the configuration's angles already evaluated; `margins`: also the governor's
/// constraint margins at the state (the probes report them; the RK4 stages do not need them).
#[inline(always)]
fn ss_rhs_at(sys: &Biped, x: &Vector8, angles: &Angles, margins: bool) -> Result<SsRhs, BipedError> {
    let q = Vector3::new(x[0], x[1], x[2]);
    let qd = Vector3::new(x[3], x[4], x[5]);
    let pinned = pinned_dynamics_at(sys.model(), angles, &qd);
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
    Ok((dx, qdd, torque, commanded, eval))
}

/// Stance-foot ground force of a pinned motion, from Newton's law on the centre of mass (exactly
/// the KKT multiplier of the floating model restricted to the pinned manifold).
fn pinned_ground_force(model: &BipedModel, angles: &Angles, qde: &Vector5, qd: &Vector3<f64>, qdd: &Vector3<f64>) -> GroundForce {
    let qdde = pinned_accel_to_floating_at(model, angles, qd, qdd);
    let f = model.total_mass() * (com_acceleration_at(model, angles, qde, &qdde) + Vector2::new(0.0, model.gravity));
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
}

fn ss_probe(sys: &Biped, x: &Vector8) -> Result<SsProbe, BipedError> {
    let q = Vector3::new(x[0], x[1], x[2]);
    let qd = Vector3::new(x[3], x[4], x[5]);
    let angles = Angles::of(&q);
    let (derivative, qdd, torque, commanded, governor) = ss_rhs_at(sys, x, &angles, true)?;
    let (qe, qde) = pinned_to_floating_at(sys.model(), &angles, &q, &qd, 0.0);
    let swing = foot_position_at(sys.model(), &angles, &qe, Foot::Swing);
    Ok(SsProbe {
        derivative,
        force: pinned_ground_force(sys.model(), &angles, &qde, &qd, &qdd),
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
    })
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

/// impact, which is applied together with the relabelling: the returned state is the first of the
/// next DS window. Integrates the pinned model with RK4 at `ss_step`; touchdown, stance lift-off,
/// slip, stall and fall are located to `event_tolerance`.
pub fn single_support(sys: &Biped, state: &BipedState, recorder: Option<&mut Trajectory>) -> Result<SsOutcome, BipedError> {
    single_support_with_push(sys, state, None, recorder)
}

pub fn single_support_with_push(
    sys: &Biped,
    state: &BipedState,
    push: Option<Push>,
    mut recorder: Option<&mut Trajectory>,
) -> Result<SsOutcome, BipedError> {
    state.check_finite()?;
    if let Some(p) = &push {
        if !p.theta.is_finite() || p.impulse.iter().any(|v| !v.is_finite()) {
            return Err(BipedError::NonFinite { what: "push" });
        }
    }
    let mut push = push;
    if state.phase != Phase::SingleSupport {
        return Err(BipedError::WrongPhase("single_support needs a state in single support (the window has not ended)".into()));
    }
    let model = &sys.model();
    let anchor = state.stance_anchor;
    // The governor state restarts with each single support (see `erg::initial_reference`).
    let w0 = erg::initial_reference(sys.governor(), sys.gait(), &state.q(), &state.qd());
    let mut x =
        Vector8::from_column_slice(&[state.qe[0], state.qe[1], state.qe[2], state.qde[0], state.qde[1], state.qde[2], w0[0], w0[1]]);
    let mut current = state.clone();
    current.rear_anchor = None;
    current.governor = w0;
    let sync = |current: &mut BipedState, x: &Vector8, time: f64| {
        let (qe, qde) = pinned_to_floating(model, &Vector3::new(x[0], x[1], x[2]), &Vector3::new(x[3], x[4], x[5]), anchor);
        current.qe = qe;
        current.qde = qde;
        current.time = time;
        current.governor = Vector2::new(x[6], x[7]);
    };
    let mut outcome = SsOutcome {
        state: state.clone(),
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
    };
    let start = state.time;
    let h = sys.settings().ss_step;
    let record = |rec: &mut Option<&mut Trajectory>, current: &BipedState, p: &SsProbe| {
        if let Some(r) = rec.as_deref_mut() {
            let governor = p.governor.map(|eval| GovernorSample { w: current.governor, eval });
            r.push(
                current,
                PhaseTag::SingleSupport,
                p.torque,
                Vector2::zeros(),
                ContactForces { stance: Some(p.force), swing: None },
                governor,
            );
        }
    };
    let mut probe = match ss_probe(sys, &x) {
        Ok(p) => p,
        Err(BipedError::Singular { .. }) => return Ok(ss_terminated(outcome, current, TerminationReason::Numerical, &mut recorder)),
        Err(e) => return Err(e),
    };
    sync(&mut current, &x, start);
    // The torque and friction extremes are taken over the steps' end points (as before the
    // governor existed); the output error and the governor figures include the start.
    let summarize = |outcome: &mut SsOutcome, current: &BipedState, probe: &SsProbe, step_end: bool| {
        if step_end {
            outcome.peak_torque = outcome.peak_torque.max(probe.torque.amax());
            outcome.peak_commanded_torque = outcome.peak_commanded_torque.max(probe.commanded.amax());
            outcome.min_friction_margin = outcome.min_friction_margin.min(probe.force.friction_margin(model.friction));
        }
        outcome.peak_output_error = outcome.peak_output_error.max(probe.output_error);
        if let (Some(summary), Some(ev)) = (outcome.governor.as_mut(), probe.governor.as_ref()) {
            summary.add(&current.governor, ev);
        }
    };
    summarize(&mut outcome, &current, &probe, false);
    record(&mut recorder, &current, &probe);
    let max_steps = (sys.settings().max_step_duration / h).ceil() as u64;
    let mut armed = arms_touchdown(&probe, sys.settings());
    for k in 0..max_steps {
        let slope = probe.derivative;
        let advance = |tau: f64| rk4_step_with_slope(&x, &slope, tau, |y| ss_rhs(sys, y).map(|r| r.0));
        let stepped = advance(h).and_then(|xe| Ok((xe, ss_probe(sys, &xe)?)));
        let (x_end, probe_end) = match stepped {
            Ok((xe, pe)) if xe.iter().all(|v| v.is_finite()) => (xe, pe),
            Ok(_) | Err(BipedError::Singular { .. }) => {
                return Ok(ss_terminated(outcome, current, TerminationReason::Numerical, &mut recorder))
            }
            Err(e) => return Err(e),
        };
        let mut fired: Option<(SsEvent, f64)> = None;
        for ev in [SsEvent::Push, SsEvent::Touchdown, SsEvent::Liftoff, SsEvent::Slip, SsEvent::Stall, SsEvent::Fall] {
            let g_end = ss_guard(ev, &probe_end, sys, push.as_ref());
            let triggered = if ev == SsEvent::Touchdown { touchdown_fires(&probe_end, armed) } else { g_end < 0.0 };
            if !triggered {
                continue;
            }
            let g0 = ss_guard(ev, &probe, sys, push.as_ref());
            let tau = locate_event(h, g0, g_end, sys.settings().event_tolerance, |tau| {
                Ok(ss_guard(ev, &ss_probe(sys, &advance(tau)?)?, sys, push.as_ref()))
            })?;
            if fired.is_none_or(|(_, t)| tau < t) {
                fired = Some((ev, tau));
            }
        }
        let (x_next, probe_next, time) = match fired {
            Some((_, tau)) if tau < h => {
                let xt = advance(tau)?;
                (xt, ss_probe(sys, &xt)?, start + k as f64 * h + tau)
            }
            _ => (x_end, probe_end, start + (k + 1) as f64 * h),
        };
        let step_time = time - (start + outcome.duration);
        outcome.hip_work += 0.5 * step_time * (hip_power(&probe.torque, x[4], x[5]) + hip_power(&probe_next.torque, x_next[4], x_next[5]));
        x = x_next;
        probe = probe_next;
        armed |= arms_touchdown(&probe, sys.settings());
        sync(&mut current, &x, time);
        summarize(&mut outcome, &current, &probe, true);
        record(&mut recorder, &current, &probe);
        outcome.duration = time - start;
        match fired {
            None => continue,
            Some((SsEvent::Push, _)) => {
                let p = push.take().expect("a push event needs a pending push");
                let dq = push_velocity_change(model, &Vector3::new(x[0], x[1], x[2]), &Vector3::new(x[3], x[4], x[5]), &p.impulse)?;
                for i in 0..3 {
                    x[3 + i] += dq[i];
                }
                probe = ss_probe(sys, &x)?;
                sync(&mut current, &x, time);
                if let Some(r) = recorder.as_deref_mut() {
                    r.event(&current, EventKind::Push(p.impulse));
                }
                record(&mut recorder, &current, &probe); // the post-push state, at the same time
                continue;
            }
            Some((SsEvent::Touchdown, _)) => {
                let (post, impact) = match apply_swing_impact(model, &current) {
                    // No admissible impact law: outside the model's domain.
                    Ok((_, impact)) if !impact.consistent => {
                        if let Some(r) = recorder.as_deref_mut() {
                            r.event(&current, EventKind::SwingTouchdown(impact));
                        }
                        outcome.impact = Some(impact);
                        return Ok(ss_terminated(outcome, current, TerminationReason::Numerical, &mut recorder));
                    }
                    Ok(r) => r,
                    Err(BipedError::Singular { .. }) => {
                        return Ok(ss_terminated(outcome, current, TerminationReason::Numerical, &mut recorder))
                    }
                    Err(e) => return Err(e),
                };
                outcome.step_length = post.stance_anchor - anchor;
                if let Some(r) = recorder.as_deref_mut() {
                    r.event(&post, EventKind::SwingTouchdown(impact));
                }
                outcome.state = post;
                outcome.impact = Some(impact);
                return Ok(outcome);
            }
            Some((ev, _)) => {
                let reason = match ev {
                    SsEvent::Liftoff => TerminationReason::StanceLiftoff,
                    SsEvent::Slip => TerminationReason::Slip,
                    SsEvent::Stall => TerminationReason::Stalled,
                    _ => TerminationReason::Fall,
                };
                return Ok(ss_terminated(outcome, current, reason, &mut recorder));
            }
        }
    }
    Ok(ss_terminated(outcome, current, TerminationReason::Stalled, &mut recorder))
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
