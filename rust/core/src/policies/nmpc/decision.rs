//! What the NMPC returns: one decision ([`NmpcDecision`]) and the history-independent label of a
//! state ([`NmpcLabel`]) with its stopping rule ([`LabelConvergence`]).

use crate::error::BipedError;

/// What happened in one NMPC decision.
#[derive(Clone, Debug, PartialEq)]
pub struct NmpcDecision {
    /// The normalised action to apply (as the env takes it).
    pub action: Vec<f64>,
    /// Clarabel's status, or why no QP was solved.
    pub status: String,
    /// The QP was not solved and the shifted previous plan (or the safe thrust) was used.
    pub fallback: bool,
    /// Wall time of the decision, linearisation included \[s\].
    pub solve_time: f64,
    /// Wall time of the QP solve alone \[s\].
    pub qp_time: f64,
    /// QP decision variables.
    pub qp_variables: usize,
    /// QP inequality rows.
    pub qp_constraints: usize,
    /// Interior-point iterations.
    pub iterations: u32,
}

impl NmpcDecision {
    /// A decision that solved nothing: `action` as given, `status` saying why.
    pub fn idle(action: Vec<f64>, status: &str) -> Self {
        Self {
            action,
            status: status.to_string(),
            fallback: false,
            solve_time: 0.0,
            qp_time: 0.0,
            qp_variables: 0,
            qp_constraints: 0,
            iterations: 0,
        }
    }
}

/// When [`Nmpc::converged_label`](super::Nmpc::converged_label) stops iterating.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LabelConvergence {
    /// Largest change of a planned entry (normalised units) at which the iteration has converged.
    pub tolerance: f64,
    /// QP steps at most.
    pub max_iterations: u32,
}

impl Default for LabelConvergence {
    /// Tolerance `1e-6`, at most 50 QP steps.
    fn default() -> Self {
        Self { tolerance: 1e-6, max_iterations: 50 }
    }
}

impl LabelConvergence {
    /// A positive finite tolerance and at least one iteration.
    pub fn validate(&self) -> Result<(), BipedError> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(BipedError::InvalidParameter {
                name: "tolerance",
                reason: format!("must be finite and > 0, got {}", self.tolerance),
            });
        }
        if self.max_iterations == 0 {
            return Err(BipedError::InvalidParameter { name: "max_iterations", reason: "must be >= 1".into() });
        }
        Ok(())
    }
}

/// The NMPC's history-independent label of a state ([`Nmpc::converged_label`](super::Nmpc::converged_label)).
#[derive(Clone, Debug, PartialEq)]
pub struct NmpcLabel {
    /// The normalised action (the converged plan's head).
    pub action: Vec<f64>,
    /// QP steps taken.
    pub iterations: u32,
    /// The last step moved the plan by at most the tolerance. `false`: the iteration stopped at
    /// its cap, or a QP failed or the plan's first interval terminated (the plan's head as it
    /// stood is the action).
    pub converged: bool,
    /// Largest change of a planned entry in the last step (normalised units; infinite when no
    /// step was solved).
    pub last_change: f64,
}
