//! The NMPC's cost, condensed into the step `z` of the plan's normalised actions as the
//! half-scaled QP cost `z' P z / 2 + q' z`: tracking of the reference, the across-impact value of
//! the window-end state, input increments and effort, and the spread of the thrusters' levels.

use nalgebra::{DMatrix, DVector};

use super::condensing::Linearisation;
use super::prediction::{reduced, Vector6};
use super::reference::Reference;
use super::step_to_step::StepToStepModel;

/// The half-scaled QP cost `z' P z / 2 + q' z`.
#[derive(Clone, Debug)]
pub(super) struct QuadraticCost {
    /// `P`, `nz x nz`.
    pub p: DMatrix<f64>,
    /// `q`, `nz`.
    pub q: DVector<f64>,
}

impl QuadraticCost {
    /// Tracking cost `sum_j (e(x_j) - r_j)' Q_j (e(x_j) - r_j)` of the predicted states, linearised
    /// in the step `z`.
    pub fn tracking(lin: &Linearisation, reference: &Reference) -> Self {
        let params = lin.params;
        let total = lin.sys.settings().window_intervals as usize;
        let nz = lin.phi[0].ncols();
        let mut p = DMatrix::<f64>::zeros(nz, nz);
        let mut q = DVector::<f64>::zeros(nz);
        let (wy, wp, wr) = (params.weight_output, params.weight_phase_velocity, params.weight_output_rate);
        let weights = Vector6::new(0.0, wy, wy, wp, wr, wr);
        for (j, value) in lin.rollout.values.iter().enumerate() {
            let absolute = lin.first_interval + j + 1; // interval index reached after step j
            let fraction = absolute as f64 / total as f64;
            let factor = if absolute == total { params.terminal_factor } else { params.path_factor };
            let (err, de) = reference.error(lin.sys, &value.x_next, fraction);
            let dez = DMatrix::from_iterator(6, 6, de.iter().cloned()) * &lin.phi[j + 1];
            let w = DMatrix::from_diagonal(&DVector::from_iterator(6, weights.iter().map(|w| factor * w)));
            let wdez = &w * &dez;
            p += dez.transpose() * &wdez;
            q += wdez.transpose() * DVector::from_iterator(6, err.iter().cloned());
        }
        Self { p, q }
    }

    /// Across the impact ([`NmpcVariant::AcrossImpact`](super::NmpcVariant::AcrossImpact), horizon
    /// to the window's end): the step-to-step value of the predicted window-end state, `V(x_end)`
    /// with `x_end = x_bar + Phi_n z`.
    pub fn add_across_impact(&mut self, lin: &Linearisation, model: &StepToStepModel) {
        let n = lin.intervals();
        let d0 = lin.rollout.values[n - 1].x_next - reduced(&model.orbit_window_end);
        let hess = DMatrix::from_iterator(6, 6, model.value_hessian.iter().cloned());
        let lin_term = DVector::from_iterator(6, (model.value_hessian * d0 + model.value_gradient).iter().cloned());
        let ph = &lin.phi[n];
        self.p += ph.transpose() * (&hess * ph);
        self.q += ph.transpose() * lin_term;
    }

    /// Increment and effort cost `sum_j wi |a_j - a_{j-1}|^2 + we |a_j|^2` of the planned actions
    /// with `a = a_bar + z`, `a_{-1}` the applied action (fixed).
    pub fn add_inputs(&mut self, lin: &Linearisation) {
        let (n, m) = (lin.intervals(), lin.width);
        let (p, q, plan) = (&mut self.p, &mut self.q, lin.plan);
        let (wi, we) = (lin.params.weight_increment, lin.params.weight_effort);
        for j in 0..n {
            let previous: &[f64] = if j == 0 { lin.applied } else { &plan[j - 1] };
            for (c, (&a_bar, &prev_bar)) in plan[j].iter().zip(previous).enumerate().take(m) {
                let i = j * m + c;
                // (a_j - a_{j-1})^2 with a = a_bar + z; a_{-1} is the applied action (fixed).
                p[(i, i)] += wi + we;
                q[i] += wi * (a_bar - prev_bar) + we * a_bar;
                if j > 0 {
                    let ip = (j - 1) * m + c;
                    p[(ip, ip)] += wi;
                    p[(i, ip)] -= wi;
                    p[(ip, i)] -= wi;
                    q[ip] -= wi * (a_bar - prev_bar);
                }
            }
        }
    }

    /// Adds `weight_thrust_spread * sum_i (l_i - mean(l))^2` per interval, with `l_i = F_i / F_max,i`
    /// the level of thruster `i`, affine in its normalised entry: `l_i = c_i + g_i a_i`. With
    /// `C = I - 1 1' / k` (k thrusters; `C^2 = C`) the term is `w (c + G a)' C (c + G a)`. Nothing
    /// to add for one thruster (`C = 0`).
    pub fn add_thrust_spread(&mut self, lin: &Linearisation) {
        let (intervals, width) = (lin.intervals(), lin.width);
        let (p, q) = (&mut self.p, &mut self.q);
        let thrusters = &lin.sys.model().thrusters;
        let k = thrusters.len();
        let w = lin.params.weight_thrust_spread;
        if k < 2 || w == 0.0 {
            return;
        }
        // Level of thruster i at the normalised entry a: (lo + (a + 1) (hi - lo) / 2) / max.
        let (offset, gain): (Vec<f64>, Vec<f64>) = thrusters
            .iter()
            .map(|t| {
                let (lo, hi) = (t.min_thrust(), t.max_thrust);
                if hi > 0.0 {
                    (0.5 * (lo + hi) / hi, 0.5 * (hi - lo) / hi)
                } else {
                    (0.0, 0.0)
                }
            })
            .collect();
        let spread = |i: usize, c: usize| if i == c { 1.0 } else { 0.0 } - 1.0 / k as f64;
        for j in 0..intervals {
            let level: Vec<f64> = (0..k).map(|i| offset[i] + gain[i] * lin.plan[j][i]).collect();
            for i in 0..k {
                let deviation: f64 = (0..k).map(|c| spread(i, c) * level[c]).sum();
                q[j * width + i] += w * gain[i] * deviation;
                for c in 0..k {
                    p[(j * width + i, j * width + c)] += w * gain[i] * spread(i, c) * gain[c];
                }
            }
        }
    }
}
