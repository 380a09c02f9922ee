//! One DS control interval: the window dynamics with both feet (or the stance foot) held, thrust
//! and hip torques, rear-foot lift-off and touchdown, and the termination events.

use std::ops::ControlFlow;

use nalgebra::{SVector, Vector2, Vector3};

use crate::control::erg::CollocatedDynamics;
use crate::control::hzd::{hzd_target, saturate};
use crate::error::BipedError;
use crate::model::state::{BipedState, ContactState, Phase, Vector5};
use crate::physics::contact::{constrained_dynamics_at, Anchors, ContactForces, ContactHold};
use crate::physics::dynamics::{actuation_floating, pinned_dynamics_at, thrust_load, thrust_load_at, PinnedDynamics};
use crate::physics::impact::{swing_foot_impact, ContactMode, ImpactKind, ImpactOutcome};
use crate::physics::kinematics::{foot_position, foot_velocity, restrict_to_pinned_at, Angles, Foot};
use crate::sim::hip_power;
use crate::sim::integrate::{locate_event, rk4_step_with_slope};
use crate::sim::record::{EventKind, PhaseTag, SampleLoads, TerminationReason, Trajectory};
use crate::sim::system::Biped;

type Vector10 = SVector<f64, 10>;

/// Source of the hip torques `(u2, u3)` [N m] in a DS interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HipTorque {
    /// The built-in virtual-constraint controller, evaluated continuously with the thrust included.
    Builtin,
    /// These torques, held over the interval.
    Held(Vector2<f64>),
    /// The built-in controller's torques plus this held correction, saturated together to the
    /// actuator limit (a residual action; a zero correction is exactly [`HipTorque::Builtin`]).
    BuiltinPlus(Vector2<f64>),
}

impl From<Option<Vector2<f64>>> for HipTorque {
    /// `Some(u)`: held torques; `None`: the built-in controller.
    fn from(u: Option<Vector2<f64>>) -> Self {
        u.map_or(Self::Builtin, Self::Held)
    }
}

/// Input of one DS control interval.
#[derive(Clone, Copy, Debug)]
pub struct DsAction<'a> {
    /// Thrust of each thruster \[N\]; saturated to each thruster's range.
    pub thrust: &'a [f64],
    /// Where the hip torques `(u2, u3)` come from.
    pub hip_torque: HipTorque,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IntervalEvents {
    /// The rear foot left the ground (its normal force reached zero).
    pub rear_liftoff: bool,
    /// The rear foot came back down (with an impact).
    pub rear_touchdown: bool,
    /// This interval was the last of the window.
    pub window_end: bool,
}

/// Result of [`ds_interval`].
#[derive(Clone, Debug)]
pub struct IntervalOutcome {
    /// State at the end of the interval (or at the termination).
    pub state: BipedState,
    /// Ground forces at the end of the interval \[N\].
    pub forces: ContactForces,
    /// Smallest friction margin `mu N - |T|` over the feet in contact during the interval \[N\].
    pub min_friction_margin: f64,
    /// Smallest stance normal force during the interval \[N\].
    pub min_stance_normal: f64,
    /// Hip torques at the end of the interval, after saturation [N m].
    pub torque: Vector2<f64>,
    /// Thrust actually applied, after saturation \[N\] (one per thruster).
    pub thrust: Vec<f64>,
    /// Mechanical work of the hip motors over the interval, `integral |u2 q2'| + |u3 q3'| dt` \[J\]
    /// (trapezoidal over the integration steps).
    pub hip_work: f64,
    /// Discrete events.
    pub events: IntervalEvents,
    /// Impact of the rear foot coming down, if it happened.
    pub rear_impact: Option<ImpactOutcome>,
    /// Set when the interval ended the rollout.
    pub termination: Option<TerminationReason>,
}

// ---------------------------------------------------------------------------------------------
// DS window

