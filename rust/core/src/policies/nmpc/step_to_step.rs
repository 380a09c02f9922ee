//! The step-to-step model of [`NmpcVariant::AcrossImpact`](super::NmpcVariant::AcrossImpact): the Poincaré map of the NMPC's
//! periodic orbit through single support, impact and the next window, linearised once at
//! construction, and the Riccati value of the window-end state (docs/MODEL.md §12, "Planning
//! across the impact").

use nalgebra::{DMatrix, DVector, SMatrix};

use crate::error::BipedError;
use crate::model::state::BipedState;
use crate::sim::single_support::single_support;
use crate::sim::system::Biped;

use super::params::NmpcParams;
use super::prediction::{displaced, evaluate_interval, interval_jacobians, reduced, Matrix6, Vector6};
use super::reference::Reference;

/// The window of the periodic orbit the window-only NMPC walked onto, which the step-to-step
/// model linearises about.
#[derive(Clone, Debug)]
pub(super) struct OrbitWindow {
    /// Each interval's start state and the normalised action applied in it, in order.
    pub intervals: Vec<(BipedState, Vec<f64>)>,
    /// State at the window's end (the start of its single support).
    pub end: BipedState,
    /// The walking NMPC's window-end phase-velocity offset `Delta` after the walk [rad/s].
    pub speed_offset: f64,
}

/// The step-to-step (Poincaré) map of the NMPC's periodic orbit, sampled at the window's end and
/// linearised once at construction, with the Riccati value of the window-end state that
/// [`NmpcVariant::AcrossImpact`](super::NmpcVariant::AcrossImpact) adds as a terminal cost. All states are reduced, `x = (q, q')`.
///
/// - `x_start' = x_start* + impact_map (x_end - x_end*)`: single support under the simulator's own
///   controller ([`single_support`]), the impact and the relabelling.
/// - `x_end' = x_end* + window_map (x_start - x_start*) + window_input (a - a*)`: the next DS
///   window, `a` its normalised actions stacked interval by interval.
/// - `V(x_end) = dx' value_hessian dx + 2 value_gradient' dx`, `dx = x_end - x_end*`: the optimal
///   cost of all later windows (their window-end invariance errors, weighted like the window's
///   terminal cost, plus `impact_input_weight |a - a*|^2`), up to a constant.
#[derive(Clone, Debug)]
pub struct StepToStepModel {
    /// Post-impact state at the start of the orbit's window.
    pub orbit_window_start: BipedState,
    /// State at the end of the orbit's window (the start of its single support).
    pub orbit_window_end: BipedState,
    /// Normalised actions the window-only NMPC applied in the orbit's window, one row per interval.
    pub orbit_actions: Vec<Vec<f64>>,
    /// `d x_start' / d x_end`: single support, impact and relabelling.
    pub impact_map: SMatrix<f64, 6, 6>,
    /// `d x_end / d x_start` over one window with the orbit's actions.
    pub window_map: SMatrix<f64, 6, 6>,
    /// `d x_end / d a` over one window (6 rows, one column per action entry and interval).
    pub window_input: DMatrix<f64>,
    /// Hessian of the value of the window-end state.
    pub value_hessian: SMatrix<f64, 6, 6>,
    /// Gradient (half) of the value of the window-end state at the orbit.
    pub value_gradient: nalgebra::SVector<f64, 6>,
    /// Hessian of the stage cost `|e* + E dx|^2_W` of a window-end state, `E' W E`.
    pub stage_hessian: SMatrix<f64, 6, 6>,
    /// Gradient (half) of the stage cost at the orbit, `E' W e*`.
    pub stage_gradient: nalgebra::SVector<f64, 6>,
    /// Weight on the input corrections in the recursion (`NmpcParams::impact_input_weight`).
    pub input_weight: f64,
    /// Riccati iterations until the value converged.
    pub riccati_iterations: usize,
}

/// Most Riccati iterations of [`StepToStepModel::build`] (window-to-window steps of the value).
const RICCATI_MAX_ITERATIONS: usize = 2000;

impl StepToStepModel {
    /// Linearises about `orbit`, the last window of the window-only NMPC's walk from the nominal
    /// start (`Nmpc::new` walks it).
    pub(super) fn build(sys: &Biped, params: &NmpcParams, orbit: OrbitWindow) -> Result<Self, BipedError> {
        let OrbitWindow { intervals: window, end: orbit_window_end, speed_offset } = orbit;
        let orbit_window_start = window[0].0.clone();
        let (window_map, window_input) = linearise_window(sys, params, &window)?;
        let impact_map = linearise_impact(sys, params, &orbit_window_end)?;
        let (stage_hessian, stage_gradient) = later_window_cost(sys, params, &orbit_window_end, speed_offset);
        let (value_hessian, value_gradient, riccati_iterations) =
            riccati_value(&(window_map * impact_map), &window_input, &stage_hessian, &stage_gradient, params.impact_input_weight)?;
        Ok(Self {
            orbit_window_start,
            orbit_window_end,
            orbit_actions: window.into_iter().map(|(_, a)| a).collect(),
            impact_map,
            window_map,
            window_input,
            value_hessian,
            value_gradient,
            stage_hessian,
            stage_gradient,
            input_weight: params.impact_input_weight,
            riccati_iterations,
        })
    }

