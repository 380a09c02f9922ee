//! One DS control interval: the window dynamics with both feet (or the stance foot) held, thrust
//! and hip torques, rear-foot lift-off and touchdown, and the termination events.

use nalgebra::{SVector, Vector2, Vector3};

use crate::control::erg::CollocatedDynamics;
use crate::control::hzd::{hzd_target, saturate};
use crate::error::BipedError;
use crate::model::state::{BipedState, ContactState, Phase, Vector5};
use crate::physics::contact::{constrained_dynamics_at, Anchors, ContactForces};
use crate::physics::dynamics::{actuation_floating, pinned_dynamics_at, thrust_load, thrust_load_at, PinnedDynamics};
use crate::physics::impact::{swing_foot_impact, ImpactKind, ImpactOutcome};
use crate::physics::kinematics::{foot_position, foot_velocity, restrict_to_pinned_at, Angles, Foot};
use crate::sim::hip_power;
use crate::sim::integrate::{locate_event, rk4_step_with_slope};
use crate::sim::record::{EventKind, PhaseTag, TerminationReason, Trajectory};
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
    /// Thrust of each thruster [N]; saturated to each thruster's range.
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
    /// Ground forces at the end of the interval [N].
    pub forces: ContactForces,
    /// Smallest friction margin `mu N - |T|` over the feet in contact during the interval [N].
    pub min_friction_margin: f64,
    /// Smallest stance normal force during the interval [N].
    pub min_stance_normal: f64,
    /// Hip torques at the end of the interval, after saturation [N m].
    pub torque: Vector2<f64>,
    /// Thrust actually applied, after saturation [N] (one per thruster).
    pub thrust: Vec<f64>,
    /// Mechanical work of the hip motors over the interval, `integral |u2 q2'| + |u3 q3'| dt` [J]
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
    let motion = constrained_dynamics_at(model, &angles, &qe, &qde, &generalized, contacts, anchors, sys.settings().contact_time_constant)?;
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

