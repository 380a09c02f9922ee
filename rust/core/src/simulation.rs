//! The hybrid simulator: single support -> impact and relabelling -> DS window -> single support.
//!
//! [`Biped`] holds everything constant (model, gait, gains, settings: the `mjModel`); [`BipedState`]
//! is the one mutable state (the `mjData`). The phase functions are pure: they take the state by
//! reference and return the next one.
//! - [`ds_interval`]: one DS control interval `(model, state, action) -> (state, forces, events)`.
//! - [`single_support`]: from the end of a window to the next impact, relabelled.
//! - [`gait_step`] and [`simulate`]: whole steps under a [`ThrustLaw`](crate::thrust::ThrustLaw).

use nalgebra::{SVector, Vector2, Vector3};

use crate::action::HipTorque;
use crate::contact::{constrained_dynamics_at, Anchors, ContactForces, ContactState, GroundForce};
use crate::control::{hzd_target, output_error, saturate, ControlParams, PinnedResponse};
use crate::dynamics::{
    actuation_floating, com_acceleration_at, foot_jacobian_at, foot_position, foot_position_at, foot_velocity,
    pinned_accel_to_floating_at, pinned_dynamics, pinned_dynamics_at, pinned_to_floating, pinned_to_floating_at, restrict_to_pinned_at, thrust_load,
    thrust_load_at, Angles, Foot, PinnedDynamics, Vector5,
};
use crate::error::BipedError;
use crate::gait::{Gait, NominalOrbit};
use crate::governor::{self, CollocatedDynamics, GovernorEval, GovernorParams, GovernorSample};
use crate::impact::{relabel, swing_foot_impact, ImpactKind, ImpactOutcome};
use crate::integrate::{locate_event, rk4_step_with_slope};
use crate::model::BipedModel;
use crate::thrust::ThrustLaw;

type Vector8 = SVector<f64, 8>;
type Vector10 = SVector<f64, 10>;

/// Numerical and timing settings of the hybrid simulator.
#[derive(Clone, Debug, PartialEq)]
pub struct SimSettings {
    /// Runge-Kutta step in single support [s] (default: 2e-3; the step-size study in docs/MODEL.md §7
    /// puts its impact-time error at 1.1e-8 s with the ERG on).
    pub ss_step: f64,
    /// Length of one DS control interval, the env's step [s] (default: 2e-3).
    pub ds_interval: f64,
    /// Runge-Kutta substeps per DS control interval (default: 4, i.e. 0.5 ms).
    pub ds_substeps: u32,
    /// Control intervals per DS window; window length = `ds_interval * window_intervals` (default: 10, 20 ms).
    pub window_intervals: u32,
    /// Baumgarte time constant holding the feet in contact [s] (default: 2e-3).
    pub contact_time_constant: f64,
    /// Longest single-support phase before the step counts as stalled [s] (default: 3.0).
    pub max_step_duration: f64,
    /// Hip height below which the robot has fallen [m] (default: 0.4).
    pub min_hip_height: f64,
    /// Time tolerance of event location [s] (default: 1e-12).
    pub event_tolerance: f64,
    /// Height the swing foot must reach in the second half of the step before its touchdown guard
    /// is armed [m] (default: 0.002). Rigid equal legs scuff the ground once near mid-stance; this
    /// keeps that scuff from counting as a step.
    pub touchdown_arm_height: f64,
}

impl Default for SimSettings {
    fn default() -> Self {
        Self {
            ss_step: 2e-3,
            ds_interval: 2e-3,
            ds_substeps: 4,
            window_intervals: 10,
            contact_time_constant: 2e-3,
            max_step_duration: 3.0,
            min_hip_height: 0.4,
            event_tolerance: 1e-12,
            touchdown_arm_height: 0.002,
        }
    }
}

