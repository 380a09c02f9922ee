//! The condensed QP of one decision, assembled from the cost and the constraints, and its
//! solution by Clarabel (interior point).

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT};

use crate::error::BipedError;

use super::condensing::Linearisation;
use super::constraints::Inequalities;
use super::cost::QuadraticCost;
use super::params::NmpcParams;
use super::reference::Reference;
use super::step_to_step::StepToStepModel;

/// The condensed QP of one decision: `min z' P z / 2 + q' z` subject to `G z <= h`, `z` the step of
/// the plan's normalised actions, interval by interval, over the rolled-out horizon.
pub(super) struct CondensedQp {
    /// The cost.
    pub cost: QuadraticCost,
    /// The inequalities: the input box first, then the kept force-margin, state-box and hand-off rows.
    pub rows: Inequalities,
}

impl CondensedQp {
    /// The QP about `lin`: the cost (tracking `reference`, the across-impact value of
    /// `step_to_step` when the horizon reaches the window's end, increments and effort, thrust
    /// spread) and the inequalities (input box, force margins, state box, hand-off at the window's
    /// end), the rows no admissible step can violate dropped.
    pub fn build(lin: &Linearisation, reference: &Reference, step_to_step: Option<&StepToStepModel>) -> Result<Self, BipedError> {
        let reaches_window_end = lin.reaches_window_end();
        let mut cost = QuadraticCost::tracking(lin, reference);
        if let (true, Some(model)) = (reaches_window_end, step_to_step) {
            cost.add_across_impact(lin, model);
        }
        cost.add_inputs(lin);
        cost.add_thrust_spread(lin);
        let mut rows = Inequalities::input_box(lin);
        rows.add_margin_and_state_rows(lin);
        if reaches_window_end {
            rows.add_handoff_rows(lin)?;
        }
        let rows = rows.without_redundant_rows(lin.intervals() * lin.width);
        Ok(Self { cost, rows })
    }

    /// Decision variables.
    pub fn variables(&self) -> usize {
        self.cost.q.len()
    }

    /// Inequality rows.
    pub fn constraints(&self) -> usize {
        self.rows.g_rows.len()
    }

    /// Sets up and runs Clarabel within the time and iteration budget of `params`; returns the
    /// solver (its solution) and the solve time [s]. `Ok(Err(status))`: the solver could not be set up.
    pub fn solve(&self, params: &NmpcParams) -> Result<Result<(DefaultSolver, f64), String>, BipedError> {
        let (p, q, g_rows, h) = (&self.cost.p, &self.cost.q, &self.rows.g_rows, &self.rows.h);
        let nz = q.len();
        let rows = g_rows.len();
        let mut g_dense = vec![vec![0.0; nz]; rows];
        for (i, r) in g_rows.iter().enumerate() {
            for c in 0..nz {
                g_dense[i][c] = r[c];
            }
        }
        let mut p_upper = vec![vec![0.0; nz]; nz];
        for (i, row) in p_upper.iter_mut().enumerate() {
            for (c, entry) in row.iter_mut().enumerate().skip(i) {
                *entry = 0.5 * (p[(i, c)] + p[(c, i)]);
            }
        }
        let p_csc = CscMatrix::from(&p_upper);
        let g_csc = CscMatrix::from(&g_dense);
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .time_limit(params.time_limit)
            .max_iter(params.max_iterations)
            .iterative_refinement_enable(params.iterative_refinement)
            .equilibrate_enable(params.equilibration_iterations > 0)
            .equilibrate_max_iter(params.equilibration_iterations)
            .build()
            .map_err(|e| BipedError::InvalidParameter { name: "nmpc", reason: format!("clarabel settings: {e:?}") })?;
        let cones = [NonnegativeConeT(rows)];
        let tq = Instant::now();
        let mut solver = match DefaultSolver::new(&p_csc, q.as_slice(), &g_csc, h, &cones, settings) {
            Ok(s) => s,
            Err(e) => return Ok(Err(format!("clarabel setup: {e:?}"))),
        };
        solver.solve();
        Ok(Ok((solver, tq.elapsed().as_secs_f64())))
    }
}
