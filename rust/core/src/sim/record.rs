//! What a rollout reports besides its states: why it ended, and the recorded samples and events
//! (for plots and the env's `trajectory()`).

use nalgebra::Vector2;

use crate::control::erg::GovernorSample;
use crate::control::invariance::InvarianceError;
use crate::model::state::{BipedState, Vector5};
use crate::physics::contact::ContactForces;
use crate::physics::impact::ImpactOutcome;

/// Why a rollout ended early.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TerminationReason {
    /// The hip dropped below `min_hip_height`.
    Fall,
    /// The stance foot's normal force reached zero, or the stance foot separates through the
    /// impact of the rear foot coming down in the window.
    StanceLiftoff,
    /// A foot in contact left the friction cone, or a foot slides through an impact (the model has
    /// no sliding contact to continue with; docs/MODEL.md §5).
    Slip,
    /// The phase stopped advancing (`q1' <= 0`) or the step took too long.
    Stalled,
    /// The state left the model's domain: singular dynamics or non-finite numbers (an impact with
    /// no admissible contact mode would also end here; with the stance foot at rest the impact
    /// problem always has one, docs/MODEL.md §5).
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
    /// Time \[s\].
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
    /// Net thrust force \[N\].
    pub thrust_force: Vector2<f64>,
    /// Each thruster's thrust \[N\], held over the integration step; empty while the thrusters are
    /// off (single support of the window-only env).
    pub thrusts: Vec<f64>,
    /// Ground forces \[N\].
    pub forces: ContactForces,
    /// x of the stance foot \[m\].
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
    /// The DS window ended, at this invariance error of the state (`Biped::invariance_error`:
    /// what the env's `info["invariance_error"]` squares).
    WindowEnd(InvarianceError),
    /// The rollout ended.
    Termination(TerminationReason),
}

/// One recorded event.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// Time \[s\].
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

/// What acts on the robot at one recorded sample (the [`Sample`] fields besides the state).
#[derive(Clone, Copy, Debug)]
pub(crate) struct SampleLoads<'a> {
    /// Applied hip torques [N m].
    pub torque: Vector2<f64>,
    /// Net thrust force [N].
    pub thrust_force: Vector2<f64>,
    /// Each thruster's thrust [N]; empty while the thrusters are off.
    pub thrusts: &'a [f64],
    /// Ground forces [N].
    pub forces: ContactForces,
    /// The governor's reference and figures (single support with the governor on only).
    pub governor: Option<GovernorSample>,
}

impl Trajectory {
    /// Records a sample of `state` in `phase` under `loads`.
    pub(crate) fn push(&mut self, state: &BipedState, phase: PhaseTag, loads: &SampleLoads) {
        let SampleLoads { torque, thrust_force, thrusts, forces, governor } = *loads;
        self.samples.push(Sample {
            time: state.time,
            phase,
            gait_step: state.gait_steps,
            qe: state.qe,
            qde: state.qde,
            torque,
            thrust_force,
            thrusts: thrusts.to_vec(),
            forces,
            stance_anchor: state.stance_anchor,
            governor,
        });
    }
    pub(crate) fn event(&mut self, state: &BipedState, kind: EventKind) {
        self.events.push(Event { time: state.time, gait_step: state.gait_steps, kind });
    }
}
