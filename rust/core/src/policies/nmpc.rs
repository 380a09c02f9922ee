//! Reference NMPC for the DS window (the baseline policy): real-time iteration of successive
//! linearisation, one condensed QP per DS control interval, solved by Clarabel.
//!
//! Prediction model: the env's own DS transition, [`ds_interval`] with the action decoded by
//! [`decode_action`] for the chosen [`ActionMode`], linearised by forward differences about the
//! previous plan in the reduced coordinates `x = (q, q')` (the hip follows from the stance contact).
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

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use nalgebra::{DMatrix, DVector, SMatrix, Vector3};

use crate::control::hzd::{output_error, saturate};
use crate::error::BipedError;
use crate::model::state::{BipedState, Phase};
use crate::physics::contact::ContactForces;
use crate::physics::kinematics::pinned_to_floating;
use crate::policies::action::{decode_action, normalise_thrust, ActionMode};
use crate::policies::baseline::VelocityRecoveryThrust;
use crate::sim::single_support::single_support;
use crate::sim::system::Biped;
use crate::sim::window::HipTorque;
use crate::sim::window::{ds_interval, window_forces, DsAction};

type Vector6 = nalgebra::SVector<f64, 6>;
type Matrix6 = SMatrix<f64, 6, 6>;

/// NMPC parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct NmpcParams {
    /// Channels the NMPC decides (default: [`ActionMode::Thrust`]).
    pub mode: ActionMode,
    /// Prediction horizon in control intervals; `None` shrinks to the end of the window
    /// (default: `None`).
    pub horizon: Option<usize>,
    /// Weight on the output `y = q_a - h_d(theta)` [1/rad^2] (default: 100).
    pub weight_output: f64,
    /// Weight on the phase-velocity error `q1' - q1'_nominal(theta)` [s^2/rad^2] (default: 1, i.e.
    /// the invariance error's 0.1 s time scale against `weight_output`).
    pub weight_phase_velocity: f64,
    /// Weight on the output rate `y'` [s^2/rad^2] (default: 1).
    pub weight_output_rate: f64,
    /// Factor on the state weights at the window's last interval (default: 10).
    pub terminal_factor: f64,
    /// Factor on the state weights at the window's intervals before its last (default: 1, the
    /// paper's interpolated reference; [`NmpcParams::across_impact`] uses 0). The env's metric is
    /// the window-end invariance error only, and the interpolated reference asks for an output rate
    /// that integrates into a window-end output error.
    pub path_factor: f64,
    /// Weight on normalised input increments (default: 0.01).
    pub weight_increment: f64,
    /// Weight on normalised input magnitude, keeps the QP strictly convex (default: 1e-4).
    pub weight_effort: f64,
    /// Weight on the spread of the thrusters' levels `F_i / F_max,i` about their mean, per
    /// interval [1] (default: 10). Zero for one thruster. Why: where several splits of the thrust
    /// have the same predicted effect (the pair in thrust mode, where the built-in torques cancel
    /// all the thrust does but along the zero dynamics), the state cost is flat along the split and
    /// the split drifts window to window until it slips; this term picks the default law's split
    /// (every thruster at one level of its range) unless the state cost or the constraints gain from
    /// another. docs/MODEL.md §17.
    pub weight_thrust_spread: f64,
    /// Smallest admissible normal force at a foot in contact [N] (default: 1.0).
    pub min_normal_force: f64,
    /// Fraction of the friction cone kept in reserve for linearisation error (default: 0.05).
    pub friction_backoff: f64,
    /// Friction margin `(1 - friction_backoff) mu lambda_N - |lambda_T|` kept at every foot force
    /// constrained in the window's intervals (not the hand-off rows), on top of the backoff [N]
    /// (default: 0). [`NmpcParams::across_impact`] sets it so that the variant does not buy its
    /// lower invariance error with friction margin.
    pub friction_reserve: f64,
    /// Bound on predicted joint angles [rad] (default: 1.5).
    pub max_angle: f64,
    /// Bound on predicted joint velocities [rad/s] (default: 30).
    pub max_velocity: f64,
    /// Forward-difference step on states and normalised inputs (default: 1e-6).
    pub fd_step: f64,
    /// Wall-time budget per QP [s]; past it the decision falls back to the plan (default: infinite,
    /// so that decisions do not depend on the machine's load; the iteration limit bounds the work).
    pub time_limit: f64,
    /// Clarabel iteration limit (default: 50).
    pub max_iterations: u32,
    /// Clarabel's iterative refinement of each KKT solve (default: false). Off, the static
    /// regularisation alone keeps the solves accurate enough for this small QP: the iteration count,
    /// the decisions and the acceptance results do not change, and the QP takes ~30 % less time.
    pub iterative_refinement: bool,
    /// Clarabel's Ruiz equilibration passes, 0 for none (default: 2; Clarabel's own default is 10).
    /// Two passes scale this QP better for the interior point than ten (median 9 iterations against
    /// 10, p95 10 against 13) and cost less setup: the decision takes ~20 % less time.
    pub equilibration_iterations: u32,
    /// Gain of the step-to-step adaptation of the window-end phase-velocity target [1] (default: 0,
    /// off; [`NmpcParams::torque_limited`] uses 0.5). At every new window the target offset `Delta`
    /// grows by `gain * (q1'_nominal,post - q1'_post)`, the post-impact stance velocity's deficit
    /// against the nominal start's, and the reference's phase-velocity entry ramps from its
    /// post-impact value to `Delta` (instead of 0) at the window's end. Why: with a torque-limited,
    /// governed single support, the SS loses speed from any window-end state the torque-limited
    /// window cannot bring onto the manifold, so windows that end at the nominal speed slow the
    /// gait step by step until it stalls; the adaptation learns the extra speed the window must
    /// give. Off by default: with the default model the window restores the orbit and there is no
    /// deficit to learn (the thrust-only NMPC would trade its tie with the default law for a
    /// slightly faster gait). See docs/MODEL.md §12, "ERG presets".
    pub speed_adaptation_gain: f64,
    /// Bound on the adapted offset `|Delta|` [rad/s] (default: 1.0).
    pub max_speed_offset: f64,
    /// Intervals at the head of the horizon whose Jacobians are recomputed at every decision; the
    /// rest reuse the latest ones computed for the same interval of the window (in this window, or
    /// the previous one: the gait is periodic), while their values are re-evaluated along the new
    /// nominal rollout (multi-level real-time iteration). The first window computes all (default: 1).
    pub fresh_jacobians: usize,
    /// What the horizon sees beyond the window (default: [`NmpcVariant::WindowOnly`], the paper's
    /// baseline). [`NmpcVariant::AcrossImpact`] adds the step-to-step value of the window-end state
    /// as a terminal cost (docs/MODEL.md §12, "Planning across the impact").
    pub variant: NmpcVariant,
    /// Weight on the normalised input corrections of every future window in the step-to-step
    /// Riccati recursion of [`NmpcVariant::AcrossImpact`] [1 per entry and interval] (default: 0.01).
    /// It keeps the future windows the value assumes within reach of the input box and the
    /// friction cone, which the linear recursion does not see.
    pub impact_input_weight: f64,
    /// Gait steps the window-only NMPC walks from the nominal start, at construction, to settle
    /// onto the periodic orbit about which [`NmpcVariant::AcrossImpact`] linearises (default: 12).
    pub impact_orbit_steps: u32,
}

