//! What a single-support phase reports: the whole phase ([`SsOutcome`], with its governor
//! figures [`GovernorSummary`]) and one piece of it ([`SsIntervalFigures`]).

use nalgebra::Vector2;

use crate::control::erg::{self, GovernorEval};
use crate::model::state::BipedState;
use crate::physics::contact::GroundForce;
use crate::physics::impact::ImpactOutcome;
use crate::sim::record::TerminationReason;
use crate::sim::system::Biped;

/// Result of [`super::single_support`].
#[derive(Clone, Debug)]
pub struct SsOutcome {
    /// Post-impact, relabelled state at the start of the next window (or the state at termination).
    pub state: BipedState,
    /// The swing-foot impact that ended the phase.
    pub impact: Option<ImpactOutcome>,
    /// Set when the phase ended the rollout.
    pub termination: Option<TerminationReason>,
    /// Duration of the phase \[s\].
    pub duration: f64,
    /// Largest applied hip torque magnitude [N m].
    pub peak_torque: f64,
    /// Largest unsaturated (commanded) hip torque magnitude [N m].
    pub peak_commanded_torque: f64,
    /// Largest output error `max |q_a - h_d(theta)|` over the phase \[rad\].
    pub peak_output_error: f64,
    /// Governor figures of the phase (absent when the governor is off).
    pub governor: Option<GovernorSummary>,
    /// Smallest stance friction margin \[N\].
    pub min_friction_margin: f64,
    /// Step length, landing foot minus stance foot \[m\].
    pub step_length: f64,
    /// Mechanical work of the hip motors over the phase, `integral |u2 q2'| + |u3 q3'| dt` \[J\]
    /// (trapezoidal over the integration steps).
    pub hip_work: f64,
}

impl SsOutcome {
    /// The figures of a phase starting at `state`, before its first step.
    pub(super) fn starting(sys: &Biped, state: BipedState) -> Self {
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
    pub(super) fn new() -> Self {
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
    pub(super) fn add(&mut self, w: &Vector2<f64>, ev: &GovernorEval) {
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

/// The figures of one [`super::SsRun::advance`] call.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SsIntervalFigures {
    /// Smallest stance friction margin `mu N - |T|` at the steps' ends \[N\] (`+inf` before any step).
    pub min_friction_margin: f64,
    /// Smallest stance normal force at the steps' ends \[N\] (`+inf` before any step).
    pub min_stance_normal: f64,
    /// Stance ground force at the last point reached.
    pub stance_force: GroundForce,
    /// Mechanical work of the hip motors \[J\].
    pub hip_work: f64,
    /// Simulated time advanced \[s\].
    pub duration: f64,
}

impl SsIntervalFigures {
    pub(super) fn new(force: GroundForce) -> Self {
        Self { min_friction_margin: f64::INFINITY, min_stance_normal: f64::INFINITY, stance_force: force, hip_work: 0.0, duration: 0.0 }
    }
}