/// Right-hand side of the window dynamics; returns the derivative, the forces and the torque.
fn window_rhs(
    sys: &Biped,
    x: &Vector10,
    thrust: &[f64],
    hip_torque: HipTorque,
    contacts: ContactState,
    anchors: &Anchors,
) -> Result<(Vector10, ContactForces, Vector2<f64>), BipedError> {
    let model = &sys.model();
    let qe: Vector5 = x.fixed_rows::<5>(0).into_owned();
    let qde: Vector5 = x.fixed_rows::<5>(5).into_owned();
    // One trigonometric evaluation serves the thrust, the pinned controller and the KKT system.
    let angles = Angles::of_floating(&qe);
    let load = thrust_load_at(model, &angles, thrust);
    let torque = match hip_torque {
        HipTorque::Held(u) => u,
        HipTorque::Builtin | HipTorque::BuiltinPlus(_) => {
            let q = Vector3::new(qe[0], qe[1], qe[2]);
            let qd = Vector3::new(qde[0], qde[1], qde[2]);
            let pinned = pinned_dynamics_at(model, &angles, &qd);
            let external = restrict_to_pinned_at(model, &angles, &load.generalized);
            let target = hzd_target(sys.gait(), sys.control(), &q, &qd);
            // The thrust enters as an external force: fold it into the bias.
            let loaded = PinnedDynamics { mass: pinned.mass, bias: pinned.bias - external };
            let builtin = CollocatedDynamics::new(&loaded)?.torque_for(&target)?;
            match hip_torque {
                HipTorque::BuiltinPlus(correction) => saturate(&(builtin + correction), model.torque_limit),
                _ => saturate(&builtin, model.torque_limit),
            }
        }
    };
    let generalized = actuation_floating() * torque + load.generalized;
    let hold = ContactHold { contacts, anchors: *anchors, time_constant: sys.settings().contact_time_constant };
    let motion = constrained_dynamics_at(model, &angles, &qe, &qde, &generalized, &hold)?;
    let mut dx = Vector10::zeros();
    dx.fixed_rows_mut::<5>(0).copy_from(&qde);
    dx.fixed_rows_mut::<5>(5).copy_from(&motion.qdd);
    Ok((dx, motion.forces, torque))
}

/// Guards checked along a window substep.
#[derive(Clone, Copy, Debug)]
struct WindowProbe {
    /// Right-hand side at the probed state (the next RK4 step's first slope).
    derivative: Vector10,
    forces: ContactForces,
    torque: Vector2<f64>,
    rear_height: f64,
    rear_vertical_velocity: f64,
    hip_height: f64,
}

fn window_probe(
    sys: &Biped,
    x: &Vector10,
    thrust: &[f64],
    hip_torque: HipTorque,
    contacts: ContactState,
    anchors: &Anchors,
) -> Result<WindowProbe, BipedError> {
    let (derivative, forces, torque) = window_rhs(sys, x, thrust, hip_torque, contacts, anchors)?;
    let qe: Vector5 = x.fixed_rows::<5>(0).into_owned();
    let qde: Vector5 = x.fixed_rows::<5>(5).into_owned();
    Ok(WindowProbe {
        derivative,
        forces,
        torque,
        rear_height: foot_position(sys.model(), &qe, Foot::Swing)[1],
        rear_vertical_velocity: foot_velocity(sys.model(), &qe, &qde, Foot::Swing)[1],
        hip_height: qe[4],
    })
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum WindowEvent {
    StanceLiftoff,
    StanceSlip,
    /// The rear foot lets go: its normal force reached zero or it left the friction cone.
    RearRelease,
    RearTouchdown,
    Fall,
}

/// Guard value of each window event (positive while it has not happened).
fn window_guard(event: WindowEvent, p: &WindowProbe, mu: f64, min_hip: f64) -> f64 {
    let stance = p.forces.stance.unwrap_or_default();
    let rear = p.forces.swing.unwrap_or_default();
    match event {
        WindowEvent::StanceLiftoff => stance.normal,
        WindowEvent::StanceSlip => stance.friction_margin(mu),
        // As lambda_N -> 0 the cone closes, so an unloading rear foot leaves the cone first. Without a
        // sliding-contact model a rear foot outside the cone is released: it is unloading, not
        // holding the robot (docs/MODEL.md §6).
        WindowEvent::RearRelease => rear.normal.min(rear.friction_margin(mu)),
        WindowEvent::RearTouchdown => p.rear_height,
        WindowEvent::Fall => p.hip_height - min_hip,
    }
}

fn active_window_events(contacts: ContactState) -> &'static [WindowEvent] {
    use WindowEvent::*;
    if contacts.swing {
        &[StanceLiftoff, StanceSlip, RearRelease, Fall]
    } else {
        &[StanceLiftoff, StanceSlip, RearTouchdown, Fall]
    }
}

