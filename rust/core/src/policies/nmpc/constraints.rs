//! The NMPC's inequalities `G z <= h` in the step `z` of the plan's normalised actions: the input
//! box, at each interval's start and end and each foot in contact the friction cone
//! `|lambda_T| <= (1 - backoff) mu lambda_N` and `lambda_N >= min_normal_force` linearised in the
//! inputs, the state box, and the single-support controller's hand-off at the window's end.

use nalgebra::DVector;

use crate::control::hzd::saturate;
use crate::error::BipedError;
use crate::model::state::BipedState;
use crate::sim::window::{window_forces, DsAction, HipTorque};

use super::condensing::Linearisation;
use super::prediction::{displaced, force_margins, Vector6};

/// Rows of `G z <= h`.
#[derive(Clone, Debug)]
pub(super) struct Inequalities {
    /// Rows of `G`: the input box first, then the force-margin, state-box and hand-off rows.
    pub g_rows: Vec<DVector<f64>>,
    /// `h`, one entry per row.
    pub h: Vec<f64>,
}

impl Inequalities {
    /// The input box `-1 <= a_bar + z <= 1`, rows `2i` and `2i + 1` bounding `z_i` above and below
    /// (the first rows; [`Inequalities::without_redundant_rows`] reads the box from them).
    pub fn input_box(lin: &Linearisation) -> Self {
        let (n, m) = (lin.intervals(), lin.width);
        let nz = n * m;
        let mut g_rows: Vec<DVector<f64>> = Vec::new();
        let mut h: Vec<f64> = Vec::new();
        for j in 0..n {
            for c in 0..m {
                let mut e = DVector::zeros(nz);
                e[j * m + c] = 1.0;
                h.push(1.0 - lin.plan[j][c]);
                g_rows.push(e.clone());
                h.push(1.0 + lin.plan[j][c]);
                g_rows.push(-e);
            }
        }
        Self { g_rows, h }
    }

    /// Per interval: its force margins at its start and end, linearised in the predicted state and
    /// its action, and the state box on the predicted state after it.
    pub fn add_margin_and_state_rows(&mut self, lin: &Linearisation) {
        let (m, phi, params) = (lin.width, &lin.phi, lin.params);
        let (g_rows, h) = (&mut self.g_rows, &mut self.h);
        for (j, (value, jac)) in lin.rollout.values.iter().zip(&lin.rollout.jacobians).enumerate() {
            // Force margins: value + gx . dx_j + ga . z_j >= 0  ->  -(gx Phi_j + ga E_j) z <= value.
            let pairs =
                value.end.iter().zip(jac.end_x.iter().zip(&jac.end_a)).chain(value.start.iter().zip(jac.start_x.iter().zip(&jac.start_a)));
            for (margin, (gx, ga)) in pairs {
                let mut g: DVector<f64> = -(phi[j].transpose() * DVector::from_iterator(6, gx.iter().cloned()));
                for c in 0..m {
                    g[j * m + c] -= ga[c];
                }
                g_rows.push(g);
                h.push(*margin);
            }
            // State box on the predicted state after step j.
            let ph = &phi[j + 1];
            for a in 0..6 {
                let bound = if a < 3 { params.max_angle } else { params.max_velocity };
                let row: DVector<f64> = ph.row(a).transpose();
                h.push(bound - value.x_next[a]);
                g_rows.push(row.clone());
                h.push(bound + value.x_next[a]);
                g_rows.push(-row);
            }
        }
    }

    /// Hand-off: when the horizon reaches the window's end, the single-support controller (thrust
    /// off, built-in torques) must be able to take over inside the friction cone: its forces at
    /// the predicted final state, linearised in that state, are constrained like the others.
    /// Single support starts from the law the window runs, held to its own torque limit (which
    /// may be below the window's, the ERG presets).
    pub fn add_handoff_rows(&mut self, lin: &Linearisation) -> Result<(), BipedError> {
        let (sys, params) = (lin.sys, lin.params);
        let n = lin.intervals();
        let (end, phi_end) = (&lin.rollout.values[n - 1].next, &lin.phi[n]);
        let (g_rows, h) = (&mut self.g_rows, &mut self.h);
        let mu_eff = crate::physics::friction::backed_off_friction(params.friction_backoff, sys.model().friction);
        let nmin = params.min_normal_force;
        let ss_limit = sys.single_support_torque_limit();
        let handoff = |s: &BipedState| -> Result<Vec<f64>, BipedError> {
            let zero = vec![0.0; sys.model().thrusters.len()];
            let (mut forces, torque) = window_forces(sys, s, &DsAction { thrust: &zero, hip_torque: HipTorque::Builtin })?;
            if ss_limit < sys.model().torque_limit && torque.amax() > ss_limit {
                let held = saturate(&torque, ss_limit);
                forces = window_forces(sys, s, &DsAction { thrust: &zero, hip_torque: HipTorque::Held(held) })?.0;
            }
            let mut m = Vec::with_capacity(6);
            force_margins(&forces, mu_eff, 0.0, nmin, &mut m);
            Ok(m)
        };
        let base = handoff(end)?;
        let mut grads = vec![Vector6::zeros(); base.len()];
        for i in 0..6 {
            let mut dx = Vector6::zeros();
            dx[i] = params.fd_step;
            let m = handoff(&displaced(sys, end, &dx))?;
            if m.len() == base.len() {
                for (g, (a, b)) in grads.iter_mut().zip(m.iter().zip(&base)) {
                    g[i] = (a - b) / params.fd_step;
                }
            }
        }
        for (value, gx) in base.iter().zip(&grads) {
            g_rows.push(-(phi_end.transpose() * DVector::from_iterator(6, gx.iter().cloned())));
            h.push(*value);
        }
        Ok(())
    }

    /// Drops the rows (after the `2 nz` input-box rows, which are kept) that no input in the box
    /// `[lo, hi]` can violate: `max g.z = sum_i max(g_i lo_i, g_i hi_i) <= h`. Exact, not an
    /// approximation, and it removes most of the state-box and far-from-active force rows.
    pub fn without_redundant_rows(self, nz: usize) -> Self {
        let Self { g_rows, h } = self;
        let box_rows = 2 * nz;
        let (lo, hi): (Vec<f64>, Vec<f64>) = (0..nz).map(|i| (-h[2 * i + 1], h[2 * i])).unzip();
        let mut kept_g = Vec::with_capacity(g_rows.len());
        let mut kept_h = Vec::with_capacity(h.len());
        for (i, (g, hv)) in g_rows.into_iter().zip(h).enumerate() {
            let worst: f64 = (0..nz).map(|c| (g[c] * lo[c]).max(g[c] * hi[c])).sum();
            if i < box_rows || worst > hv {
                kept_g.push(g);
                kept_h.push(hv);
            }
        }
        Self { g_rows: kept_g, h: kept_h }
    }
}