/// What the NMPC's prediction sees beyond the DS window it acts in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum NmpcVariant {
    /// The window only (the paper's baseline): the cost ends at the window's end.
    #[default]
    WindowOnly,
    /// The window plus the step-to-step value of its end state: the single support, the impact and
    /// the following windows, linearised about the periodic orbit once at construction
    /// ([`StepToStepModel`]), as an extra quadratic terminal cost.
    AcrossImpact,
}

impl NmpcVariant {
    /// Parses `"window"` ([`NmpcVariant::WindowOnly`]) or `"impact"` ([`NmpcVariant::AcrossImpact`]).
    pub fn parse(name: &str) -> Result<Self, BipedError> {
        match name {
            "window" => Ok(Self::WindowOnly),
            "impact" => Ok(Self::AcrossImpact),
            other => Err(BipedError::InvalidParameter {
                name: "variant",
                reason: format!("unknown NMPC variant {other:?}; valid: \"window\", \"impact\""),
            }),
        }
    }

    /// Name accepted by [`NmpcVariant::parse`].
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::WindowOnly => "window",
            Self::AcrossImpact => "impact",
        }
    }
}

impl Default for NmpcParams {
    fn default() -> Self {
        Self {
            mode: ActionMode::Thrust,
            horizon: None,
            weight_output: 100.0,
            weight_phase_velocity: 1.0,
            weight_output_rate: 1.0,
            terminal_factor: 10.0,
            path_factor: 1.0,
            weight_increment: 0.01,
            weight_effort: 1e-4,
            weight_thrust_spread: 10.0,
            min_normal_force: 1.0,
            friction_backoff: 0.05,
            friction_reserve: 0.0,
            max_angle: 1.5,
            max_velocity: 30.0,
            fd_step: 1e-6,
            time_limit: f64::INFINITY,
            max_iterations: 50,
            iterative_refinement: false,
            equilibration_iterations: 2,
            speed_adaptation_gain: 0.0,
            max_speed_offset: 1.0,
            fresh_jacobians: 1,
            variant: NmpcVariant::WindowOnly,
            impact_input_weight: 0.01,
            impact_orbit_steps: 12,
        }
    }
}

/// Hip-torque limit [N m] under which [`NmpcParams::for_system`] takes the torque-limited
/// parameters: the settled default walk needs 1.49 N m after the impact (the perturbed starts' first
/// windows up to 1.75 N m), so below 2 N m the limit binds in the window (docs/MODEL.md §12, "ERG
/// presets"). The ERG's generous preset (5 N m) is above, its moderate and conservative presets
/// (0.85, 0.75 N m) below.
pub const TORQUE_LIMITED_BELOW: f64 = 2.0;

impl NmpcParams {
    /// The parameters for a system whose hip-torque limit binds in the window and in single
    /// support (the ERG's moderate and conservative presets, `control::erg::TorqueLimitPreset`): the
    /// phase velocity weighted like the outputs (`weight_phase_velocity` 100) and the window-end
    /// speed target adapted step to step (`speed_adaptation_gain` 0.5). Measured in
    /// docs/MODEL.md §12, "Both phases limited" (it walks from four of the five scenario seeds).
    pub fn torque_limited(mode: ActionMode) -> Self {
        Self { mode, weight_phase_velocity: 100.0, speed_adaptation_gain: 0.5, ..Self::default() }
    }

    /// The NMPC that plans across the impact ([`NmpcVariant::AcrossImpact`]), tuned for the env's
    /// metric, the window-end invariance error: no path cost inside the window (`path_factor` 0),
    /// the phase velocity weighted like the outputs (`weight_phase_velocity` 100) so that the value
    /// cannot buy a lower error with a slower gait, and a friction reserve of 3 N
    /// (`friction_reserve`) so that the stronger window-end correction does not cost friction
    /// margin. Measured in docs/notebook.md, "NMPC across the impact".
    pub fn across_impact(mode: ActionMode) -> Self {
        Self {
            mode,
            variant: NmpcVariant::AcrossImpact,
            path_factor: 0.0,
            weight_phase_velocity: 100.0,
            friction_reserve: 3.0,
            ..Self::default()
        }
    }

    /// The parameters the env and the model API use for `sys`: [`NmpcParams::torque_limited`]
    /// when its hip-torque limit is below [`TORQUE_LIMITED_BELOW`], the defaults otherwise.
    pub fn for_system(sys: &Biped, mode: ActionMode) -> Self {
        if sys.model().torque_limit < TORQUE_LIMITED_BELOW {
            Self::torque_limited(mode)
        } else {
            Self { mode, ..Self::default() }
        }
    }

    fn validate(&self) -> Result<(), BipedError> {
        let values = [
            self.weight_output,
            self.weight_phase_velocity,
            self.weight_output_rate,
            self.terminal_factor,
            self.weight_increment,
            self.weight_effort,
            self.weight_thrust_spread,
            self.min_normal_force,
            self.friction_backoff,
            self.friction_reserve,
            self.max_angle,
            self.max_velocity,
            self.fd_step,
            self.speed_adaptation_gain,
            self.max_speed_offset,
            self.path_factor,
        ];
        if values.iter().any(|v| !v.is_finite() || *v < 0.0) || self.fd_step == 0.0 || self.weight_effort <= 0.0 {
            return Err(BipedError::InvalidParameter {
                name: "nmpc",
                reason: "weights, bounds and steps must be finite and >= 0 (fd_step, weight_effort > 0)".into(),
            });
        }
        if self.time_limit.is_nan() || self.time_limit <= 0.0 {
            return Err(BipedError::InvalidParameter { name: "time_limit", reason: "must be > 0 (may be infinite)".into() });
        }
        if !self.impact_input_weight.is_finite() || self.impact_input_weight <= 0.0 {
            return Err(BipedError::InvalidParameter { name: "impact_input_weight", reason: "must be finite and > 0".into() });
        }
        if self.impact_orbit_steps == 0 {
            return Err(BipedError::InvalidParameter { name: "impact_orbit_steps", reason: "must be >= 1".into() });
        }
        if self.horizon == Some(0) {
            return Err(BipedError::InvalidParameter { name: "horizon", reason: "must be >= 1".into() });
        }
        Ok(())
    }
}