impl SimSettings {
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), BipedError> {
        let positive = [
            ("ss_step", self.ss_step),
            ("ds_interval", self.ds_interval),
            ("contact_time_constant", self.contact_time_constant),
            ("max_step_duration", self.max_step_duration),
            ("event_tolerance", self.event_tolerance),
        ];
        for (name, v) in positive {
            if !v.is_finite() || v <= 0.0 {
                return Err(BipedError::InvalidParameter { name, reason: format!("must be finite and > 0, got {v}") });
            }
        }
        if self.ds_substeps == 0 || self.window_intervals == 0 {
            return Err(BipedError::InvalidParameter { name: "ds_substeps/window_intervals", reason: "must be >= 1".into() });
        }
        if !self.touchdown_arm_height.is_finite() || self.touchdown_arm_height < 0.0 {
            return Err(BipedError::InvalidParameter { name: "touchdown_arm_height", reason: "must be finite and >= 0".into() });
        }
        if !self.min_hip_height.is_finite() {
            return Err(BipedError::InvalidParameter { name: "min_hip_height", reason: "must be finite".into() });
        }
        Ok(())
    }

    /// Window length [s].
    pub fn window_duration(&self) -> f64 {
        self.ds_interval * self.window_intervals as f64
    }
}

/// The immutable system: model, gait, controller gains and settings, plus the nominal orbit
/// derived from them.
#[derive(Clone, Debug)]
pub struct Biped {
    /// Physical parameters.
    pub model: BipedModel,
    /// Virtual constraints and nominal speed.
    pub gait: Gait,
    /// PD gains of the joint controller.
    pub control: ControlParams,
    /// Integration and timing settings.
    pub settings: SimSettings,
    /// Explicit reference governor of the single-support controller (default: on,
    /// [`GovernorParams::default`]).
    pub governor: GovernorParams,
    orbit: NominalOrbit,
}

impl Default for Biped {
    fn default() -> Self {
        Self::new(BipedModel::default(), Gait::default_gait(), ControlParams::default(), SimSettings::default())
            .expect("the default system is valid")
    }
}

impl Biped {
    /// Validates the parts and derives the nominal orbit.
    pub fn new(model: BipedModel, gait: Gait, control: ControlParams, settings: SimSettings) -> Result<Self, BipedError> {
        model.validate()?;
        gait.validate()?;
        settings.validate()?;
        control.validate()?;
        let orbit = NominalOrbit::new(&model, &gait);
        Ok(Self { model, gait, control, settings, governor: GovernorParams::default(), orbit })
    }

    /// The same system with the governor parameters `governor` (validated).
    pub fn with_governor(mut self, governor: GovernorParams) -> Result<Self, BipedError> {
        governor.validate()?;
        self.governor = governor;
        Ok(self)
    }

    /// Effective hip-torque limit of the single-support controller [N m]:
    /// `min(control.single_support_torque_limit, model.torque_limit)`. The plain law saturates at it
    /// and the governor takes it as `u_max`; the DS window (built-in controller and decoded
    /// full-mode torques) is held to `model.torque_limit` only.
    #[inline]
    pub fn single_support_torque_limit(&self) -> f64 {
        self.control.single_support_torque_limit.min(self.model.torque_limit)
    }

    /// The nominal orbit (zero dynamics through the gait's nominal start).
    pub fn orbit(&self) -> &NominalOrbit {
        &self.orbit
    }

    /// A single-support state on the zero-dynamics manifold at phase `theta` with stance velocity
    /// `q1_dot`, stance foot at the origin.
    pub fn state_on_manifold(&self, theta: f64, q1_dot: f64) -> BipedState {
        let (q, qd) = self.gait.state_on_manifold(theta, q1_dot);
        let (qe, qde) = pinned_to_floating(&self.model, &q, &qd, 0.0);
        let governor = governor::initial_reference(&self.governor, &self.gait, &q, &qd);
        BipedState { qe, qde, stance_anchor: 0.0, rear_anchor: None, phase: Phase::SingleSupport, time: 0.0, gait_steps: 0, governor }
    }

    /// The nominal start of a step: the nominal orbit just before impact (`theta = 1`), through the
    /// impact map and relabelling, at the beginning of the DS window. The new stance foot is at the
    /// origin.
    pub fn nominal_start(&self) -> BipedState {
        let pre = self.state_on_manifold(1.0, self.orbit.stance_velocity(1.0));
        let (mut state, _) = apply_swing_impact(&self.model, &pre).expect("the nominal orbit reaches its impact");
        let shift = state.stance_anchor;
        state.qe[3] -= shift;
        state.stance_anchor = 0.0;
        state.rear_anchor = state.rear_anchor.map(|x| x - shift);
        state.gait_steps = 0;
        state
    }
}