fn validate_window_input(sys: &Biped, state: &BipedState, action: &DsAction) -> Result<(), BipedError> {
    state.check_finite()?;
    if action.thrust.len() != sys.model().thrusters.len() {
        return Err(BipedError::WrongLength { what: "thrust", expected: sys.model().thrusters.len(), got: action.thrust.len() });
    }
    if action.thrust.iter().any(|v| !v.is_finite()) {
        return Err(BipedError::NonFinite { what: "thrust" });
    }
    if let HipTorque::Held(u) | HipTorque::BuiltinPlus(u) = action.hip_torque {
        if u.iter().any(|v| !v.is_finite()) {
            return Err(BipedError::NonFinite { what: "hip torque" });
        }
    }
    Ok(())
}

/// The thrust of `action` saturated to each thruster's range [N].
fn saturated_thrust(sys: &Biped, action: &DsAction) -> Vec<f64> {
    sys.model().thrusters.iter().zip(action.thrust).map(|(t, &v)| t.saturate(v)).collect()
}

/// The window integration state `(q_e, q_e')` of `state`.
fn window_state(state: &BipedState) -> Vector10 {
    let mut x = Vector10::zeros();
    x.fixed_rows_mut::<5>(0).copy_from(&state.qe);
    x.fixed_rows_mut::<5>(5).copy_from(&state.qde);
    x
}

/// Contact points of `state`'s feet on the ground (the rear one at 0 when it is in the air).
fn window_anchors(state: &BipedState) -> Anchors {
    Anchors { stance: state.stance_anchor, swing: state.rear_anchor.unwrap_or(0.0) }
}

/// Ground forces and hip torques of the window dynamics at `state` under `action`, at that
/// instant: the right-hand side [`ds_interval`] integrates (the NMPC linearises it).
pub fn window_forces(sys: &Biped, state: &BipedState, action: &DsAction) -> Result<(ContactForces, Vector2<f64>), BipedError> {
    validate_window_input(sys, state, action)?;
    let thrust = saturated_thrust(sys, action);
    let (_, forces, torque) = window_rhs(sys, &window_state(state), &thrust, action.hip_torque, state.contacts(), &window_anchors(state))?;
    Ok((forces, torque))
}

/// One DS control interval: thrust (and optionally hip torques) held for `settings.ds_interval`,
/// integrated in `ds_substeps` RK4 substeps with rear-foot lift-off/touchdown, stance lift-off, slip
/// and fall located to `event_tolerance`. After the window's last interval the returned state is in
/// [`Phase::SingleSupport`].
pub fn ds_interval(
    sys: &Biped,
    state: &BipedState,
    action: &DsAction,
    recorder: Option<&mut Trajectory>,
) -> Result<IntervalOutcome, BipedError> {
    validate_window_input(sys, state, action)?;
    let Phase::Window { interval } = state.phase else {
        return Err(BipedError::WrongPhase("ds_interval needs a state inside the DS window".into()));
    };
    let mut run = match WindowRun::begin(sys, state, action, recorder)? {
        ControlFlow::Continue(run) => run,
        ControlFlow::Break(outcome) => return Ok(outcome),
    };
    let settings = sys.settings();
    let h = settings.ds_interval / settings.ds_substeps as f64;
    let mut step_start_time = state.time;
    for substep in 0..settings.ds_substeps {
        if let ControlFlow::Break(stop) = run.substep(h, step_start_time)? {
            return Ok(run.stop(stop));
        }
        // Keep the clock on the interval grid, free of round-off from event splitting.
        step_start_time = state.time + settings.ds_interval * (substep + 1) as f64 / settings.ds_substeps as f64;
        run.next.time = step_start_time;
    }
    Ok(run.end(interval + 1))
}