/// What happened in one NMPC decision.
#[derive(Clone, Debug, PartialEq)]
pub struct NmpcDecision {
    /// The normalised action to apply (as the env takes it).
    pub action: Vec<f64>,
    /// Clarabel's status, or why no QP was solved.
    pub status: String,
    /// The QP was not solved and the shifted previous plan (or the safe thrust) was used.
    pub fallback: bool,
    /// Wall time of the decision, linearisation included [s].
    pub solve_time: f64,
    /// Wall time of the QP solve alone [s].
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

/// When [`Nmpc::converged_label`] stops iterating.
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

/// The NMPC's history-independent label of a state ([`Nmpc::converged_label`]).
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

/// Values of one DS interval along the nominal rollout.
#[derive(Clone, Debug)]
struct IntervalValues {
    next: BipedState,
    x_next: Vector6,
    /// Force margins (>= 0 feasible) at the interval's end and start.
    end: Vec<f64>,
    start: Vec<f64>,
}

/// Jacobians of one DS interval in the reduced state and the normalised action.
#[derive(Clone, Debug)]
struct IntervalJacobians {
    a: Matrix6,
    b: DMatrix<f64>,
    /// d(margin)/dx and d(margin)/da, one row per margin, for the end and the start.
    end_x: Vec<Vector6>,
    end_a: Vec<DVector<f64>>,
    start_x: Vec<Vector6>,
    start_a: Vec<DVector<f64>>,
}

fn reduced(state: &BipedState) -> Vector6 {
    Vector6::new(state.qe[0], state.qe[1], state.qe[2], state.qde[0], state.qde[1], state.qde[2])
}

/// `state` moved by `dx` in the reduced coordinates, the hip moved consistently with the stance contact.
fn displaced(sys: &Biped, state: &BipedState, dx: &Vector6) -> BipedState {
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
fn evaluate_interval(params: &NmpcParams, sys: &Biped, state: &BipedState, action: &[f64]) -> Result<Option<IntervalValues>, BipedError> {
    let d = decode_action(sys.model(), params.mode, action)?;
    interval_values(params, sys, state, &DsAction { thrust: &d.thrust, hip_torque: d.hip_torque })
}

/// [`evaluate_interval`] of a physical input.
fn interval_values(params: &NmpcParams, sys: &Biped, state: &BipedState, input: &DsAction) -> Result<Option<IntervalValues>, BipedError> {
    let mu_eff = (1.0 - params.friction_backoff) * sys.model().friction;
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

/// The worst of the force margins an NMPC with `params` keeps [N] (the backed-off friction cone
/// less its reserve, the normal force less its minimum, each foot in contact) at the start and the
/// end of one DS interval from `state` on `sys` under `input`: `>= 0` where the input keeps every
/// constraint of the NMPC's first interval, `None` where the interval terminates. Residual
/// actions use it as their shield in the window (`residual_shield`, docs/MODEL.md §18).
pub fn interval_margin(params: &NmpcParams, sys: &Biped, state: &BipedState, input: &DsAction) -> Result<Option<f64>, BipedError> {
    Ok(interval_values(params, sys, state, input)?.map(|v| v.start.iter().chain(&v.end).fold(f64::INFINITY, |m, &x| m.min(x))))
}

/// Friction-cone and normal-force margins of `forces` (one entry per inequality, >= 0 is feasible).
/// `reserve` [N] is kept on top of the backed-off cone.
fn force_margins(forces: &ContactForces, mu_eff: f64, reserve: f64, min_normal: f64, out: &mut Vec<f64>) {
    for f in [forces.stance, forces.swing].iter().flatten() {
        out.push(mu_eff * f.normal - f.tangential - reserve);
        out.push(mu_eff * f.normal + f.tangential - reserve);
        out.push(f.normal - min_normal);
    }
}

/// The step-to-step (Poincaré) map of the NMPC's periodic orbit, sampled at the window's end and
/// linearised once at construction, with the Riccati value of the window-end state that
/// [`NmpcVariant::AcrossImpact`] adds as a terminal cost. All states are reduced, `x = (q, q')`.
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
    /// Walks the window-only NMPC `helper` from the nominal start for `params.impact_orbit_steps`
    /// gait steps, takes its last window as the periodic orbit and linearises about it.
    fn build(sys: &Biped, helper: &mut Nmpc, params: &NmpcParams) -> Result<Self, BipedError> {
        let (window, orbit_window_end) = walk_to_orbit(sys, helper, params)?;
        let orbit_window_start = window[0].0.clone();
        let (window_map, window_input) = linearise_window(sys, helper, params, &window)?;
        let impact_map = linearise_impact(sys, params, &orbit_window_end)?;
        let (stage_hessian, stage_gradient) = later_window_cost(sys, helper, params, &orbit_window_end);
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
fn not_walking(why: &str) -> BipedError {
    BipedError::InvalidParameter {
        name: "variant",
        reason: format!("the window-only NMPC must walk from the nominal start to find the periodic orbit: {why}"),
    }
}

/// The last window of `params.impact_orbit_steps` gait steps of the window-only NMPC `helper` from
/// the nominal start: each interval's start state and action, and the window-end state.
#[allow(clippy::type_complexity)]
fn walk_to_orbit(sys: &Biped, helper: &mut Nmpc, params: &NmpcParams) -> Result<(Vec<(BipedState, Vec<f64>)>, BipedState), BipedError> {
    let mut s = sys.nominal_start();
    let mut window: Vec<(BipedState, Vec<f64>)> = Vec::new();
    for _ in 0..params.impact_orbit_steps {
        window.clear();
        while let Phase::Window { .. } = s.phase {
            let action = helper.decide(sys, &s)?.action;
            let d = decode_action(sys.model(), params.mode, &action)?;
            let out = ds_interval(sys, &s, &DsAction { thrust: &d.thrust, hip_torque: d.hip_torque }, None)?;
            if out.termination.is_some() {
                return Err(not_walking("a window terminated"));
            }
            window.push((s, action));
            s = out.state;
        }
        let ss = single_support(sys, &s, None)?;
        if ss.termination.is_some() {
            return Err(not_walking("a single support terminated"));
        }
        if window.len() == sys.settings().window_intervals as usize {
            // Keep the window-end state of the last window: `s` becomes the next window's start.
            window.push((s.clone(), Vec::new()));
        }
        s = ss.state;
    }
    let (orbit_window_end, _) = window.pop().ok_or_else(|| not_walking("no window recorded"))?;
    if window.is_empty() {
        return Err(not_walking("no window recorded"));
    }
    Ok((window, orbit_window_end))
}

/// The window's maps about the orbit: `A_w = A_{W-1} ... A_0` and block `j` of
/// `B_w = A_{W-1} ... A_{j+1} B_j`.
fn linearise_window(
    sys: &Biped,
    helper: &Nmpc,
    params: &NmpcParams,
    window: &[(BipedState, Vec<f64>)],
) -> Result<(Matrix6, DMatrix<f64>), BipedError> {
    let m = params.mode.dim(sys.model());
    let mut window_map = Matrix6::identity();
    let mut window_input = DMatrix::<f64>::zeros(6, window.len() * m);
    for (j, (state, action)) in window.iter().enumerate() {
        let values = helper.evaluate(sys, state, action)?.ok_or_else(|| not_walking("the orbit's window does not evaluate"))?;
        let jac = helper.jacobians(sys, state, action, &values)?.ok_or_else(|| not_walking("a perturbed orbit interval terminated"))?;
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
/// weight: its Hessian `E' W E` and half gradient `E' W e*`.
fn later_window_cost(sys: &Biped, helper: &Nmpc, params: &NmpcParams, orbit_window_end: &BipedState) -> (Matrix6, Vector6) {
    let x_end = reduced(orbit_window_end);
    let (e_orbit, e_jac) = helper.reference_error(sys, &x_end, &x_end, 1.0);
    let e_orbit = e_orbit + Vector6::new(0.0, 0.0, 0.0, helper.speed_offset, 0.0, 0.0); // the metric: no offset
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

/// The NMPC baseline policy. Holds the previous plan between calls (warm start of the
/// real-time iteration); everything else is in `&Biped`.
#[derive(Clone, Debug)]
pub struct Nmpc {
    /// Parameters.
    pub params: NmpcParams,
    /// Plan over the rest of the window (normalised actions, one row per interval).
    plan: Vec<Vec<f64>>,
    /// Window the plan belongs to: (gait step, window start in ns) and its post-impact state.
    window: Option<((u32, u64), Vector6)>,
    /// Last applied action, for the increment penalty.
    last_action: Vec<f64>,
    /// Plan used for the first interval of a window before any QP was solved.
    initial_guess: Vec<f64>,
    /// First action of the previous window: the warm start of the next window's plan.
    previous_window_first: Option<Vec<f64>>,
    /// Jacobians by absolute interval of the window, from the latest decision that computed them
    /// (the previous window's serve the next window's start: the gait is periodic).
    jacobian_cache: Vec<Option<IntervalJacobians>>,
    /// Adapted window-end phase-velocity offset `Delta` [rad/s] (see `speed_adaptation_gain`).
    speed_offset: f64,
    /// Stance velocity `q1'` of the nominal start, the post-impact speed the adaptation aims at [rad/s].
    nominal_post_impact_speed: f64,
    /// The step-to-step model of [`NmpcVariant::AcrossImpact`] (absent for the window-only NMPC).
    step_to_step: Option<Box<StepToStepModel>>,
}

impl Nmpc {
    /// Builds the NMPC for `sys`. The first window's plan starts from the default thrust law's
    /// level at the nominal start (then every window starts from the previous window's first action).
    /// [`NmpcVariant::AcrossImpact`] also walks the window-only NMPC onto its periodic orbit and
    /// linearises the step-to-step map about it ([`StepToStepModel`]); it fails if that walk does.
    pub fn new(sys: &Biped, params: NmpcParams) -> Result<Self, BipedError> {
        params.validate()?;
        let step_to_step = match params.variant {
            NmpcVariant::WindowOnly => None,
            NmpcVariant::AcrossImpact => {
                let mut helper = Self::new(sys, NmpcParams { variant: NmpcVariant::WindowOnly, ..params.clone() })?;
                Some(Box::new(StepToStepModel::build(sys, &mut helper, &params)?))
            }
        };
        let level = VelocityRecoveryThrust::default().level(sys, &sys.nominal_start())?;
        let thrust: Vec<f64> = sys.model().thrusters.iter().map(|t| level * t.max_thrust).collect();
        let m = params.mode.dim(sys.model());
        let mut guess = vec![0.0; m];
        for (i, g) in guess.iter_mut().enumerate().take(sys.model().thrusters.len()) {
            *g = normalise_thrust(sys.model(), i, thrust[i]);
        }
        Ok(Self {
            params,
            plan: Vec::new(),
            window: None,
            last_action: guess.clone(),
            initial_guess: guess,
            previous_window_first: None,
            jacobian_cache: Vec::new(),
            speed_offset: 0.0,
            nominal_post_impact_speed: sys.nominal_start().qde[0],
            step_to_step,
        })
    }

    /// The step-to-step model of [`NmpcVariant::AcrossImpact`] (`None` for the window-only NMPC).
    pub fn step_to_step(&self) -> Option<&StepToStepModel> {
        self.step_to_step.as_deref()
    }

    /// Forgets the plan (call at episode start).
    pub fn reset(&mut self) {
        self.plan.clear();
        self.window = None;
        self.last_action = self.initial_guess.clone();
        self.previous_window_first = None;
        self.jacobian_cache.clear();
        self.speed_offset = 0.0;
    }

    /// Runs one interval of the env's DS transition; `None` if the rollout would terminate.
    fn evaluate(&self, sys: &Biped, state: &BipedState, action: &[f64]) -> Result<Option<IntervalValues>, BipedError> {
        evaluate_interval(&self.params, sys, state, action)
    }

    /// Forward-difference Jacobians of [`Self::evaluate`] about `(state, action)`; `None` if a
    /// perturbed interval terminates.
    fn jacobians(
        &self,
        sys: &Biped,
        state: &BipedState,
        action: &[f64],
        base: &IntervalValues,
    ) -> Result<Option<IntervalJacobians>, BipedError> {
        let eps = self.params.fd_step;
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
            let Some(v) = self.evaluate(sys, &displaced(sys, state, &dx), action)? else { return Ok(None) };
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
            let Some(v) = self.evaluate(sys, state, &a)? else { return Ok(None) };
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

    /// Output coordinates `e(x) = (0, y2, y3, q1' - q1'_nominal(theta), y2', y3')` of a reduced state.
    fn output_coordinates(sys: &Biped, x: &Vector6) -> Vector6 {
        let q = Vector3::new(x[0], x[1], x[2]);
        let qd = Vector3::new(x[3], x[4], x[5]);
        let out = output_error(sys.gait(), &q, &qd);
        // Undefined off the orbit's table: no pull either way.
        let dq1 = sys.orbit().phase_velocity_error(out.theta, x[3]);
        Vector6::new(0.0, out.y[0], out.y[1], if dq1.is_finite() { dq1 } else { 0.0 }, out.y_dot[0], out.y_dot[1])
    }

    /// Deviation `e(x) - r` from the reference `r = (1 - fraction) e(x_window) + fraction Delta` (`Delta`
    /// on the phase-velocity entry only) and its Jacobian in `x` (central differences).
    fn reference_error(&self, sys: &Biped, x: &Vector6, x_window: &Vector6, fraction: f64) -> (Vector6, Matrix6) {
        let e = Self::output_coordinates(sys, x);
        let mut r = (1.0 - fraction) * Self::output_coordinates(sys, x_window);
        r[3] += fraction * self.speed_offset;
        let h = 1e-6;
        let mut jac = Matrix6::zeros();
        for i in 0..6 {
            let mut d = Vector6::zeros();
            d[i] = h;
            jac.set_column(i, &((Self::output_coordinates(sys, &(x + d)) - Self::output_coordinates(sys, &(x - d))) / (2.0 * h)));
        }
        (e - r, jac)
    }

    /// Adds `weight_thrust_spread * sum_i (l_i - mean(l))^2` per interval to the (half-scaled) QP
    /// cost `z' P z / 2 + q' z`, with `l_i = F_i / F_max,i` the level of thruster `i`, affine in its
    /// normalised entry: `l_i = c_i + g_i a_i`. With `C = I - 1 1' / k` (k thrusters; `C^2 = C`) the
    /// term is `w (c + G a)' C (c + G a)`. Nothing to add for one thruster (`C = 0`).
    fn add_thrust_spread_cost(&self, sys: &Biped, intervals: usize, width: usize, p: &mut DMatrix<f64>, q: &mut DVector<f64>) {
        let thrusters = &sys.model().thrusters;
        let k = thrusters.len();
        let w = self.params.weight_thrust_spread;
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
            let level: Vec<f64> = (0..k).map(|i| offset[i] + gain[i] * self.plan[j][i]).collect();
            for i in 0..k {
                let deviation: f64 = (0..k).map(|c| spread(i, c) * level[c]).sum();
                q[j * width + i] += w * gain[i] * deviation;
                for c in 0..k {
                    p[(j * width + i, j * width + c)] += w * gain[i] * spread(i, c) * gain[c];
                }
            }
        }
    }

    /// Decides the normalised action for the DS interval starting at `state` (which must be in
    /// the window). Never fails on a solver problem: it falls back to the shifted previous plan.
    ///
    /// One real-time iteration: prepare the plan (a new window's warm start, else the shifted
    /// plan), roll it out with its Jacobians, condense the QP about it, solve, and step the plan.
    pub fn decide(&mut self, sys: &Biped, state: &BipedState) -> Result<NmpcDecision, BipedError> {
        let t0 = Instant::now();
        let Phase::Window { interval } = state.phase else {
            return Err(BipedError::WrongPhase("the NMPC acts inside the DS window".into()));
        };
        let k = interval as usize;
        let horizon = self.prepare_plan(sys, state, k)?;
        let (values, jacobians) = self.roll_out_plan(sys, state, k, horizon)?;
        if values.is_empty() {
            return Ok(self.fallback("plan infeasible at the first interval", t0));
        }
        let qp = self.build_qp(sys, k, &values, &jacobians)?;
        let (solver, qp_time) = match self.solve_qp(&qp)? {
            Ok(solved) => solved,
            Err(setup) => return Ok(self.fallback(&setup, t0)),
        };
        let solution = &solver.solution;
        if !matches!(solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved) || solution.x.iter().any(|v| !v.is_finite()) {
            let mut d = self.fallback(&format!("{:?}", solution.status), t0);
            d.qp_time = qp_time;
            d.qp_variables = qp.q.len();
            d.qp_constraints = qp.g_rows.len();
            d.iterations = solution.iterations;
            return Ok(d);
        }
        let action = self.step_plan(&solution.x, values.len(), self.params.mode.dim(sys.model()), k);
        Ok(NmpcDecision {
            action,
            status: format!("{:?}", solution.status),
            fallback: false,
            solve_time: t0.elapsed().as_secs_f64(),
            qp_time,
            qp_variables: qp.q.len(),
            qp_constraints: qp.g_rows.len(),
            iterations: solution.iterations,
        })
    }

    /// The label of `state` (inside the window) independent of any history: this NMPC's problem
    /// posed at `state` alone and solved to convergence. Call on a fresh or [`Nmpc::reset`] NMPC:
    /// the window starts at `state` (the reference anchored there, no speed offset adapted), the
    /// plan cold-starts from the initial guess, the increment cost is taken about
    /// `previous_action` (the env's last applied action), and the QP step is repeated at `state`,
    /// each about the plan the previous one left, with fresh Jacobians, until the plan moves by at
    /// most `convergence.tolerance`.
    pub fn converged_label(
        &mut self,
        sys: &Biped,
        state: &BipedState,
        previous_action: &[f64],
        convergence: &LabelConvergence,
    ) -> Result<NmpcLabel, BipedError> {
        let Phase::Window { interval } = state.phase else {
            return Err(BipedError::WrongPhase("the NMPC acts inside the DS window".into()));
        };
        let m = self.params.mode.dim(sys.model());
        if previous_action.len() != m {
            return Err(BipedError::WrongLength { what: "previous action", expected: m, got: previous_action.len() });
        }
        let k = interval as usize;
        let horizon = self.prepare_plan(sys, state, k)?;
        let total = sys.settings().window_intervals as usize;
        let mut label = NmpcLabel { action: self.plan[0].clone(), iterations: 0, converged: false, last_change: f64::INFINITY };
        while label.iterations < convergence.max_iterations {
            self.last_action = previous_action.to_vec();
            self.jacobian_cache = vec![None; total];
            let (values, jacobians) = self.roll_out_plan(sys, state, k, horizon)?;
            if values.is_empty() {
                break;
            }
            let qp = self.build_qp(sys, k, &values, &jacobians)?;
            let Ok((solver, _)) = self.solve_qp(&qp)? else { break };
            let solution = &solver.solution;
            if !matches!(solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved) || solution.x.iter().any(|v| !v.is_finite()) {
                break;
            }
            let before = self.plan.clone();
            label.action = self.step_plan(&solution.x, values.len(), m, k);
            label.iterations += 1;
            label.last_change =
                self.plan.iter().zip(&before).flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs())).fold(0.0, f64::max);
            if label.last_change <= convergence.tolerance {
                label.converged = true;
                break;
            }
        }
        Ok(label)
    }

    /// Makes the plan cover the horizon from interval `k` of the window `state` is in: a new
    /// window anchors a fresh plan ([`Self::start_window`]), otherwise the plan drops its head (the
    /// interval just applied); the tail is padded with its last action. Returns the horizon
    /// [intervals].
    fn prepare_plan(&mut self, sys: &Biped, state: &BipedState, k: usize) -> Result<usize, BipedError> {
        let total = sys.settings().window_intervals as usize;
        let remaining = total - k;
        let horizon = self.params.horizon.map_or(remaining, |h| h.min(remaining));
        let key = state.window_key(sys.settings().ds_interval).expect("inside the window");
        if self.window.map(|w| w.0) != Some(key) {
            self.start_window(sys, state, key, remaining)?;
        } else if !self.plan.is_empty() {
            // Shift: the head was applied in the previous interval.
            self.plan.remove(0);
        }
        self.jacobian_cache.resize(total, None);
        while self.plan.len() < horizon {
            let last = self.plan.last().cloned().unwrap_or_else(|| self.initial_guess.clone());
            self.plan.push(last);
        }
        Ok(horizon)
    }

    /// A new window (`key`) starts at `state`: the window-end speed offset adapts to the
    /// post-impact speed (after the first window), the post-impact state anchors the reference,
    /// and the `remaining` intervals start from the previous window's first action (the first
    /// window: the initial guess, with the built-in law's hip torques in full mode).
    fn start_window(&mut self, sys: &Biped, state: &BipedState, key: (u32, u64), remaining: usize) -> Result<(), BipedError> {
        // The post-impact state anchors the reference; warm start from the previous window.
        if self.window.is_some() {
            let deficit = self.nominal_post_impact_speed - state.qde[0];
            let bound = self.params.max_speed_offset;
            self.speed_offset = (self.speed_offset + self.params.speed_adaptation_gain * deficit).clamp(-bound, bound);
        }
        self.window = Some((key, reduced(state)));
        let mut guess = self.previous_window_first.clone().unwrap_or_else(|| self.initial_guess.clone());
        if self.params.mode == ActionMode::Full && self.previous_window_first.is_none() {
            let thrust = decode_action(sys.model(), ActionMode::Thrust, &guess[..sys.model().thrusters.len()])?.thrust;
            let (_, torque) = window_forces(sys, state, &DsAction { thrust: &thrust, hip_torque: HipTorque::Builtin })?;
            let n = sys.model().thrusters.len();
            guess[n] = (torque[0] / sys.model().torque_limit).clamp(-1.0, 1.0);
            guess[n + 1] = (torque[1] / sys.model().torque_limit).clamp(-1.0, 1.0);
        }
        self.plan = vec![guess; remaining];
        Ok(())
    }

    /// The nominal rollout along the plan from `state` (interval `k`) over `horizon` intervals:
    /// each interval's values and Jacobians, fresh for the first `fresh_jacobians` intervals and
    /// cached by absolute interval behind them. Stops before the first interval that (or whose
    /// perturbed rollout) terminates.
    fn roll_out_plan(
        &mut self,
        sys: &Biped,
        state: &BipedState,
        k: usize,
        horizon: usize,
    ) -> Result<(Vec<IntervalValues>, Vec<IntervalJacobians>), BipedError> {
        let mut values: Vec<IntervalValues> = Vec::with_capacity(horizon);
        let mut jacobians: Vec<IntervalJacobians> = Vec::with_capacity(horizon);
        let mut s = state.clone();
        for j in 0..horizon {
            let Some(v) = self.evaluate(sys, &s, &self.plan[j])? else { break };
            let cached = self.jacobian_cache[k + j]
                .as_ref()
                .filter(|c| j >= self.params.fresh_jacobians && c.end_x.len() == v.end.len() && c.start_x.len() == v.start.len());
            let jac = match cached {
                Some(c) => c.clone(),
                None => match self.jacobians(sys, &s, &self.plan[j], &v)? {
                    Some(jac) => {
                        self.jacobian_cache[k + j] = Some(jac.clone());
                        jac
                    }
                    None => break,
                },
            };
            s = v.next.clone();
            values.push(v);
            jacobians.push(jac);
        }
        Ok((values, jacobians))
    }

    /// The decision without a QP step: the plan's head (the shifted previous plan), flagged, with
    /// `status` saying why.
    fn fallback(&mut self, status: &str, t0: Instant) -> NmpcDecision {
        let action = self.plan.first().cloned().unwrap_or_else(|| self.initial_guess.clone());
        self.last_action = action.clone();
        NmpcDecision {
            action,
            status: status.into(),
            fallback: true,
            solve_time: t0.elapsed().as_secs_f64(),
            qp_time: 0.0,
            qp_variables: 0,
            qp_constraints: 0,
            iterations: 0,
        }
    }

    /// The condensed QP about the rolled-out plan (interval `k` on, `values` and `jacobians` of each
    /// interval): the cost (tracking, across-impact value, increments and effort, thrust spread) and
    /// the inequalities (input box, force margins, state box, hand-off at the window's end), the
    /// rows no admissible step can violate dropped.
    fn build_qp(
        &self,
        sys: &Biped,
        k: usize,
        values: &[IntervalValues],
        jacobians: &[IntervalJacobians],
    ) -> Result<CondensedQp, BipedError> {
        let m = self.params.mode.dim(sys.model());
        let n = values.len();
        let reaches_window_end = k + n == sys.settings().window_intervals as usize;
        let phi = condensed_prediction(jacobians, m);
        let (mut p, mut q) = self.tracking_cost(sys, k, values, &phi);
        if reaches_window_end {
            self.add_across_impact_cost(values, &phi, &mut p, &mut q);
        }
        self.add_input_cost(n, m, &mut p, &mut q);
        self.add_thrust_spread_cost(sys, n, m, &mut p, &mut q);
        let (mut g_rows, mut h) = self.input_box_rows(n, m);
        self.add_margin_and_state_rows(values, jacobians, &phi, m, &mut g_rows, &mut h);
        if reaches_window_end {
            self.add_handoff_rows(sys, &values[n - 1].next, &phi[n], &mut g_rows, &mut h)?;
        }
        let (g_rows, h) = drop_redundant_rows(g_rows, h, n * m);
        Ok(CondensedQp { p, q, g_rows, h })
    }

    /// Tracking cost `sum_j (e(x_j) - r_j)' Q_j (e(x_j) - r_j)` of the predicted states, linearised
    /// in the step `z`: `(P, q)` of the half-scaled QP cost `z' P z / 2 + q' z`.
    fn tracking_cost(&self, sys: &Biped, k: usize, values: &[IntervalValues], phi: &[DMatrix<f64>]) -> (DMatrix<f64>, DVector<f64>) {
        let total = sys.settings().window_intervals as usize;
        let nz = phi[0].ncols();
        let x_window = self.window.expect("set by prepare_plan").1;
        let mut p = DMatrix::<f64>::zeros(nz, nz);
        let mut q = DVector::<f64>::zeros(nz);
        let (wy, wp, wr) = (self.params.weight_output, self.params.weight_phase_velocity, self.params.weight_output_rate);
        let weights = Vector6::new(0.0, wy, wy, wp, wr, wr);
        for (j, value) in values.iter().enumerate() {
            let absolute = k + j + 1; // interval index reached after step j
            let fraction = absolute as f64 / total as f64;
            let factor = if absolute == total { self.params.terminal_factor } else { self.params.path_factor };
            let (err, de) = self.reference_error(sys, &value.x_next, &x_window, fraction);
            let dez = DMatrix::from_iterator(6, 6, de.iter().cloned()) * &phi[j + 1];
            let w = DMatrix::from_diagonal(&DVector::from_iterator(6, weights.iter().map(|w| factor * w)));
            let wdez = &w * &dez;
            p += dez.transpose() * &wdez;
            q += wdez.transpose() * DVector::from_iterator(6, err.iter().cloned());
        }
        (p, q)
    }

    /// Across the impact ([`NmpcVariant::AcrossImpact`], horizon to the window's end): the
    /// step-to-step value of the predicted window-end state, `V(x_end)` with
    /// `x_end = x_bar + Phi_n z` (the half-scaled form the QP takes).
    fn add_across_impact_cost(&self, values: &[IntervalValues], phi: &[DMatrix<f64>], p: &mut DMatrix<f64>, q: &mut DVector<f64>) {
        let Some(model) = self.step_to_step.as_deref() else { return };
        let n = values.len();
        let d0 = values[n - 1].x_next - reduced(&model.orbit_window_end);
        let hess = DMatrix::from_iterator(6, 6, model.value_hessian.iter().cloned());
        let lin = DVector::from_iterator(6, (model.value_hessian * d0 + model.value_gradient).iter().cloned());
        let ph = &phi[n];
        *p += ph.transpose() * (&hess * ph);
        *q += ph.transpose() * lin;
    }

    /// Increment and effort cost `sum_j wi |a_j - a_{j-1}|^2 + we |a_j|^2` of the `n` planned
    /// actions (`m` entries each) with `a = a_bar + z`, `a_{-1}` the applied action (fixed).
    fn add_input_cost(&self, n: usize, m: usize, p: &mut DMatrix<f64>, q: &mut DVector<f64>) {
        let (wi, we) = (self.params.weight_increment, self.params.weight_effort);
        for j in 0..n {
            for c in 0..m {
                let i = j * m + c;
                let a_bar = self.plan[j][c];
                let prev_bar = if j == 0 { self.last_action[c] } else { self.plan[j - 1][c] };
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

    /// The input box `-1 <= a_bar + z <= 1`, rows `2i` and `2i + 1` bounding `z_i` above and below
    /// (the first rows of `G z <= h`; [`drop_redundant_rows`] reads the box from them).
    fn input_box_rows(&self, n: usize, m: usize) -> (Vec<DVector<f64>>, Vec<f64>) {
        let nz = n * m;
        let mut g_rows: Vec<DVector<f64>> = Vec::new();
        let mut h: Vec<f64> = Vec::new();
        for j in 0..n {
            for c in 0..m {
                let mut e = DVector::zeros(nz);
                e[j * m + c] = 1.0;
                h.push(1.0 - self.plan[j][c]);
                g_rows.push(e.clone());
                h.push(1.0 + self.plan[j][c]);
                g_rows.push(-e);
            }
        }
        (g_rows, h)
    }

    /// Per interval: its force margins at its start and end, linearised in the predicted state and
    /// its action, and the state box on the predicted state after it.
    fn add_margin_and_state_rows(
        &self,
        values: &[IntervalValues],
        jacobians: &[IntervalJacobians],
        phi: &[DMatrix<f64>],
        m: usize,
        g_rows: &mut Vec<DVector<f64>>,
        h: &mut Vec<f64>,
    ) {
        for (j, (value, jac)) in values.iter().zip(jacobians).enumerate() {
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
                let bound = if a < 3 { self.params.max_angle } else { self.params.max_velocity };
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
    /// the predicted final state `end`, linearised in that state (`phi_end` its prediction), are
    /// constrained like the others. Single support starts from the law the window runs, held to
    /// its own torque limit (which may be below the window's, the ERG presets).
    fn add_handoff_rows(
        &self,
        sys: &Biped,
        end: &BipedState,
        phi_end: &DMatrix<f64>,
        g_rows: &mut Vec<DVector<f64>>,
        h: &mut Vec<f64>,
    ) -> Result<(), BipedError> {
        let mu_eff = (1.0 - self.params.friction_backoff) * sys.model().friction;
        let nmin = self.params.min_normal_force;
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
            dx[i] = self.params.fd_step;
            let m = handoff(&displaced(sys, end, &dx))?;
            if m.len() == base.len() {
                for (g, (a, b)) in grads.iter_mut().zip(m.iter().zip(&base)) {
                    g[i] = (a - b) / self.params.fd_step;
                }
            }
        }
        for (value, gx) in base.iter().zip(&grads) {
            g_rows.push(-(phi_end.transpose() * DVector::from_iterator(6, gx.iter().cloned())));
            h.push(*value);
        }
        Ok(())
    }

    /// Sets up and runs Clarabel on `qp` within the time and iteration budget; returns the solver
    /// (its solution) and the solve time [s]. `Ok(Err(status))`: the solver could not be set up.
    fn solve_qp(&self, qp: &CondensedQp) -> Result<Result<(DefaultSolver, f64), String>, BipedError> {
        let nz = qp.q.len();
        let rows = qp.g_rows.len();
        let mut g_dense = vec![vec![0.0; nz]; rows];
        for (i, r) in qp.g_rows.iter().enumerate() {
            for c in 0..nz {
                g_dense[i][c] = r[c];
            }
        }
        let mut p_upper = vec![vec![0.0; nz]; nz];
        for (i, row) in p_upper.iter_mut().enumerate() {
            for (c, entry) in row.iter_mut().enumerate().skip(i) {
                *entry = 0.5 * (qp.p[(i, c)] + qp.p[(c, i)]);
            }
        }
        let p_csc = CscMatrix::from(&p_upper);
        let g_csc = CscMatrix::from(&g_dense);
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .time_limit(self.params.time_limit)
            .max_iter(self.params.max_iterations)
            .iterative_refinement_enable(self.params.iterative_refinement)
            .equilibrate_enable(self.params.equilibration_iterations > 0)
            .equilibrate_max_iter(self.params.equilibration_iterations)
            .build()
            .map_err(|e| BipedError::InvalidParameter { name: "nmpc", reason: format!("clarabel settings: {e:?}") })?;
        let cones = [NonnegativeConeT(rows)];
        let tq = Instant::now();
        let mut solver = match DefaultSolver::new(&p_csc, qp.q.as_slice(), &g_csc, &qp.h, &cones, settings) {
            Ok(s) => s,
            Err(e) => return Ok(Err(format!("clarabel setup: {e:?}"))),
        };
        solver.solve();
        Ok(Ok((solver, tq.elapsed().as_secs_f64())))
    }

    /// Steps the plan's first `n` intervals (`m` actions each) by the QP solution `z` (clipped to
    /// the box) and returns its head, the action to apply (kept for the increment cost; the warm
    /// start of the next window when `k == 0`).
    fn step_plan(&mut self, z: &[f64], n: usize, m: usize, k: usize) -> Vec<f64> {
        for j in 0..n {
            for c in 0..m {
                self.plan[j][c] = (self.plan[j][c] + z[j * m + c]).clamp(-1.0, 1.0);
            }
        }
        let action = self.plan[0].clone();
        self.last_action = action.clone();
        if k == 0 {
            self.previous_window_first = Some(action.clone());
        }
        action
    }
}

/// The condensed QP of one decision: `min z' P z / 2 + q' z` subject to `G z <= h`, `z` the step of
/// the plan's normalised actions, interval by interval, over the rolled-out horizon.
struct CondensedQp {
    p: DMatrix<f64>,
    q: DVector<f64>,
    /// Rows of `G`: the input box first, then the kept force-margin, state-box and hand-off rows.
    g_rows: Vec<DVector<f64>>,
    h: Vec<f64>,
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

/// Drops the rows of `G z <= h` (after the `2 nz` input-box rows, which are kept) that no input in
/// the box `[lo, hi]` can violate: `max g.z = sum_i max(g_i lo_i, g_i hi_i) <= h`. Exact, not an
/// approximation, and it removes most of the state-box and far-from-active force rows.
fn drop_redundant_rows(g_rows: Vec<DVector<f64>>, h: Vec<f64>, nz: usize) -> (Vec<DVector<f64>>, Vec<f64>) {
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
    (kept_g, kept_h)
}

/// The NMPC as a [`ThrustLaw`](crate::sim::hybrid::ThrustLaw) for [`simulate`](crate::sim::hybrid::simulate)
/// (thrust-only mode), recording every decision.
#[derive(Clone, Debug)]
pub struct NmpcThrustLaw {
    /// The controller.
    pub nmpc: Nmpc,
    /// Every decision taken, in order.
    pub decisions: Vec<NmpcDecision>,
}

impl NmpcThrustLaw {
    /// Wraps `nmpc`, which must be in [`ActionMode::Thrust`].
    pub fn new(nmpc: Nmpc) -> Result<Self, BipedError> {
        if nmpc.params.mode != ActionMode::Thrust {
            return Err(BipedError::InvalidParameter { name: "mode", reason: "a thrust law drives the thrusters only".into() });
        }
        Ok(Self { nmpc, decisions: Vec::new() })
    }
}

impl crate::sim::hybrid::ThrustLaw for NmpcThrustLaw {
    fn window_thrust(&mut self, sys: &Biped, state: &BipedState, out: &mut [f64]) -> Result<(), BipedError> {
        let decision = self.nmpc.decide(sys, state)?;
        let decoded = decode_action(sys.model(), ActionMode::Thrust, &decision.action)?;
        out.copy_from_slice(&decoded.thrust);
        self.decisions.push(decision);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    //! The NMPC with several thrusters: one decision variable per thruster, each within its own
    //! range, and walks with the pair preset.

    use super::*;
    use crate::env::{Env, EnvConfig, ThrustPhases, ThrusterSet};
    use crate::model::params::{BipedModel, Thruster, ThrusterPreset};
    use crate::sim::system::{Biped, SimSettings};
    use crate::{ControlParams, Gait, GovernorParams};

    /// The default system with `thrusters` in place of the paper's one.
    fn system_with(thrusters: Vec<Thruster>) -> Biped {
        Biped::with_parts(
            BipedModel { thrusters, ..Default::default() },
            Gait::default_gait(),
            ControlParams::default(),
            SimSettings::default(),
            GovernorParams::default(),
        )
        .unwrap()
    }

    fn pair() -> Biped {
        system_with(ThrusterPreset::Pair.thrusters(60.0))
    }

    /// Per thruster, the largest thrust any decision applied, from a walk of `steps` gait steps
    /// from the nominal start; every decision is checked to be finite, solved and within each
    /// thruster's own range.
    fn walk(sys: &Biped, mode: ActionMode, steps: u32) -> Vec<f64> {
        let n = sys.model().thrusters.len();
        let mut nmpc = Nmpc::new(sys, NmpcParams { mode, ..NmpcParams::default() }).unwrap();
        let mut peak = vec![0.0f64; n];
        let mut s = sys.nominal_start();
        for step in 0..steps {
            while let Phase::Window { .. } = s.phase {
                let d = nmpc.decide(sys, &s).unwrap();
                assert_eq!(d.action.len(), mode.dim(sys.model()));
                assert!(!d.fallback, "step {step}: {}", d.status);
                assert!(d.action.iter().all(|a| a.is_finite() && a.abs() <= 1.0), "{:?}", d.action);
                let decoded = decode_action(sys.model(), mode, &d.action).unwrap();
                for ((f, t), p) in decoded.thrust.iter().zip(&sys.model().thrusters).zip(peak.iter_mut()) {
                    assert!((t.min_thrust()..=t.max_thrust).contains(f), "thrust {f} outside [{}, {}]", t.min_thrust(), t.max_thrust);
                    *p = p.max(f.abs());
                }
                let out = ds_interval(sys, &s, &DsAction { thrust: &decoded.thrust, hip_torque: decoded.hip_torque }, None).unwrap();
                assert!(out.termination.is_none(), "step {step}: {:?}", out.termination);
                s = out.state;
            }
            let ss = single_support(sys, &s, None).unwrap();
            assert!(ss.termination.is_none() && ss.impact.is_some(), "step {step}: {:?}", ss.termination);
            s = ss.state;
        }
        peak
    }

    #[test]
    fn the_pair_walks_the_nominal_start_with_both_thrusters_in_both_modes() {
        let sys = pair();
        for mode in ActionMode::ALL {
            let peak = walk(&sys, mode, 6);
            // Both thrusters carry the window's thrust (the default law's level needs about a third
            // of the pair's range at the nominal start).
            assert!(peak.iter().all(|p| *p > 5.0), "{mode:?}: peak thrusts {peak:?}");
        }
    }

    #[test]
    fn each_thruster_has_its_own_variable_and_range_with_a_bidirectional_one() {
        // The paper's thruster plus a small bidirectional one along the forward normal, off the axis.
        let side = Thruster {
            mount_axial: 0.2,
            mount_normal: 0.05,
            direction: std::f64::consts::FRAC_PI_2,
            max_thrust: 10.0,
            bidirectional: true,
            ..Thruster::default()
        };
        let sys = system_with(vec![Thruster::default(), side]);
        let s = sys.nominal_start();
        for mode in ActionMode::ALL {
            let mut nmpc = Nmpc::new(&sys, NmpcParams { mode, ..NmpcParams::default() }).unwrap();
            let d = nmpc.decide(&sys, &s).unwrap();
            let window = sys.settings().window_intervals as usize;
            assert_eq!(d.qp_variables, window * mode.dim(sys.model()), "one variable per entry and interval");
            walk(&sys, mode, 4);
        }
        // A bidirectional thruster's normalised 0 is zero thrust, its range [-max, max].
        assert_eq!(normalise_thrust(sys.model(), 1, 0.0), 0.0);
        let decoded = decode_action(sys.model(), ActionMode::Thrust, &[-1.0, -1.0]).unwrap();
        assert_eq!(decoded.thrust, vec![0.0, -10.0]);
    }

    /// Two identical thrusters at one mount make the same net force in every split of the same
    /// total: the state cost is flat along the split, and the effort and increment terms, symmetric
    /// in the two, pick the even one. The allocation is finite, in range and solved.
    #[test]
    fn a_net_force_made_in_several_ways_is_allocated_finite_and_in_range() {
        let half = Thruster { max_thrust: 30.0, ..Thruster::default() };
        let sys = system_with(vec![half.clone(), half]);
        for mode in ActionMode::ALL {
            let mut nmpc = Nmpc::new(&sys, NmpcParams { mode, ..NmpcParams::default() }).unwrap();
            let mut s = sys.nominal_start();
            while let Phase::Window { .. } = s.phase {
                let d = nmpc.decide(&sys, &s).unwrap();
                assert!(!d.fallback, "{}", d.status);
                assert!(d.action.iter().all(|a| a.is_finite() && a.abs() <= 1.0), "{:?}", d.action);
                assert!((d.action[0] - d.action[1]).abs() < 1e-6, "uneven split {:?}", d.action);
                let decoded = decode_action(sys.model(), mode, &d.action).unwrap();
                s = ds_interval(&sys, &s, &DsAction { thrust: &decoded.thrust, hip_torque: decoded.hip_torque }, None).unwrap().state;
            }
        }
        // The pair too: in thrust mode the built-in torques cancel all the thrust does but along the
        // zero dynamics, so the state cost sees one combination of the two thrusts.
        let sys = pair();
        let mut nmpc = Nmpc::new(&sys, NmpcParams::default()).unwrap();
        let d = nmpc.decide(&sys, &sys.nominal_start()).unwrap();
        assert!(!d.fallback && d.action.iter().all(|a| a.is_finite() && a.abs() <= 1.0), "{d:?}");
    }

    /// With `thrust_phases="gait"` and its stance guard off the env's NMPC is a window
    /// controller: zero thrust on every thruster in single support.
    #[test]
    fn in_single_support_the_env_nmpc_without_its_guard_leaves_every_thruster_off() {
        for mode in ActionMode::ALL {
            let config = EnvConfig {
                thrusters: ThrusterSet::Preset(ThrusterPreset::Pair),
                thrust_phases: ThrustPhases::Gait,
                action_mode: mode,
                ..Default::default()
            };
            let mut env = Env::new(config, 0).unwrap();
            let mut obs = vec![0.0f32; env.spec().obs_dim()];
            env.reset(Some(0), &mut obs).unwrap();
            let mut single_support_decisions = 0;
            for _ in 0..40 {
                let d =
                    env.nmpc_decision_with(NmpcVariant::WindowOnly, crate::NmpcModel::Nominal, &crate::SingleSupportThrust::Off).unwrap();
                assert_eq!(d.action.len(), mode.dim(env.spec().sys.model()));
                if env.state().phase == Phase::SingleSupport {
                    single_support_decisions += 1;
                    let decoded = decode_action(env.spec().sys.model(), mode, &d.action).unwrap();
                    assert_eq!(decoded.thrust, vec![0.0, 0.0]);
                }
                let info = env.step(&d.action, &mut obs).unwrap();
                assert!(info.termination.is_none(), "{:?}", info.termination);
            }
            assert!(single_support_decisions > 0);
        }
    }
}
