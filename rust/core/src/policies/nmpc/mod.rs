//! Reference NMPC for the DS window (the baseline policy): real-time iteration of successive
//! linearisation, one condensed QP per DS control interval, solved by Clarabel.
//!
//! Prediction model: the env's own DS transition, [`ds_interval`](crate::sim::window::ds_interval)
//! with the action decoded by [`decode_action`](crate::policies::action::decode_action) for the
//! chosen [`ActionMode`](crate::policies::action::ActionMode), linearised by forward differences
//! about the previous plan in the reduced coordinates `x = (q, q')` (the hip follows from the
//! stance contact).
//! Cost: `sum_j (e(x_j) - r_j)' Q_j (e(x_j) - r_j) + sum_j (a_j - a_{j-1})' R (a_j - a_{j-1}) + eps |a|^2`
//! in the output coordinates of the zero-dynamics manifold, `e(x) = (y, q1' - q1'_nominal(theta), y')`
//! (zero exactly on the nominal orbit), with `r_j = (1 - j/W) e(x_window)` the paper's linear
//! interpolation from the window's post-impact state to the nominal single-support start (optionally
//! with an adapted phase-velocity offset at the window's end, for torque-limited systems), plus, with
//! several thrusters, the spread of their levels `F_i / F_max,i` (docs/MODEL.md §17): every thruster
//! is its own decision variable within its own range.
//! Constraints: input box, state box, and at each interval's start and end, at each foot in
//! contact, `|lambda_T| <= (1 - backoff) mu lambda_N` and `lambda_N >= min_normal_force`, with the
//! forces linearised in the inputs. See docs/MODEL.md §12.
//!
//! [`NmpcVariant::AcrossImpact`] adds, as a terminal cost, the value of the window-end state for
//! all later windows: the step-to-step (Poincaré) map through single support, impact and the next
//! window, linearised about the periodic orbit with its Riccati value once at construction
//! ([`StepToStepModel`]); docs/MODEL.md §12, "Planning across the impact".
//!
//! The modules, each using only the ones listed before it: `params` (the parameters and their
//! presets), `decision` (what a decision and a label return), `prediction` (one interval of the
//! DS transition, its force margins and their Jacobians), `reference` (the tracked reference in
//! output coordinates), `step_to_step` (the across-impact value), `condensing` (the prediction in
//! the plan's step), `cost` and `constraints` (the QP's two halves), `qp` (assembly and the
//! Clarabel solve), `controller` ([`Nmpc`]: the plan and the real-time iteration) and
//! `thrust_law` ([`NmpcThrustLaw`]).

mod condensing;
mod constraints;
mod controller;
mod cost;
mod decision;
mod params;
mod prediction;
mod qp;
mod reference;
mod step_to_step;
mod thrust_law;

pub use controller::Nmpc;
pub use decision::{LabelConvergence, NmpcDecision, NmpcLabel};
pub use params::{NmpcParams, NmpcVariant, TORQUE_LIMITED_BELOW};
pub use prediction::interval_margin;
pub use step_to_step::StepToStepModel;
pub use thrust_law::NmpcThrustLaw;

#[cfg(test)]
mod tests;