/// Where in the gait cycle a state is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Inside the DS window; `interval` control intervals of it have elapsed.
    Window {
        /// Elapsed control intervals.
        interval: u32,
    },
    /// Single support, thrusters off.
    SingleSupport,
}

/// The simulator state.
#[derive(Clone, Debug, PartialEq)]
pub struct BipedState {
    /// Floating coordinates `(q1, q2, q3, x_hip, y_hip)` [rad, m].
    pub qe: Vector5,
    /// Floating velocities [rad/s, m/s].
    pub qde: Vector5,
    /// x of the stance-foot contact point [m].
    pub stance_anchor: f64,
    /// x of the rear-foot contact point while that foot is on the ground in the window [m].
    pub rear_anchor: Option<f64>,
    /// Gait phase.
    pub phase: Phase,
    /// Simulated time [s].
    pub time: f64,
    /// Completed gait steps (impacts of the swing foot).
    pub gait_steps: u32,
    /// Governed velocity reference `w` of `(q2, q3)` [rad/s]: integrated in single support, reset
    /// at the start of each single support to [`governor::initial_reference`]; carried unchanged
    /// through the DS window (where the plain controller runs).
    pub governor: Vector2<f64>,
}

impl BipedState {
    /// Joint angles `(q1, q2, q3)` [rad].
    pub fn q(&self) -> Vector3<f64> {
        Vector3::new(self.qe[0], self.qe[1], self.qe[2])
    }
    /// Joint velocities [rad/s].
    pub fn qd(&self) -> Vector3<f64> {
        Vector3::new(self.qde[0], self.qde[1], self.qde[2])
    }
    /// Which feet are held on the ground in the current phase.
    pub fn contacts(&self) -> ContactState {
        ContactState { stance: true, swing: self.rear_anchor.is_some() }
    }
    fn check_finite(&self) -> Result<(), BipedError> {
        let ok = self.qe.iter().chain(self.qde.iter()).all(|v| v.is_finite())
            && self.stance_anchor.is_finite()
            && self.time.is_finite()
            && self.rear_anchor.map_or(true, f64::is_finite)
            && self.governor.iter().all(|v| v.is_finite());
        if ok {
            Ok(())
        } else {
            Err(BipedError::NonFinite { what: "state" })
        }
    }
}

/// Why a rollout ended early.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TerminationReason {
    /// The hip dropped below `min_hip_height`.
    Fall,
    /// The stance foot's normal force reached zero.
    StanceLiftoff,
    /// A foot in contact left the friction cone.
    Slip,
    /// The phase stopped advancing (`q1' <= 0`) or the step took too long.
    Stalled,
    /// The state left the model's domain: singular dynamics, non-finite numbers, or an impact that
    /// no admissible impact law resolves.
    Numerical,
}

impl TerminationReason {
    /// Lower-case name used in the env's `info["termination_reason"]`.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Fall => "fall",
            Self::StanceLiftoff => "stance_liftoff",
            Self::Slip => "slip",
            Self::Stalled => "stalled",
            Self::Numerical => "numerical",
        }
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

/// Mechanical power of the hip motors `|u2 q2'| + |u3 q3'|` [W]: motors that do not recover
/// energy, so negative work costs as much as positive (docs/MODEL.md, cost of transport).
fn hip_power(torque: &Vector2<f64>, qd2: f64, qd3: f64) -> f64 {
    (torque[0] * qd2).abs() + (torque[1] * qd3).abs()
}

/// Discrete events of a DS interval.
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
    /// Smallest value of each constraint row, in the order of [`governor::CONSTRAINT_NAMES`].
    pub min_margins: [f64; governor::N_CONSTRAINTS],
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
            min_margins: [f64::INFINITY; governor::N_CONSTRAINTS],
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

/// Phase tag of a trajectory sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PhaseTag {
    /// Inside a DS window.
    Window,
    /// Single support.
    SingleSupport,
}

