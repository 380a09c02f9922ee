//! The NMPC's parameters ([`NmpcParams`]) with its presets, and what its prediction sees beyond
//! the window ([`NmpcVariant`]).

use crate::error::BipedError;
use crate::policies::action::ActionMode;
use crate::sim::system::Biped;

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
    /// interval \[1\] (default: 10). Zero for one thruster. Why: where several splits of the thrust
    /// have the same predicted effect (the pair in thrust mode, where the built-in torques cancel
    /// all the thrust does but along the zero dynamics), the state cost is flat along the split and
    /// the split drifts window to window until it slips; this term picks the default law's split
    /// (every thruster at one level of its range) unless the state cost or the constraints gain from
    /// another. docs/MODEL.md §17.
    pub weight_thrust_spread: f64,
    /// Smallest admissible normal force at a foot in contact \[N\] (default: 1.0).
    pub min_normal_force: f64,
    /// Fraction of the friction cone kept in reserve for linearisation error (default: 0.05).
    pub friction_backoff: f64,
    /// Friction margin `(1 - friction_backoff) mu lambda_N - |lambda_T|` kept at every foot force
    /// constrained in the window's intervals (not the hand-off rows), on top of the backoff \[N\]
    /// (default: 0). [`NmpcParams::across_impact`] sets it so that the variant does not buy its
    /// lower invariance error with friction margin.
    pub friction_reserve: f64,
    /// Bound on predicted joint angles \[rad\] (default: 1.5).
    pub max_angle: f64,
    /// Bound on predicted joint velocities [rad/s] (default: 30).
    pub max_velocity: f64,
    /// Forward-difference step on states and normalised inputs (default: 1e-6).
    pub fd_step: f64,
    /// Wall-time budget per QP \[s\]; past it the decision falls back to the plan (default: infinite,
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
    /// Gain of the step-to-step adaptation of the window-end phase-velocity target \[1\] (default: 0,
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
    /// ([`StepToStepModel`](super::StepToStepModel)), as an extra quadratic terminal cost.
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

    pub(super) fn validate(&self) -> Result<(), BipedError> {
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
