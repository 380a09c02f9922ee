//! The prediction model: one interval of the env's own DS transition ([`ds_interval`]) under a
//! normalised action, its force margins at the interval's start and end, and their
//! forward-difference Jacobians in the reduced state `x = (q, q')` (the hip follows from the
//! stance contact) and the action.

use nalgebra::{DMatrix, DVector, SMatrix, Vector3};

use crate::error::BipedError;
use crate::model::state::BipedState;
use crate::physics::contact::ContactForces;
use crate::physics::kinematics::pinned_to_floating;
use crate::policies::action::decode_action;
use crate::sim::system::Biped;
use crate::sim::window::{ds_interval, window_forces, DsAction};

use super::params::NmpcParams;

/// A reduced state `x = (q, q')` [rad, rad/s].
pub(super) type Vector6 = nalgebra::SVector<f64, 6>;
/// A 6 x 6 matrix on reduced states.
pub(super) type Matrix6 = SMatrix<f64, 6, 6>;

/// Values of one DS interval along the nominal rollout.
#[derive(Clone, Debug)]
pub(super) struct IntervalValues {
    /// State at the interval's end.
    pub next: BipedState,
    /// Its reduced coordinates.
    pub x_next: Vector6,
    /// Force margins (>= 0 feasible) at the interval's end and start [N].
    pub end: Vec<f64>,
    pub start: Vec<f64>,
}

/// Jacobians of one DS interval in the reduced state and the normalised action.
#[derive(Clone, Debug)]
pub(super) struct IntervalJacobians {
    /// `d x_next / d x`.
    pub a: Matrix6,
    /// `d x_next / d a` (6 rows, one column per action entry).
    pub b: DMatrix<f64>,
    /// d(margin)/dx and d(margin)/da, one row per margin, for the end and the start.
    pub end_x: Vec<Vector6>,
    pub end_a: Vec<DVector<f64>>,
    pub start_x: Vec<Vector6>,
    pub start_a: Vec<DVector<f64>>,
}

/// The reduced coordinates `x = (q, q')` of a state.
pub(super) fn reduced(state: &BipedState) -> Vector6 {
    Vector6::new(state.qe[0], state.qe[1], state.qe[2], state.qde[0], state.qde[1], state.qde[2])
}

/// `state` moved by `dx` in the reduced coordinates, the hip moved consistently with the stance contact.
pub(super) fn displaced(sys: &Biped, state: &BipedState, dx: &Vector6) -> BipedState {
    let x = reduced(state);
    let (q0, qd0) = (Vector3::new(x[0], x[1], x[2]), Vector3::new(x[3], x[4], x[5]));
    let (q1, qd1) = (q0 + Vector3::new(dx[0], dx[1], dx[2]), qd0 + Vector3::new(dx[3], dx[4], dx[5]));
    let (e0, ed0) = pinned_to_floating(sys.model(), &q0, &qd0, state.stance_anchor);
    let (e1, ed1) = pinned_to_floating(sys.model(), &q1, &qd1, state.stance_anchor);
    let mut s = state.clone();
    s.qe += e1 - e0;
    s.qde += ed1 - ed0;
    s
}

/// One interval of the env's DS transition under the normalised `action` (decoded on `sys`) and
/// its force margins at the start and the end by `params`; `None` if the rollout would terminate.
pub(super) fn evaluate_interval(
    params: &NmpcParams,
    sys: &Biped,
    state: &BipedState,
    action: &[f64],
) -> Result<Option<IntervalValues>, BipedError> {
    let d = decode_action(sys.model(), params.mode, action)?;
    interval_values(params, sys, state, &DsAction { thrust: &d.thrust, hip_torque: d.hip_torque })
}

/// [`evaluate_interval`] of a physical input.
fn interval_values(params: &NmpcParams, sys: &Biped, state: &BipedState, input: &DsAction) -> Result<Option<IntervalValues>, BipedError> {
    let mu_eff = crate::physics::friction::backed_off_friction(params.friction_backoff, sys.model().friction);
    let nmin = params.min_normal_force;
    let out = ds_interval(sys, state, input, None)?;
    if out.termination.is_some() {
        return Ok(None);
    }
    let (mut end, mut start) = (Vec::with_capacity(6), Vec::with_capacity(6));
    force_margins(&out.forces, mu_eff, params.friction_reserve, nmin, &mut end);
    force_margins(&window_forces(sys, state, input)?.0, mu_eff, params.friction_reserve, nmin, &mut start);
    let x_next = reduced(&out.state);
    Ok(Some(IntervalValues { next: out.state, x_next, end, start }))
}