/// One recorded instant.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// Time [s].
    pub time: f64,
    /// Phase.
    pub phase: PhaseTag,
    /// Completed gait steps at this instant.
    pub gait_step: u32,
    /// Floating coordinates.
    pub qe: Vector5,
    /// Floating velocities.
    pub qde: Vector5,
    /// Applied hip torques [N m].
    pub torque: Vector2<f64>,
    /// Net thrust force [N].
    pub thrust_force: Vector2<f64>,
    /// Ground forces [N].
    pub forces: ContactForces,
    /// x of the stance foot [m].
    pub stance_anchor: f64,
    /// Governor state and figures (`w`, `Gamma`, `V`, constraint margins); single-support samples
    /// with the governor on only.
    pub governor: Option<GovernorSample>,
}

/// Kind of a recorded event.
#[derive(Clone, Debug, PartialEq)]
pub enum EventKind {
    /// The swing foot landed ahead (then the legs were relabelled).
    SwingTouchdown(ImpactOutcome),
    /// The rear foot left the ground in the window.
    RearLiftoff,
    /// The rear foot came back down in the window.
    RearTouchdown(ImpactOutcome),
    /// An external push on the hip in single support (impulse [N s]).
    Push(Vector2<f64>),
    /// The DS window ended.
    WindowEnd,
    /// The rollout ended.
    Termination(TerminationReason),
}

/// One recorded event.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// Time [s].
    pub time: f64,
    /// Completed gait steps when it happened.
    pub gait_step: u32,
    /// What happened.
    pub kind: EventKind,
}

/// Samples and events of a rollout, for plots.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trajectory {
    /// Samples at every integration step.
    pub samples: Vec<Sample>,
    /// Events in time order.
    pub events: Vec<Event>,
}

