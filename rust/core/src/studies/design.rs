//! Gait design check: builds a gait from a [`GaitDesign`] and measures what the issue asks of a
//! shipped gait (walks under the default thrust law inside the friction cone, fails without
//! thrust), so a user can design another gait and see its figures.

use crate::control::hzd::ControlParams;
use crate::error::BipedError;
use crate::model::gait::{Gait, GaitDesign};
use crate::model::params::BipedModel;
use crate::policies::baseline::{VelocityRecoveryThrust, ZeroThrust};
use crate::sim::hybrid::{simulate, SimulationResult};
use crate::sim::system::{Biped, SimSettings};

/// Figures of a gait walked under [`VelocityRecoveryThrust`] from its nominal start.
#[derive(Clone, Debug, PartialEq)]
pub struct DesignReport {
    /// Steps asked for.
    pub steps_requested: u32,
    /// Gait steps completed under the default thrust law.
    pub steps_walked: usize,
    /// Why the walk stopped early, if it did.
    pub termination: Option<&'static str>,
    /// Gait steps completed with the thrusters off.
    pub zero_thrust_steps: usize,
    /// Mean step length \[m\].
    pub step_length: f64,
    /// Mean step period, window plus single support \[s\].
    pub step_period: f64,
    /// Mean forward speed [m/s].
    pub speed: f64,
    /// Largest thrust of any window \[N\].
    pub peak_thrust: f64,
    /// Mean thrust impulse per window [N s].
    pub thrust_impulse: f64,
    /// Largest stance normal force in a window \[N\].
    pub peak_normal_force: f64,
    /// Smallest stance normal force in a window \[N\].
    pub min_normal_force: f64,
    /// Largest `|lambda_T| / lambda_N` in a window.
    pub peak_friction_ratio: f64,
    /// Smallest friction margin in single support \[N\].
    pub min_ss_friction_margin: f64,
    /// Largest single-support hip torque [N m].
    pub peak_ss_torque: f64,
    /// Every window satisfied the friction cone and `lambda_N > 0`.
    pub windows_feasible: bool,
}

/// Builds the system for `gait` with the other parts given.
pub fn system_for(model: &BipedModel, gait: Gait, control: ControlParams, settings: &SimSettings) -> Result<Biped, BipedError> {
    Biped::new(model.clone(), gait, control, settings.clone())
}

/// Walks `design` for `steps` steps and reports its figures.
pub fn evaluate_design(
    model: &BipedModel,
    design: &GaitDesign,
    control: ControlParams,
    settings: &SimSettings,
    steps: u32,
) -> Result<(Gait, DesignReport), BipedError> {
    let gait = design.design()?;
    let sys = system_for(model, gait.clone(), control, settings)?;
    if !sys.orbit().reaches_impact() {
        return Err(BipedError::InvalidParameter {
            name: "nominal_stance_velocity",
            reason: "the zero dynamics stop before the end of the step: raise the speed or lean less".into(),
        });
    }
    let start = sys.nominal_start();
    let walked = simulate(&sys, &start, steps, &mut VelocityRecoveryThrust::default(), false)?;
    let zero = simulate(&sys, &start, steps.min(20), &mut ZeroThrust, false)?;
    Ok((gait, report(&sys, steps, &walked, zero.completed_steps())))
}

fn report(sys: &Biped, steps: u32, walked: &SimulationResult, zero_thrust_steps: usize) -> DesignReport {
    let complete: Vec<_> = walked.steps.iter().filter(|s| s.single_support.as_ref().is_some_and(|ss| ss.impact.is_some())).collect();
    let n = complete.len().max(1) as f64;
    let mut r = DesignReport {
        steps_requested: steps,
        steps_walked: complete.len(),
        termination: walked.termination.map(|t| t.as_str()),
        zero_thrust_steps,
        step_length: 0.0,
        step_period: 0.0,
        speed: 0.0,
        peak_thrust: 0.0,
        thrust_impulse: 0.0,
        peak_normal_force: 0.0,
        min_normal_force: f64::INFINITY,
        peak_friction_ratio: 0.0,
        min_ss_friction_margin: f64::INFINITY,
        peak_ss_torque: 0.0,
        windows_feasible: true,
    };
    for s in &complete {
        let ss = s.single_support.as_ref().expect("complete steps have single support");
        let w = &s.window;
        r.step_length += ss.step_length / n;
        r.step_period += (sys.settings().window_duration() + ss.duration) / n;
        r.peak_thrust = r.peak_thrust.max(w.peak_thrust);
        r.thrust_impulse += w.thrust_impulse / n;
        r.peak_normal_force = r.peak_normal_force.max(w.max_stance_normal);
        r.min_normal_force = r.min_normal_force.min(w.min_stance_normal);
        r.peak_friction_ratio = r.peak_friction_ratio.max(w.max_friction_ratio);
        r.min_ss_friction_margin = r.min_ss_friction_margin.min(ss.min_friction_margin);
        r.peak_ss_torque = r.peak_ss_torque.max(ss.peak_torque);
        r.windows_feasible &= w.min_friction_margin >= 0.0 && w.min_stance_normal > 0.0;
    }
    r.speed = if r.step_period > 0.0 { r.step_length / r.step_period } else { 0.0 };
    r
}