/// Why an interval ended before its end, and the forces and torque its outcome reports.
#[derive(Clone, Copy, Debug)]
struct Stop {
    reason: TerminationReason,
    forces: ContactForces,
    torque: Vector2<f64>,
    /// The outcome carries the interval's smallest margins and its hip work (a physical end:
    /// stance lift-off, slip, fall); otherwise those of [`terminated`].
    extremes: bool,
}

impl Stop {
    /// The state, the impact law or the dynamics could not be evaluated.
    fn numerical(forces: ContactForces, torque: Vector2<f64>) -> Self {
        Self { reason: TerminationReason::Numerical, forces, torque, extremes: false }
    }
}

/// Where the rest of a substep got to: its end or the earliest located event, and the guards there.
struct Advance {
    /// The earliest event and its time from the current state [s] (`None`: the substep's end).
    event: Option<(WindowEvent, f64)>,
    x: Vector10,
    probe: WindowProbe,
}

/// One DS interval being integrated: the state, the contacts, the guards at the state and the
/// interval's running figures. [`ds_interval`] drives it substep by substep; after
/// [`WindowRun::begin`] the integration allocates nothing (a recorder's samples aside).
struct WindowRun<'a> {
    sys: &'a Biped,
    /// Friction coefficient, lowest hip height [m] and event tolerance [s], read once.
    mu: f64,
    min_hip_height: f64,
    event_tolerance: f64,
    hip_torque: HipTorque,
    /// Saturated thrust [N], held over the interval.
    thrust: Vec<f64>,
    /// Integration state `(q_e, q_e')` and the right-hand side and guards at it.
    x: Vector10,
    probe: WindowProbe,
    contacts: ContactState,
    anchors: Anchors,
    /// The state reported so far: its clock, and `x` as of the last [`WindowRun::finish`].
    next: BipedState,
    events: IntervalEvents,
    rear_impact: Option<ImpactOutcome>,
    min_margin: f64,
    min_normal: f64,
    /// Hip-motor work so far [J].
    hip_work: f64,
    recorder: Option<&'a mut Trajectory>,
}

impl<'a> WindowRun<'a> {
    /// Starts the interval at `state` (inside the window) under `action`. `Break`: the dynamics are
    /// singular at the start, so the interval ends there (`Numerical`).
    fn begin(
        sys: &'a Biped,
        state: &BipedState,
        action: &DsAction,
        mut recorder: Option<&'a mut Trajectory>,
    ) -> Result<ControlFlow<IntervalOutcome, Self>, BipedError> {
        let thrust = saturated_thrust(sys, action);
        let x = window_state(state);
        let (contacts, anchors) = (state.contacts(), window_anchors(state));
        let probe = match window_probe(sys, &x, &thrust, action.hip_torque, contacts, &anchors) {
            Ok(p) => p,
            Err(BipedError::Singular { .. }) => {
                let end = EndedInterval {
                    state: state.clone(),
                    forces: ContactForces::default(),
                    torque: Vector2::zeros(),
                    thrust,
                    events: IntervalEvents::default(),
                    rear_impact: None,
                };
                let out = terminated(end, TerminationReason::Numerical, &mut recorder);
                return Ok(ControlFlow::Break(out));
            }
            Err(e) => return Err(e),
        };
        Ok(ControlFlow::Continue(Self {
            sys,
            mu: sys.model().friction,
            min_hip_height: sys.settings().min_hip_height,
            event_tolerance: sys.settings().event_tolerance,
            hip_torque: action.hip_torque,
            thrust,
            x,
            probe,
            contacts,
            anchors,
            next: state.clone(),
            events: IntervalEvents::default(),
            rear_impact: None,
            min_margin: f64::INFINITY,
            min_normal: f64::INFINITY,
            hip_work: 0.0,
            recorder,
        }))
    }