/// Ground forces and hip torques of the window dynamics at `state` under `action`, at that
/// instant: the right-hand side [`ds_interval`] integrates (the NMPC linearises it).
pub fn window_forces(sys: &Biped, state: &BipedState, action: &DsAction) -> Result<(ContactForces, Vector2<f64>), BipedError> {
    validate_window_input(sys, state, action)?;
    let thrust: Vec<f64> = sys.model().thrusters.iter().zip(action.thrust).map(|(t, &v)| t.saturate(v)).collect();
    let mut x = Vector10::zeros();
    x.fixed_rows_mut::<5>(0).copy_from(&state.qe);
    x.fixed_rows_mut::<5>(5).copy_from(&state.qde);
    let anchors = Anchors { stance: state.stance_anchor, swing: state.rear_anchor.unwrap_or(0.0) };
    let (_, forces, torque) = window_rhs(sys, &x, &thrust, action.hip_torque, state.contacts(), &anchors)?;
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
    mut recorder: Option<&mut Trajectory>,
) -> Result<IntervalOutcome, BipedError> {
    validate_window_input(sys, state, action)?;
    let Phase::Window { interval } = state.phase else {
        return Err(BipedError::WrongPhase("ds_interval needs a state inside the DS window".into()));
    };
    let model = &sys.model();
    let settings = &sys.settings();
    let mu = model.friction;
    let thrust: Vec<f64> = model.thrusters.iter().zip(action.thrust).map(|(t, &v)| t.saturate(v)).collect();
    let mut next = state.clone();
    let mut x = Vector10::zeros();
    x.fixed_rows_mut::<5>(0).copy_from(&state.qe);
    x.fixed_rows_mut::<5>(5).copy_from(&state.qde);
    let mut contacts = state.contacts();
    let mut anchors = Anchors { stance: state.stance_anchor, swing: state.rear_anchor.unwrap_or(0.0) };
    let mut events = IntervalEvents::default();
    let mut rear_impact = None;
    let mut min_margin = f64::INFINITY;
    let mut min_normal = f64::INFINITY;
    let mut hip_work = 0.0;
    let h = settings.ds_interval / settings.ds_substeps as f64;
    let thrust_force = |x: &Vector10| thrust_load(model, &x.fixed_rows::<5>(0).into_owned(), &thrust).force;

    let finish = |next: &mut BipedState, x: &Vector10, contacts: ContactState, anchors: &Anchors| {
        next.qe = x.fixed_rows::<5>(0).into_owned();
        next.qde = x.fixed_rows::<5>(5).into_owned();
        next.rear_anchor = if contacts.swing { Some(anchors.swing) } else { None };
    };

    let mut probe = match window_probe(sys, &x, &thrust, action.hip_torque, contacts, &anchors) {
        Ok(p) => p,
        Err(BipedError::Singular { .. }) => {
            return Ok(terminated(
                next,
                ContactForces::default(),
                Vector2::zeros(),
                thrust,
                events,
                None,
                TerminationReason::Numerical,
                &mut recorder,
            ))
        }
        Err(e) => return Err(e),
    };
    let mut step_start_time = state.time;
    for substep in 0..settings.ds_substeps {
        let mut remaining = h;
        let mut elapsed_in_substep = 0.0;
        for _event_round in 0..16 {
            // Guards at the start of the (rest of the) substep: an event may hold already.
            let mut fired: Option<(WindowEvent, f64)> = None;
            for &ev in active_window_events(contacts) {
                if window_guard(ev, &probe, mu, settings.min_hip_height) < 0.0 && ev != WindowEvent::RearTouchdown {
                    fired = Some((ev, 0.0));
                    break;
                }
            }
            let mut x_end = x;
            let mut probe_end = probe;
            if fired.is_none() {
                let slope = probe.derivative;
                let advance = |tau: f64| {
                    rk4_step_with_slope(&x, &slope, tau, |y| {
                        window_rhs(sys, y, &thrust, action.hip_torque, contacts, &anchors).map(|r| r.0)
                    })
                };
                let stepped =
                    advance(remaining).and_then(|xe| Ok((xe, window_probe(sys, &xe, &thrust, action.hip_torque, contacts, &anchors)?)));
                match stepped {
                    Ok((xe, pe)) if xe.iter().all(|v| v.is_finite()) => {
                        x_end = xe;
                        probe_end = pe;
                    }
                    Ok(_) | Err(BipedError::Singular { .. }) => {
                        finish(&mut next, &x, contacts, &anchors);
                        return Ok(terminated(
                            next,
                            probe.forces,
                            probe.torque,
                            thrust,
                            events,
                            rear_impact,
                            TerminationReason::Numerical,
                            &mut recorder,
                        ));
                    }
                    Err(e) => return Err(e),
                }
                for &ev in active_window_events(contacts) {
                    let g_end = window_guard(ev, &probe_end, mu, settings.min_hip_height);
                    let triggered = g_end < 0.0 && (ev != WindowEvent::RearTouchdown || probe_end.rear_vertical_velocity < 0.0);
                    if !triggered {
                        continue;
                    }
                    let g0 = window_guard(ev, &probe, mu, settings.min_hip_height);
                    let tau = locate_event(remaining, g0, g_end, settings.event_tolerance, |tau| {
                        let xt = advance(tau)?;
                        Ok(window_guard(
                            ev,
                            &window_probe(sys, &xt, &thrust, action.hip_torque, contacts, &anchors)?,
                            mu,
                            settings.min_hip_height,
                        ))
                    })?;
                    if fired.is_none_or(|(_, t)| tau < t) {
                        fired = Some((ev, tau));
                    }
                }
                if let Some((_, tau)) = fired {
                    if tau < remaining {
                        x_end = advance(tau)?;
                        probe_end = window_probe(sys, &x_end, &thrust, action.hip_torque, contacts, &anchors)?;
                    }
                }
            }
            let tau = fired.map_or(remaining, |(_, t)| t);
            hip_work += 0.5 * tau * (hip_power(&probe.torque, x[6], x[7]) + hip_power(&probe_end.torque, x_end[6], x_end[7]));
            x = x_end;
            probe = probe_end;
            elapsed_in_substep += tau;
            remaining -= tau;
            next.time = step_start_time + elapsed_in_substep;
            min_margin = min_margin.min(probe.forces.min_friction_margin(mu));
            min_normal = min_normal.min(probe.forces.stance.map_or(f64::INFINITY, |f| f.normal));
            finish(&mut next, &x, contacts, &anchors);
            if let Some(r) = recorder.as_deref_mut() {
                r.push(&next, PhaseTag::Window, probe.torque, thrust_force(&x), probe.forces, None);
            }
            let Some((event, _)) = fired else { break };
            match event {
                WindowEvent::StanceLiftoff | WindowEvent::StanceSlip | WindowEvent::Fall => {
                    let reason = match event {
                        WindowEvent::StanceLiftoff => TerminationReason::StanceLiftoff,
                        WindowEvent::Fall => TerminationReason::Fall,
                        _ => TerminationReason::Slip,
                    };
                    let mut out = terminated(next, probe.forces, probe.torque, thrust, events, rear_impact, reason, &mut recorder);
                    out.min_friction_margin = min_margin;
                    out.min_stance_normal = min_normal;
                    out.hip_work = hip_work;
                    return Ok(out);
                }
                WindowEvent::RearRelease => {
                    contacts.swing = false;
                    events.rear_liftoff = true;
                    if let Some(r) = recorder.as_deref_mut() {
                        r.event(&next, EventKind::RearLiftoff);
                    }
                }
                WindowEvent::RearTouchdown => {
                    let qe: Vector5 = x.fixed_rows::<5>(0).into_owned();
                    let qde: Vector5 = x.fixed_rows::<5>(5).into_owned();
                    let impact = match swing_foot_impact(model, &qe, &qde) {
                        Ok(i) => i,
                        Err(BipedError::Singular { .. }) => {
                            finish(&mut next, &x, contacts, &anchors);
                            return Ok(terminated(
                                next,
                                probe.forces,
                                probe.torque,
                                thrust,
                                events,
                                rear_impact,
                                TerminationReason::Numerical,
                                &mut recorder,
                            ));
                        }
                        Err(e) => return Err(e),
                    };
                    events.rear_touchdown = true;
                    rear_impact = Some(impact);
                    if let Some(r) = recorder.as_deref_mut() {
                        r.event(&next, EventKind::RearTouchdown(impact));
                    }
                    if impact.kind == ImpactKind::SingleContact || !impact.consistent {
                        // Landing on the rear foot would pull the stance foot off the ground (or no
                        // impact law is admissible).
                        let reason = if impact.consistent { TerminationReason::StanceLiftoff } else { TerminationReason::Numerical };
                        finish(&mut next, &x, contacts, &anchors);
                        return Ok(terminated(next, probe.forces, probe.torque, thrust, events, rear_impact, reason, &mut recorder));
                    }
                    x.fixed_rows_mut::<5>(5).copy_from(&impact.qde_post);
                    contacts.swing = true;
                    anchors.swing = foot_position(model, &qe, Foot::Swing)[0];
                }
            }
            // Forces after the switch, for the guards of the rest of the substep.
            probe = match window_probe(sys, &x, &thrust, action.hip_torque, contacts, &anchors) {
                Ok(p) => p,
                Err(BipedError::Singular { .. }) => {
                    finish(&mut next, &x, contacts, &anchors);
                    return Ok(terminated(
                        next,
                        ContactForces::default(),
                        Vector2::zeros(),
                        thrust,
                        events,
                        rear_impact,
                        TerminationReason::Numerical,
                        &mut recorder,
                    ));
                }
                Err(e) => return Err(e),
            };
            if remaining <= settings.event_tolerance {
                break;
            }
        }
        // Keep the clock on the interval grid, free of round-off from event splitting.
        step_start_time = state.time + settings.ds_interval * (substep + 1) as f64 / settings.ds_substeps as f64;
        next.time = step_start_time;
    }
    finish(&mut next, &x, contacts, &anchors);
    let interval = interval + 1;
    if interval >= settings.window_intervals {
        next.phase = Phase::SingleSupport;
        events.window_end = true;
        if let Some(r) = recorder {
            r.event(&next, EventKind::WindowEnd);
        }
    } else {
        next.phase = Phase::Window { interval };
    }
    Ok(IntervalOutcome {
        state: next,
        forces: probe.forces,
        min_friction_margin: min_margin,
        min_stance_normal: min_normal,
        torque: probe.torque,
        thrust,
        hip_work,
        events,
        rear_impact,
        termination: None,
    })
}

#[allow(clippy::too_many_arguments)]
fn terminated(
    state: BipedState,
    forces: ContactForces,
    torque: Vector2<f64>,
    thrust: Vec<f64>,
    events: IntervalEvents,
    rear_impact: Option<ImpactOutcome>,
    reason: TerminationReason,
    recorder: &mut Option<&mut Trajectory>,
) -> IntervalOutcome {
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
