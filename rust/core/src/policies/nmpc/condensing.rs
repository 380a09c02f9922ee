//! Condensing: the rolled-out plan's prediction `dx_j = Phi_j z` in the step `z` of its
//! normalised actions, interval by interval, and the point the QP is condensed about.

use nalgebra::DMatrix;

use crate::sim::system::Biped;

use super::params::NmpcParams;
use super::prediction::{IntervalJacobians, Rollout};

/// What one decision's QP is condensed about: the plan, the rollout along it and its prediction.
pub(super) struct Linearisation<'a> {
    /// The system.
    pub sys: &'a Biped,
    /// The NMPC's parameters.
    pub params: &'a NmpcParams,
    /// Interval of the window the plan's head acts in (0 at the window's start).
    pub first_interval: usize,
    /// The plan: normalised actions, one row per interval, at least as many rows as rolled out.
    pub plan: &'a [Vec<f64>],
    /// The last applied normalised action, fixed (the first increment is taken from it).
    pub applied: &'a [f64],
    /// Values and Jacobians of the rolled-out intervals.
    pub rollout: &'a Rollout,
    /// Action entries per interval.
    pub width: usize,
    /// `Phi_j` for `j = 0..=n` (`n` rolled-out intervals; `Phi_0 = 0`): `6 x n width` each.
    pub phi: Vec<DMatrix<f64>>,
}

impl<'a> Linearisation<'a> {
    /// The linearisation about `plan` from interval `first_interval`, `rollout` along it.
    pub fn new(
        sys: &'a Biped,
        params: &'a NmpcParams,
        first_interval: usize,
        plan: &'a [Vec<f64>],
        applied: &'a [f64],
        rollout: &'a Rollout,
    ) -> Self {
        let width = params.mode.dim(sys.model());
        let phi = condensed_prediction(&rollout.jacobians, width);
        Self { sys, params, first_interval, plan, applied, rollout, width, phi }
    }

    /// Rolled-out intervals `n`.
    pub fn intervals(&self) -> usize {
        self.rollout.values.len()
    }

    /// The rollout reaches the window's end.
    pub fn reaches_window_end(&self) -> bool {
        self.first_interval + self.intervals() == self.sys.settings().window_intervals as usize
    }
}

/// Condensed prediction `dx_{j+1} = Phi_{j+1} z` of the rolled-out intervals (`m` actions each),
/// `Phi_0 = 0`.
fn condensed_prediction(jacobians: &[IntervalJacobians], m: usize) -> Vec<DMatrix<f64>> {
    let n = jacobians.len();
    let nz = n * m;
    let mut phi: Vec<DMatrix<f64>> = Vec::with_capacity(n + 1);
    phi.push(DMatrix::zeros(6, nz));
    for (j, jac) in jacobians.iter().enumerate() {
        let a = DMatrix::from_iterator(6, 6, jac.a.iter().cloned());
        let mut next = &a * &phi[j];
        for c in 0..m {
            for r in 0..6 {
                next[(r, j * m + c)] += jac.b[(r, c)];
            }
        }
        phi.push(next);
    }
    phi
}