/// The worst of the force margins an NMPC with `params` keeps \[N\] (the backed-off friction cone
/// less its reserve, the normal force less its minimum, each foot in contact) at the start and the
/// end of one DS interval from `state` on `sys` under `input`: `>= 0` where the input keeps every
/// constraint of the NMPC's first interval, `None` where the interval terminates. Residual
/// actions use it as their shield in the window (`residual.shield`, docs/MODEL.md §18).
pub fn interval_margin(params: &NmpcParams, sys: &Biped, state: &BipedState, input: &DsAction) -> Result<Option<f64>, BipedError> {
    Ok(interval_values(params, sys, state, input)?.map(|v| v.start.iter().chain(&v.end).fold(f64::INFINITY, |m, &x| m.min(x))))
}

/// Friction-cone and normal-force margins of `forces` (one entry per inequality, >= 0 is feasible).
/// `reserve` [N] is kept on top of the backed-off cone.
pub(super) fn force_margins(forces: &ContactForces, mu_eff: f64, reserve: f64, min_normal: f64, out: &mut Vec<f64>) {
    for f in [forces.stance, forces.swing].iter().flatten() {
        out.push(mu_eff * f.normal - f.tangential - reserve);
        out.push(mu_eff * f.normal + f.tangential - reserve);
        out.push(f.normal - min_normal);
    }
}

/// Forward-difference Jacobians of [`evaluate_interval`] about `(state, action)`, `base` its
/// values there; `None` if a perturbed interval terminates.
pub(super) fn interval_jacobians(
    params: &NmpcParams,
    sys: &Biped,
    state: &BipedState,
    action: &[f64],
    base: &IntervalValues,
) -> Result<Option<IntervalJacobians>, BipedError> {
    let eps = params.fd_step;
    let m = action.len();
    let mut jac = IntervalJacobians {
        a: Matrix6::zeros(),
        b: DMatrix::zeros(6, m),
        end_x: vec![Vector6::zeros(); base.end.len()],
        end_a: vec![DVector::zeros(m); base.end.len()],
        start_x: vec![Vector6::zeros(); base.start.len()],
        start_a: vec![DVector::zeros(m); base.start.len()],
    };
    // A margin whose contact set changed under the perturbation keeps a zero gradient.
    let diff = |new: &[f64], old: &[f64], h: f64| -> Option<Vec<f64>> {
        (new.len() == old.len()).then(|| new.iter().zip(old).map(|(a, b)| (a - b) / h).collect())
    };
    for i in 0..6 {
        let mut dx = Vector6::zeros();
        dx[i] = eps;
        let Some(v) = evaluate_interval(params, sys, &displaced(sys, state, &dx), action)? else { return Ok(None) };
        jac.a.set_column(i, &((v.x_next - base.x_next) / eps));
        if let Some(g) = diff(&v.end, &base.end, eps) {
            g.iter().zip(jac.end_x.iter_mut()).for_each(|(g, r)| r[i] = *g);
        }
        if let Some(g) = diff(&v.start, &base.start, eps) {
            g.iter().zip(jac.start_x.iter_mut()).for_each(|(g, r)| r[i] = *g);
        }
    }
    for j in 0..m {
        // Difference inward so the perturbed action stays inside [-1, 1] (no clipping kink).
        let h = if action[j] + eps <= 1.0 { eps } else { -eps };
        let mut a = action.to_vec();
        a[j] += h;
        let Some(v) = evaluate_interval(params, sys, state, &a)? else { return Ok(None) };
        jac.b.set_column(j, &((v.x_next - base.x_next) / h));
        if let Some(g) = diff(&v.end, &base.end, h) {
            g.iter().zip(jac.end_a.iter_mut()).for_each(|(g, r)| r[j] = *g);
        }
        if let Some(g) = diff(&v.start, &base.start, h) {
            g.iter().zip(jac.start_a.iter_mut()).for_each(|(g, r)| r[j] = *g);
        }
    }
    Ok(Some(jac))
}

/// The nominal rollout along a plan: each interval's values and Jacobians, in order.
#[derive(Clone, Debug, Default)]
pub(super) struct Rollout {
    /// Values of each interval.
    pub values: Vec<IntervalValues>,
    /// Jacobians of each interval.
    pub jacobians: Vec<IntervalJacobians>,
}