    /// Integrates one substep of `h` [s] that starts at time `start_time`, split at each located
    /// event, where the contacts switch (at most 16 events per substep). `Break`: the interval ends.
    fn substep(&mut self, h: f64, start_time: f64) -> Result<ControlFlow<Stop>, BipedError> {
        let mut remaining = h;
        let mut elapsed = 0.0;
        for _event_round in 0..16 {
            let Some(advance) = self.advance_to_event(remaining)? else {
                return Ok(ControlFlow::Break(Stop::numerical(self.probe.forces, self.probe.torque)));
            };
            let event = advance.event;
            let tau = event.map_or(remaining, |(_, t)| t);
            self.accept(tau, &advance.x, &advance.probe);
            elapsed += tau;
            remaining -= tau;
            self.next.time = start_time + elapsed;
            self.finish();
            self.record_sample();
            let Some((event, _)) = event else { break };
            if let ControlFlow::Break(stop) = self.apply_event(event)? {
                return Ok(ControlFlow::Break(stop));
            }
            if remaining <= self.event_tolerance {
                break;
            }
        }
        Ok(ControlFlow::Continue(()))
    }

    /// The rest of the substep, `remaining` [s] from the current state, up to its end or to the
    /// earliest event, which may hold at once. `None`: the step failed numerically (singular
    /// dynamics or a non-finite state).
    fn advance_to_event(&self, remaining: f64) -> Result<Option<Advance>, BipedError> {
        // Guards at the start of the (rest of the) substep: an event may hold already.
        for &ev in active_window_events(self.contacts) {
            if self.guard(ev, &self.probe) < 0.0 && ev != WindowEvent::RearTouchdown {
                return Ok(Some(Advance { event: Some((ev, 0.0)), x: self.x, probe: self.probe }));
            }
        }
        let stepped = self.advance(remaining).and_then(|xe| Ok((xe, self.probe_at(&xe)?)));
        let (mut x, mut probe) = match stepped {
            Ok((xe, pe)) if xe.iter().all(|v| v.is_finite()) => (xe, pe),
            Ok(_) | Err(BipedError::Singular { .. }) => return Ok(None),
            Err(e) => return Err(e),
        };
        let event = self.earliest_event(remaining, &probe)?;
        if let Some((_, tau)) = event {
            if tau < remaining {
                x = self.advance(tau)?;
                probe = self.probe_at(&x)?;
            }
        }
        Ok(Some(Advance { event, x, probe }))
    }

    /// The earliest event whose guard crossed zero over the step to `end` (`remaining` [s] after the
    /// current state), located by bisection to `event_tolerance`; a touchdown counts only while the
    /// rear foot moves down.
    fn earliest_event(&self, remaining: f64, end: &WindowProbe) -> Result<Option<(WindowEvent, f64)>, BipedError> {
        let mut fired: Option<(WindowEvent, f64)> = None;
        for &ev in active_window_events(self.contacts) {
            let g_end = self.guard(ev, end);
            let triggered = g_end < 0.0 && (ev != WindowEvent::RearTouchdown || end.rear_vertical_velocity < 0.0);
            if !triggered {
                continue;
            }
            let g0 = self.guard(ev, &self.probe);
            let tau =
                locate_event(remaining, g0, g_end, self.event_tolerance, |tau| Ok(self.guard(ev, &self.probe_at(&self.advance(tau)?)?)))?;
            if fired.is_none_or(|(_, t)| tau < t) {
                fired = Some((ev, tau));
            }
        }
        Ok(fired)
    }

    /// RK4 step of `tau` [s] from the current state, its first slope the probe's.
    fn advance(&self, tau: f64) -> Result<Vector10, BipedError> {
        rk4_step_with_slope(&self.x, &self.probe.derivative, tau, |y| {
            window_rhs(self.sys, y, &self.thrust, self.hip_torque, self.contacts, &self.anchors).map(|r| r.0)
        })
    }

    /// Right-hand side and guards at `x` with the current contacts.
    fn probe_at(&self, x: &Vector10) -> Result<WindowProbe, BipedError> {
        window_probe(self.sys, x, &self.thrust, self.hip_torque, self.contacts, &self.anchors)
    }

    /// Guard value of `event` at `probe` (positive while it has not happened).
    fn guard(&self, event: WindowEvent, probe: &WindowProbe) -> f64 {
        window_guard(event, probe, self.mu, self.min_hip_height)
    }