    /// Linear prediction of the next window's post-impact state `(q, q')` from the window-end state.
    pub fn predict_window_start(&self, window_end: &BipedState) -> nalgebra::SVector<f64, 6> {
        reduced(&self.orbit_window_start) + self.impact_map * (reduced(window_end) - reduced(&self.orbit_window_end))
    }

    /// Linear prediction of the window-end state `(q, q')` from the window's start under `actions`
    /// (normalised, one row per interval of the whole window); `None` if `actions` has the wrong shape.
    pub fn predict_window_end(&self, window_start: &BipedState, actions: &[Vec<f64>]) -> Option<nalgebra::SVector<f64, 6>> {
        let da: Vec<f64> = actions.iter().zip(&self.orbit_actions).flat_map(|(a, o)| a.iter().zip(o).map(|(a, o)| a - o)).collect();
        if actions.len() != self.orbit_actions.len() || da.len() != self.window_input.ncols() {
            return None;
        }
        let input = &self.window_input * DVector::from_vec(da);
        let dx = reduced(window_start) - reduced(&self.orbit_window_start);
        Some(reduced(&self.orbit_window_end) + self.window_map * dx + Vector6::from_iterator(input.iter().cloned()))
    }

    /// The event-based step-to-step LQR (the Poincaré-map LQR of HZD gaits, Westervelt/Grizzle
    /// style), kept for comparison: the whole window's normalised actions, decided once from its
    /// post-impact state, `a = a* + da` with `da` minimising the linear window's end cost plus the
    /// value over an unconstrained window, clipped to `[-1, 1]`.
    pub fn lqr_window_actions(&self, window_start: &BipedState) -> Result<Vec<Vec<f64>>, BipedError> {
        let b = &self.window_input;
        let hess = DMatrix::from_iterator(6, 6, (self.stage_hessian + self.value_hessian).iter().cloned());
        let free = self.window_map * (reduced(window_start) - reduced(&self.orbit_window_start));
        let lin = (self.stage_hessian + self.value_hessian) * free + self.stage_gradient + self.value_gradient;
        let m = b.transpose() * &hess * b + DMatrix::<f64>::identity(b.ncols(), b.ncols()) * self.input_weight;
        let chol = m.cholesky().ok_or(BipedError::Singular { what: "step-to-step LQR input matrix" })?;
        let da = -chol.solve(&(b.transpose() * DVector::from_iterator(6, lin.iter().cloned())));
        let per = da.len() / self.orbit_actions.len().max(1);
        Ok(self
            .orbit_actions
            .iter()
            .enumerate()
            .map(|(j, a)| a.iter().enumerate().map(|(c, v)| (v + da[j * per + c]).clamp(-1.0, 1.0)).collect())
            .collect())
    }

    /// The value (cost of all later windows, up to a constant) of a window-end state `(q, q')`.
    pub fn value(&self, window_end: &nalgebra::SVector<f64, 6>) -> f64 {
        let dx = window_end - reduced(&self.orbit_window_end);
        (dx.transpose() * self.value_hessian * dx)[0] + 2.0 * self.value_gradient.dot(&dx)
    }
}

/// Why the across-impact NMPC cannot be built: the window-only one does not walk to an orbit.
pub(super) fn not_walking(why: &str) -> BipedError {
    BipedError::InvalidParameter {
        name: "variant",
        reason: format!("the window-only NMPC must walk from the nominal start to find the periodic orbit: {why}"),
    }
}

/// The window's maps about the orbit: `A_w = A_{W-1} ... A_0` and block `j` of
/// `B_w = A_{W-1} ... A_{j+1} B_j`.
fn linearise_window(sys: &Biped, params: &NmpcParams, window: &[(BipedState, Vec<f64>)]) -> Result<(Matrix6, DMatrix<f64>), BipedError> {
    let m = params.mode.dim(sys.model());
    let mut window_map = Matrix6::identity();
    let mut window_input = DMatrix::<f64>::zeros(6, window.len() * m);
    for (j, (state, action)) in window.iter().enumerate() {
        let values = evaluate_interval(params, sys, state, action)?.ok_or_else(|| not_walking("the orbit's window does not evaluate"))?;
        let jac =
            interval_jacobians(params, sys, state, action, &values)?.ok_or_else(|| not_walking("a perturbed orbit interval terminated"))?;
        let a = DMatrix::from_iterator(6, 6, jac.a.iter().cloned());
        let earlier = &a * &window_input;
        window_input = earlier;
        window_input.columns_mut(j * m, m).copy_from(&jac.b);
        window_map = jac.a * window_map;
    }
    Ok((window_map, window_input))
}