impl Trajectory {
    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        state: &BipedState,
        phase: PhaseTag,
        torque: Vector2<f64>,
        thrust_force: Vector2<f64>,
        forces: ContactForces,
        governor: Option<GovernorSample>,
    ) {
        self.samples.push(Sample {
            time: state.time,
            phase,
            gait_step: state.gait_steps,
            qe: state.qe,
            qde: state.qde,
            torque,
            thrust_force,
            forces,
            stance_anchor: state.stance_anchor,
            governor,
        });
    }
    fn event(&mut self, state: &BipedState, kind: EventKind) {
        self.events.push(Event { time: state.time, gait_step: state.gait_steps, kind });
    }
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
    let model = &sys.model;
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
            let target = hzd_target(&sys.gait, &sys.control, &q, &qd);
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
    let motion =
        constrained_dynamics_at(model, &angles, &qe, &qde, &generalized, contacts, anchors, sys.settings.contact_time_constant)?;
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
        rear_height: foot_position(&sys.model, &qe, Foot::Swing)[1],
        rear_vertical_velocity: foot_velocity(&sys.model, &qe, &qde, Foot::Swing)[1],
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
    if action.thrust.len() != sys.model.thrusters.len() {
        return Err(BipedError::WrongLength { what: "thrust", expected: sys.model.thrusters.len(), got: action.thrust.len() });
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
    let thrust: Vec<f64> = sys.model.thrusters.iter().zip(action.thrust).map(|(t, &v)| t.saturate(v)).collect();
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
    let model = &sys.model;
    let settings = &sys.settings;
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
            return Ok(terminated(next, ContactForces::default(), Vector2::zeros(), thrust, events, None, TerminationReason::Numerical, &mut recorder))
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
                    rk4_step_with_slope(&x, &slope, tau, |y| window_rhs(sys, y, &thrust, action.hip_torque, contacts, &anchors).map(|r| r.0))
                };
                let stepped = advance(remaining).and_then(|xe| Ok((xe, window_probe(sys, &xe, &thrust, action.hip_torque, contacts, &anchors)?)));
                match stepped {
                    Ok((xe, pe)) if xe.iter().all(|v| v.is_finite()) => {
                        x_end = xe;
                        probe_end = pe;
                    }
                    Ok(_) | Err(BipedError::Singular { .. }) => {
                        finish(&mut next, &x, contacts, &anchors);
                        return Ok(terminated(next, probe.forces, probe.torque, thrust, events, rear_impact, TerminationReason::Numerical, &mut recorder));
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
                        Ok(window_guard(ev, &window_probe(sys, &xt, &thrust, action.hip_torque, contacts, &anchors)?, mu, settings.min_hip_height))
                    })?;
                    if fired.map_or(true, |(_, t)| tau < t) {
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
                            return Ok(terminated(next, probe.forces, probe.torque, thrust, events, rear_impact, TerminationReason::Numerical, &mut recorder));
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
                    return Ok(terminated(next, ContactForces::default(), Vector2::zeros(), thrust, events, rear_impact, TerminationReason::Numerical, &mut recorder));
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
        if let Some(r) = recorder.as_deref_mut() {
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
    let pinned = pinned_dynamics_at(&sys.model, angles, &qd);
    let (torque, commanded, qdd, eval) = if sys.governor.enabled {
        let w = Vector2::new(x[6], x[7]);
        let (params, gains, gait, u_max) = (&sys.governor, &sys.control, &sys.gait, sys.single_support_torque_limit());
        let ev = if margins {
            governor::evaluate(params, gains, gait, u_max, &pinned, &q, &qd, &w)?
        } else {
            governor::evaluate_law(params, gains, gait, u_max, &pinned, &q, &qd, &w)?.0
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
        let commanded = response.torque_for(&hzd_target(&sys.gait, &sys.control, &q, &qd))?;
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
    let (qe, qde) = pinned_to_floating_at(&sys.model, &angles, &q, &qd, 0.0);
    let swing = foot_position_at(&sys.model, &angles, &qe, Foot::Swing);
    Ok(SsProbe {
        derivative,
        force: pinned_ground_force(&sys.model, &angles, &qde, &qd, &qdd),
        torque,
        commanded,
        swing_height: swing[1],
        swing_ahead: swing[0],
        swing_vertical_velocity: (foot_jacobian_at(&sys.model, &angles, Foot::Swing) * qde)[1],
        hip_height: qe[4],
        theta: sys.gait.phase(q[0]),
        q1_dot: qd[0],
        output_error: governor.map_or_else(|| output_error(&sys.gait, &q, &qd).y.amax(), |g| g.y.amax()),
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
        SsEvent::Slip => p.force.friction_margin(sys.model.friction),
        SsEvent::Stall => p.q1_dot,
        SsEvent::Fall => p.hip_height - sys.settings.min_hip_height,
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

/// Applies the swing-foot impact and the relabelling to a pre-impact single-support state.
fn apply_swing_impact(model: &BipedModel, pre: &BipedState) -> Result<(BipedState, ImpactOutcome), BipedError> {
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

/// Single support from `state` (which must be in [`Phase::SingleSupport`]) up to the swing-foot
/// impact, which is applied together with the relabelling: the returned state is the first of the
/// next DS window. Integrates the pinned model with RK4 at `ss_step`; touchdown, stance lift-off,
/// slip, stall and fall are located to `event_tolerance`.
pub fn single_support(sys: &Biped, state: &BipedState, recorder: Option<&mut Trajectory>) -> Result<SsOutcome, BipedError> {
    single_support_with_push(sys, state, None, recorder)
}

/// An external push in single support: an impulse on the hip, applied when the phase reaches
/// `theta` (the stance foot is pinned, so the ground takes the reaction impulse).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Push {
    /// Phase at which the push happens.
    pub theta: f64,
    /// Impulse on the hip `(x, y)` [N s].
    pub impulse: Vector2<f64>,
}

/// The velocity jump of a push on the pinned model: `dq' = D_s^-1 J_hip^T P`.
fn push_velocity_change(model: &BipedModel, q: &Vector3<f64>, qd: &Vector3<f64>, impulse: &Vector2<f64>) -> Result<Vector3<f64>, BipedError> {
    let l = model.leg_length;
    let (s, c) = crate::dynamics::sin_cos(q[0]);
    // d hip / d q on the pinned manifold: only q1 moves the hip.
    let generalized = Vector3::new(l * (c * impulse[0] - s * impulse[1]), 0.0, 0.0);
    let mass = pinned_dynamics(model, q, qd).mass;
    Ok(mass.cholesky().ok_or(BipedError::Singular { what: "pinned mass matrix" })?.solve(&generalized))
}

/// [`single_support`] with an optional [`Push`] (applied once, located in time like every event).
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
    let model = &sys.model;
    let anchor = state.stance_anchor;
    sys.governor.validate()?;
    sys.control.validate()?;
    // The governor state restarts with each single support (see `governor::initial_reference`).
    let w0 = governor::initial_reference(&sys.governor, &sys.gait, &state.q(), &state.qd());
    let mut x = Vector8::from_column_slice(&[state.qe[0], state.qe[1], state.qe[2], state.qde[0], state.qde[1], state.qde[2], w0[0], w0[1]]);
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
        governor: if sys.governor.enabled { Some(GovernorSummary::new()) } else { None },
        min_friction_margin: f64::INFINITY,
        step_length: 0.0,
        hip_work: 0.0,
    };
    let start = state.time;
    let h = sys.settings.ss_step;
    let record = |rec: &mut Option<&mut Trajectory>, current: &BipedState, p: &SsProbe| {
        if let Some(r) = rec.as_deref_mut() {
            let governor = p.governor.map(|eval| GovernorSample { w: current.governor, eval });
            r.push(current, PhaseTag::SingleSupport, p.torque, Vector2::zeros(), ContactForces { stance: Some(p.force), swing: None }, governor);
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
    let max_steps = (sys.settings.max_step_duration / h).ceil() as u64;
    let mut armed = arms_touchdown(&probe, &sys.settings);
    for k in 0..max_steps {
        let slope = probe.derivative;
        let advance = |tau: f64| rk4_step_with_slope(&x, &slope, tau, |y| ss_rhs(sys, y).map(|r| r.0));
        let stepped = advance(h).and_then(|xe| Ok((xe, ss_probe(sys, &xe)?)));
        let (x_end, probe_end) = match stepped {
            Ok((xe, pe)) if xe.iter().all(|v| v.is_finite()) => (xe, pe),
            Ok(_) | Err(BipedError::Singular { .. }) => return Ok(ss_terminated(outcome, current, TerminationReason::Numerical, &mut recorder)),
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
            let tau = locate_event(h, g0, g_end, sys.settings.event_tolerance, |tau| {
                Ok(ss_guard(ev, &ss_probe(sys, &advance(tau)?)?, sys, push.as_ref()))
            })?;
            if fired.map_or(true, |(_, t)| tau < t) {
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
        armed |= arms_touchdown(&probe, &sys.settings);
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
                    Err(BipedError::Singular { .. }) => return Ok(ss_terminated(outcome, current, TerminationReason::Numerical, &mut recorder)),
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

fn ss_terminated(mut outcome: SsOutcome, state: BipedState, reason: TerminationReason, recorder: &mut Option<&mut Trajectory>) -> SsOutcome {
    if let Some(r) = recorder.as_deref_mut() {
        r.event(&state, EventKind::Termination(reason));
    }
    outcome.duration = state.time - outcome.state.time;
    outcome.state = state;
    outcome.termination = Some(reason);
    outcome
}

// ---------------------------------------------------------------------------------------------
// Whole steps

/// Figures of one DS window.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WindowSummary {
    /// Smallest friction margin over the feet in contact [N].
    pub min_friction_margin: f64,
    /// Largest `|lambda_T| / lambda_N` over the feet in contact.
    pub max_friction_ratio: f64,
    /// Smallest stance normal force [N].
    pub min_stance_normal: f64,
    /// Largest stance normal force at an interval end [N].
    pub max_stance_normal: f64,
    /// Largest thrust magnitude of any thruster [N].
    pub peak_thrust: f64,
    /// Integral of the summed thrust magnitudes over the window [N s].
    pub thrust_impulse: f64,
    /// The rear foot left the ground inside the window.
    pub rear_liftoff: bool,
    /// The rear foot came back down inside the window.
    pub rear_touchdown: bool,
}

/// Record of one gait step (window, then single support to the next impact).
#[derive(Clone, Debug)]
pub struct StepRecord {
    /// Gait-step count at the start of the window.
    pub index: u32,
    /// Time at the start of the window [s].
    pub start_time: f64,
    /// The window's figures.
    pub window: WindowSummary,
    /// The single-support phase (absent if the window terminated the rollout).
    pub single_support: Option<SsOutcome>,
}

/// Result of [`simulate`].
#[derive(Clone, Debug)]
pub struct SimulationResult {
    /// One record per gait step attempted.
    pub steps: Vec<StepRecord>,
    /// Last state.
    pub final_state: BipedState,
    /// Why the rollout ended early, if it did.
    pub termination: Option<TerminationReason>,
    /// Samples and events, if recording was asked for.
    pub trajectory: Option<Trajectory>,
}

impl SimulationResult {
    /// Completed gait steps.
    pub fn completed_steps(&self) -> usize {
        self.steps.iter().filter(|s| s.single_support.as_ref().is_some_and(|ss| ss.impact.is_some())).count()
    }
}

/// Runs the rest of the DS window under `law`, then single support to the next impact.
pub fn gait_step(
    sys: &Biped,
    state: &BipedState,
    law: &mut dyn ThrustLaw,
    mut recorder: Option<&mut Trajectory>,
) -> Result<(StepRecord, BipedState, Option<TerminationReason>), BipedError> {
    let mut current = state.clone();
    let mut window = WindowSummary {
        min_friction_margin: f64::INFINITY,
        max_friction_ratio: 0.0,
        min_stance_normal: f64::INFINITY,
        max_stance_normal: f64::NEG_INFINITY,
        ..Default::default()
    };
    let mut record = StepRecord { index: state.gait_steps, start_time: state.time, window: WindowSummary::default(), single_support: None };
    let mut thrust = vec![0.0; sys.model.thrusters.len()];
    while let Phase::Window { .. } = current.phase {
        law.window_thrust(sys, &current, &mut thrust)?;
        let out = ds_interval(sys, &current, &DsAction { thrust: &thrust, hip_torque: HipTorque::Builtin }, recorder.as_deref_mut())?;
        window.min_friction_margin = window.min_friction_margin.min(out.min_friction_margin);
        window.min_stance_normal = window.min_stance_normal.min(out.min_stance_normal);
        for f in [out.forces.stance, out.forces.swing].iter().flatten() {
            window.max_friction_ratio = window.max_friction_ratio.max(f.friction_ratio());
        }
        if let Some(f) = out.forces.stance {
            window.max_stance_normal = window.max_stance_normal.max(f.normal);
        }
        let magnitude: f64 = out.thrust.iter().map(|v| v.abs()).sum();
        window.peak_thrust = window.peak_thrust.max(out.thrust.iter().fold(0.0, |m, v| m.max(v.abs())));
        window.thrust_impulse += magnitude * (out.state.time - current.time);
        window.rear_liftoff |= out.events.rear_liftoff;
        window.rear_touchdown |= out.events.rear_touchdown;
        current = out.state;
        if let Some(reason) = out.termination {
            record.window = window;
            return Ok((record, current, Some(reason)));
        }
    }
    record.window = window;
    let ss = single_support(sys, &current, recorder)?;
    let termination = ss.termination;
    let next = ss.state.clone();
    record.single_support = Some(ss);
    Ok((record, next, termination))
}

/// Simulates up to `gait_steps` steps from `initial` (which may be inside a window or in single
/// support) under `law`; stops at the first termination.
pub fn simulate(
    sys: &Biped,
    initial: &BipedState,
    gait_steps: u32,
    law: &mut dyn ThrustLaw,
    record: bool,
) -> Result<SimulationResult, BipedError> {
    let mut trajectory = if record { Some(Trajectory::default()) } else { None };
    let mut state = initial.clone();
    let mut steps = Vec::with_capacity(gait_steps as usize);
    let mut termination = None;
    for _ in 0..gait_steps {
        let (rec, next, term) = gait_step(sys, &state, law, trajectory.as_mut())?;
        steps.push(rec);
        state = next;
        if term.is_some() {
            termination = term;
            break;
        }
    }
    Ok(SimulationResult { steps, final_state: state, termination, trajectory })
}