    /// Moves the run `tau` [s] on, to `x` with its guards `probe`: the hip work (trapezoidal) and
    /// the interval's smallest margins.
    fn accept(&mut self, tau: f64, x: &Vector10, probe: &WindowProbe) {
        self.hip_work += 0.5 * tau * (hip_power(&self.probe.torque, self.x[6], self.x[7]) + hip_power(&probe.torque, x[6], x[7]));
        self.x = *x;
        self.probe = *probe;
        self.min_margin = self.min_margin.min(self.probe.forces.min_friction_margin(self.mu));
        self.min_normal = self.min_normal.min(self.probe.forces.stance.map_or(f64::INFINITY, |f| f.normal));
    }

    /// Handles the located `event`: `Break` for stance lift-off, slip, fall or a rear landing that
    /// cannot hold; otherwise the rear contact switches and the guards are evaluated anew.
    fn apply_event(&mut self, event: WindowEvent) -> Result<ControlFlow<Stop>, BipedError> {
        let physical_end = |reason| Stop { reason, forces: self.probe.forces, torque: self.probe.torque, extremes: true };
        match event {
            WindowEvent::StanceLiftoff => return Ok(ControlFlow::Break(physical_end(TerminationReason::StanceLiftoff))),
            WindowEvent::StanceSlip => return Ok(ControlFlow::Break(physical_end(TerminationReason::Slip))),
            WindowEvent::Fall => return Ok(ControlFlow::Break(physical_end(TerminationReason::Fall))),
            WindowEvent::RearRelease => {
                self.contacts.swing = false;
                self.events.rear_liftoff = true;
                if let Some(r) = self.recorder.as_deref_mut() {
                    r.event(&self.next, EventKind::RearLiftoff);
                }
            }
            WindowEvent::RearTouchdown => {
                if let ControlFlow::Break(stop) = self.land_rear_foot()? {
                    return Ok(ControlFlow::Break(stop));
                }
            }
        }
        // Forces after the switch, for the guards of the rest of the substep.
        match self.probe_at(&self.x) {
            Ok(p) => {
                self.probe = p;
                Ok(ControlFlow::Continue(()))
            }
            Err(BipedError::Singular { .. }) => Ok(ControlFlow::Break(Stop::numerical(ContactForces::default(), Vector2::zeros()))),
            Err(e) => Err(e),
        }
    }

    /// The rear foot comes down: the impact law, then both feet held from there on. `Break` when
    /// the stance foot separates through the impact (`StanceLiftoff`), a foot slides through it
    /// (`Slip`; docs/MODEL.md §5) or no contact mode is admissible (`Numerical`).
    fn land_rear_foot(&mut self) -> Result<ControlFlow<Stop>, BipedError> {
        let model = self.sys.model();
        let qe: Vector5 = self.x.fixed_rows::<5>(0).into_owned();
        let qde: Vector5 = self.x.fixed_rows::<5>(5).into_owned();
        let impact = match swing_foot_impact(model, &qe, &qde) {
            Ok(i) => i,
            Err(BipedError::Singular { .. }) => return Ok(ControlFlow::Break(Stop::numerical(self.probe.forces, self.probe.torque))),
            Err(e) => return Err(e),
        };
        self.events.rear_touchdown = true;
        self.rear_impact = Some(impact);
        if let Some(r) = self.recorder.as_deref_mut() {
            r.event(&self.next, EventKind::RearTouchdown(impact));
        }
        let ending = match impact.kind {
            _ if !impact.consistent => Some(TerminationReason::Numerical),
            ImpactKind::TwoPoint => None,
            // The stance foot separates through the impact.
            ImpactKind::SingleContact => Some(TerminationReason::StanceLiftoff),
            ImpactKind::Sliding if impact.other_mode == ContactMode::Separate => Some(TerminationReason::StanceLiftoff),
            // A foot slides: the model has no sliding contact to continue with.
            ImpactKind::Sliding => Some(TerminationReason::Slip),
        };
        if let Some(reason) = ending {
            return Ok(ControlFlow::Break(Stop { reason, forces: self.probe.forces, torque: self.probe.torque, extremes: false }));
        }
        self.x.fixed_rows_mut::<5>(5).copy_from(&impact.qde_post);
        self.contacts.swing = true;
        self.anchors.swing = foot_position(model, &qe, Foot::Swing)[0];
        Ok(ControlFlow::Continue(()))
    }