/// Single support, impact and relabelling about the orbit's window end, by central differences.
fn linearise_impact(sys: &Biped, params: &NmpcParams, orbit_window_end: &BipedState) -> Result<Matrix6, BipedError> {
    let mut impact_map = Matrix6::zeros();
    let h = params.fd_step * 10.0;
    for i in 0..6 {
        let mut dx = Vector6::zeros();
        dx[i] = h;
        let mut ends = [Vector6::zeros(); 2];
        for (end, sign) in ends.iter_mut().zip([1.0, -1.0]) {
            let ss = single_support(sys, &displaced(sys, orbit_window_end, &(sign * dx)), None)?;
            if ss.termination.is_some() || ss.impact.is_none() {
                return Err(not_walking("a perturbed single support terminated"));
            }
            *end = reduced(&ss.state);
        }
        impact_map.set_column(i, &((ends[0] - ends[1]) / (2.0 * h)));
    }
    Ok(impact_map)
}

/// Stage cost of a later window, `|e* + E dx|^2_W` at its end with `W` the window's terminal
/// weight (`speed_offset` [rad/s] the walk's, taken out again): its Hessian `E' W E` and half gradient `E' W e*`.
fn later_window_cost(sys: &Biped, params: &NmpcParams, orbit_window_end: &BipedState, speed_offset: f64) -> (Matrix6, Vector6) {
    let x_end = reduced(orbit_window_end);
    let (e_orbit, e_jac) = Reference { window_start: x_end, speed_offset }.error(sys, &x_end, 1.0);
    let e_orbit = e_orbit + Vector6::new(0.0, 0.0, 0.0, speed_offset, 0.0, 0.0); // the metric: no offset
    let (wy, wp, wr) = (params.weight_output, params.weight_phase_velocity, params.weight_output_rate);
    let w = Matrix6::from_diagonal(&(params.terminal_factor * Vector6::new(0.0, wy, wy, wp, wr, wr)));
    (e_jac.transpose() * w * e_jac, e_jac.transpose() * w * e_orbit)
}

/// The value of the window-end state, window end to window end `dx' = A dx + B da`: the backward
/// recursion of the affine LQR from `V = 0` until the value is stationary (the orbit is stable, so
/// the gradient converges too). Its Hessian, half gradient and the iterations taken.
fn riccati_value(
    a: &Matrix6,
    b: &DMatrix<f64>,
    stage_hessian: &Matrix6,
    stage_gradient: &Vector6,
    input_weight: f64,
) -> Result<(Matrix6, Vector6, usize), BipedError> {
    let a_dyn = DMatrix::from_iterator(6, 6, a.iter().cloned());
    let nu = b.ncols();
    let rho = DMatrix::<f64>::identity(nu, nu) * input_weight;
    let (mut hess, mut grad) = (DMatrix::<f64>::zeros(6, 6), DVector::<f64>::zeros(6));
    let q_stage = DMatrix::from_iterator(6, 6, stage_hessian.iter().cloned());
    let q_linear = DVector::from_iterator(6, stage_gradient.iter().cloned());
    let mut iterations = 0;
    while iterations < RICCATI_MAX_ITERATIONS {
        iterations += 1;
        let s_next = &q_stage + &hess;
        let s_lin = &q_linear + &grad;
        let sb = &s_next * b;
        let chol = (b.transpose() * &sb + &rho).cholesky().ok_or(BipedError::Singular { what: "step-to-step Riccati input matrix" })?;
        // P = A'(S - S B M^-1 B' S) A,  p = A'(I - S B M^-1 B') s.
        let sb_t = sb.transpose();
        let reduced_s = &s_next - &sb * chol.solve(&sb_t);
        let new_hess = a_dyn.transpose() * &reduced_s * &a_dyn;
        let new_grad = a_dyn.transpose() * (&s_lin - &sb * chol.solve(&(b.transpose() * &s_lin)));
        let change = (&new_hess - &hess).amax().max((&new_grad - &grad).amax());
        let scale = 1.0 + new_hess.amax().max(new_grad.amax());
        hess = 0.5 * (&new_hess + new_hess.transpose());
        grad = new_grad;
        if !change.is_finite() {
            break;
        }
        if change <= 1e-10 * scale {
            return Ok((Matrix6::from_iterator(hess.iter().cloned()), Vector6::from_iterator(grad.iter().cloned()), iterations));
        }
    }
    Err(not_walking("the step-to-step Riccati recursion did not converge"))
}
