//! Whole gait steps: the rest of the DS window under a [`ThrustLaw`], then single support to the
//! next impact; and multi-step rollouts.

use crate::error::BipedError;
use crate::model::state::{BipedState, Phase};
use crate::sim::record::{TerminationReason, Trajectory};
use crate::sim::single_support::{single_support, SsOutcome};
use crate::sim::system::Biped;
use crate::sim::window::{ds_interval, DsAction, HipTorque};

/// Chooses the thrust of each thruster \[N\] for the coming DS control interval.
pub trait ThrustLaw {
    /// Writes one thrust per thruster into `out` (saturated later by the simulator).
    fn window_thrust(&mut self, sys: &Biped, state: &BipedState, out: &mut [f64]) -> Result<(), BipedError>;
}

// ---------------------------------------------------------------------------------------------
// Whole steps

/// Figures of one DS window.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WindowSummary {
    /// Smallest friction margin over the feet in contact \[N\].
    pub min_friction_margin: f64,
    /// Largest `|lambda_T| / lambda_N` over the feet in contact.
    pub max_friction_ratio: f64,
    /// Smallest stance normal force \[N\].
    pub min_stance_normal: f64,
    /// Largest stance normal force at an interval end \[N\].
    pub max_stance_normal: f64,
    /// Largest thrust magnitude of any thruster \[N\].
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
    /// Time at the start of the window \[s\].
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
    let mut thrust = vec![0.0; sys.model().thrusters.len()];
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