    /// Writes the integration state and the rear contact into the reported state.
    fn finish(&mut self) {
        self.next.qe = self.x.fixed_rows::<5>(0).into_owned();
        self.next.qde = self.x.fixed_rows::<5>(5).into_owned();
        self.next.rear_anchor = if self.contacts.swing { Some(self.anchors.swing) } else { None };
    }

    /// Records the reported state as a window sample, if there is a recorder.
    fn record_sample(&mut self) {
        if let Some(r) = self.recorder.as_deref_mut() {
            let thrust_force = thrust_load(self.sys.model(), &self.x.fixed_rows::<5>(0).into_owned(), &self.thrust).force;
            let loads =
                SampleLoads { torque: self.probe.torque, thrust_force, thrusts: &self.thrust, forces: self.probe.forces, governor: None };
            r.push(&self.next, PhaseTag::Window, &loads);
        }
    }

    /// The outcome of an interval ended by `stop`.
    fn stop(mut self, stop: Stop) -> IntervalOutcome {
        self.finish();
        let end = EndedInterval {
            state: self.next,
            forces: stop.forces,
            torque: stop.torque,
            thrust: self.thrust,
            events: self.events,
            rear_impact: self.rear_impact,
        };
        let mut out = terminated(end, stop.reason, &mut self.recorder);
        if stop.extremes {
            out.min_friction_margin = self.min_margin;
            out.min_stance_normal = self.min_normal;
            out.hip_work = self.hip_work;
        }
        out
    }

    /// The outcome of a completed interval, the window's `interval`-th: after the window's last
    /// interval the state is in single support.
    fn end(mut self, interval: u32) -> IntervalOutcome {
        self.finish();
        if interval >= self.sys.settings().window_intervals {
            self.next.phase = Phase::SingleSupport;
            self.events.window_end = true;
            if let Some(r) = self.recorder {
                r.event(&self.next, EventKind::WindowEnd(self.sys.invariance_error(&self.next)));
            }
        } else {
            self.next.phase = Phase::Window { interval };
        }
        IntervalOutcome {
            state: self.next,
            forces: self.probe.forces,
            min_friction_margin: self.min_margin,
            min_stance_normal: self.min_normal,
            torque: self.probe.torque,
            thrust: self.thrust,
            hip_work: self.hip_work,
            events: self.events,
            rear_impact: self.rear_impact,
            termination: None,
        }
    }
}

/// Where an interval that terminates ended: the fields of its [`IntervalOutcome`] besides the
/// extremes and the reason.
struct EndedInterval {
    /// State at the termination.
    state: BipedState,
    /// Ground forces there [N].
    forces: ContactForces,
    /// Hip torques there, after saturation [N m].
    torque: Vector2<f64>,
    /// Thrust applied, after saturation [N] (one per thruster).
    thrust: Vec<f64>,
    /// Discrete events of the interval so far.
    events: IntervalEvents,
    /// The rear-foot impact of the interval, if any.
    rear_impact: Option<ImpactOutcome>,
}

/// The outcome of an interval that `end`ed for `reason`, the termination recorded.
fn terminated(end: EndedInterval, reason: TerminationReason, recorder: &mut Option<&mut Trajectory>) -> IntervalOutcome {
    let EndedInterval { state, forces, torque, thrust, events, rear_impact } = end;
    if let Some(r) = recorder.as_deref_mut() {
        r.event(&state, EventKind::Termination(reason));
    }
    // The caller fills in the interval's extremes when it has them.
    IntervalOutcome {
        state,
        forces,
        min_friction_margin: f64::NEG_INFINITY,
        min_stance_normal: forces.stance.map_or(f64::NEG_INFINITY, |f| f.normal),
        torque,
        thrust,
        hip_work: 0.0,
        events,
        rear_impact,
        termination: Some(reason),
    }
}
