//! A single-support phase in progress ([`SsRun`]): RK4 on the closed loop, its events located
//! and handled (pushes, touchdown with the impact, termination), advanced in pieces.

use nalgebra::{Vector2, Vector3};

use crate::control::erg::{self, GovernorSample};
use crate::error::BipedError;
use crate::model::params::Thruster;
use crate::model::state::{BipedState, Phase};
use crate::physics::contact::{ContactForces, GroundForce};
use crate::physics::impact::{apply_swing_impact, ImpactKind};
use crate::physics::kinematics::pinned_to_floating;
use crate::sim::hip_power;
use crate::sim::integrate::{locate_event, rk4_step_with_slope};
use crate::sim::push::{push_velocity_change, Push};
use crate::sim::record::{EventKind, PhaseTag, SampleLoads, TerminationReason, Trajectory};
use crate::sim::system::Biped;

use super::closed_loop::{pinned_point, ss_probe, ss_rhs, SsProbe, Vector8};
use super::events::{arms_touchdown, ss_guard, touchdown_fires, SsEvent};
use super::outcome::{SsIntervalFigures, SsOutcome};

/// A single-support phase in progress, advanced in pieces: the whole phase at once
/// ([`super::single_support_with_push`]), or one control interval at a time with a thrust the caller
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

    /// The thrust in use, saturated \[N\] (empty: off).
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

    /// Sets the thrust of the coming steps: each entry saturated to its thruster's range \[N\]. A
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
            let loads = SampleLoads {
                torque: p.torque,
                thrust_force: p.thrust_force,
                thrusts: &self.thrust,
                forces: ContactForces { stance: Some(p.force), swing: None },
                governor,
            };
            r.push(&self.current, PhaseTag::SingleSupport, &loads);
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
