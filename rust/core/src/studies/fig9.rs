//! The paper's Fig. 9 scenarios: the ERG against the plain controller under the torque-limit
//! presets, from seeded perturbed starts.

use crate::control::erg::{GovernorParams, TorqueLimitPreset};
use crate::control::hzd::ControlParams;
use crate::error::BipedError;
use crate::model::state::BipedState;
use crate::model::BipedModel;
use crate::sim::hybrid::{simulate, ThrustLaw};
use crate::sim::record::TerminationReason;
use crate::sim::start::{perturb_start, seeded_rng, Perturbation};
use crate::sim::system::Biped;

/// The Fig. 9 scenarios' perturbed start (first state of a DS window): the nominal start with
/// uniform offsets of the pinned joint velocities, `q1'` in `[-0.15, 0.15] scale`, `q2'` and `q3'`
/// in `[-scale, scale]` [rad/s], drawn from `seeded_rng(seed)`; the stance foot stays put and the
/// governor reference follows the perturbed velocities. `sim::start::perturb_start` with
/// [`Perturbation::UnprojectedOffsets`]`(scale)`. docs/MODEL.md §12 and §13 measure these starts;
/// at scale 0.5 some of them (seeds 2, 5 and 16 of 0-23) are outside the friction cone under the
/// built-in window law and slip at t = 0.
pub fn scenario_start(sys: &Biped, seed: u64, scale: f64) -> Result<BipedState, BipedError> {
    perturb_start(sys, &mut seeded_rng(seed), Perturbation::UnprojectedOffsets(scale))
}

/// Figures of one scenario run.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioFigures {
    /// Single-support hip-torque limit `u_max` of the run [N m] (`Biped::single_support_torque_limit`).
    pub torque_limit: f64,
    /// Largest commanded (pre-saturation) single-support torque `max |u|` [N m].
    pub peak_commanded_torque: f64,
    /// Largest applied single-support torque [N m].
    pub peak_torque: f64,
    /// Largest single-support output error `max |q_a - h_d(theta)|` \[rad\].
    pub peak_output_error: f64,
    /// Largest `V - Gamma` over the governed phases [rad^2/s^2] (`-inf` with the governor off).
    pub max_lyapunov_excess: f64,
    /// Largest `|w - d h_d / dt|` over the governed phases [rad/s] (0 with the governor off).
    pub max_reference_gap: f64,
    /// Fraction of the governed phases' integration steps with `V <= Gamma` (NaN with the governor off).
    pub feasible_fraction: f64,
    /// Completed gait steps.
    pub completed_steps: usize,
    /// Why the run ended early, if it did.
    pub termination: Option<TerminationReason>,
}

impl ScenarioFigures {
    /// The run completed every requested step.
    pub fn survived(&self, steps: u32) -> bool {
        self.termination.is_none() && self.completed_steps == steps as usize
    }
}

/// Runs `steps` gait steps of `sys` from `start` under `law` and collects the figures.
pub fn run_scenario(sys: &Biped, start: &BipedState, steps: u32, law: &mut dyn ThrustLaw) -> Result<ScenarioFigures, BipedError> {
    let result = simulate(sys, start, steps, law, false)?;
    let mut figures = ScenarioFigures {
        torque_limit: sys.single_support_torque_limit(),
        peak_commanded_torque: 0.0,
        peak_torque: 0.0,
        peak_output_error: 0.0,
        max_lyapunov_excess: f64::NEG_INFINITY,
        max_reference_gap: 0.0,
        feasible_fraction: f64::NAN,
        completed_steps: result.completed_steps(),
        termination: result.termination,
    };
    let (mut feasible, mut samples) = (0u64, 0u64);
    for ss in result.steps.iter().filter_map(|s| s.single_support.as_ref()) {
        figures.peak_commanded_torque = figures.peak_commanded_torque.max(ss.peak_commanded_torque);
        figures.peak_torque = figures.peak_torque.max(ss.peak_torque);
        figures.peak_output_error = figures.peak_output_error.max(ss.peak_output_error);
        if let Some(g) = &ss.governor {
            figures.max_lyapunov_excess = figures.max_lyapunov_excess.max(g.max_lyapunov_excess);
            figures.max_reference_gap = figures.max_reference_gap.max(g.max_reference_gap);
            feasible += g.feasible_samples;
            samples += g.samples;
        }
    }
    if samples > 0 {
        figures.feasible_fraction = feasible as f64 / samples as f64;
    }
    Ok(figures)
}

/// The system `base` with the preset as its single-support torque limit
/// (`ControlParams::single_support_torque_limit`) and the governor on or off; the actuator limit
/// `BipedModel::torque_limit`, which holds the DS window, is `base`'s (the paper's reading of
/// Fig. 9: the presets limit the SS phase).
pub fn preset_system(base: &Biped, preset: TorqueLimitPreset, governed: bool) -> Biped {
    let control = ControlParams { single_support_torque_limit: preset.torque_limit(), ..*base.control() };
    let governor = GovernorParams { enabled: governed, ..*base.governor() };
    base.clone().with_control(control).and_then(|sys| sys.with_governor(governor)).expect("a preset keeps the system valid")
}

/// [`preset_system`] with the preset as the actuator limit too (`BipedModel::torque_limit`), so
/// that it holds the DS window as well: the built-in window controller saturates at it and
/// full-mode torques decode to `± u_max`. The earlier reading of the presets, kept because its
/// measurements are findings of their own (docs/MODEL.md §12, "Both phases limited").
pub fn preset_system_both_phases(base: &Biped, preset: TorqueLimitPreset, governed: bool) -> Biped {
    let sys = preset_system(base, preset, governed);
    let model = BipedModel { torque_limit: preset.torque_limit(), ..sys.model().clone() };
    sys.with_model(model).expect("a preset keeps the system valid")
}
