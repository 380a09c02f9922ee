//! The env's rewards and its per-step report: [`StepInfo`], its keys (defined once, in
//! [`StepInfo::entries`]), the reward terms and the bounded figures behind them.

use crate::control::invariance::{InvarianceError, INVARIANCE_TIME_SCALE};
use crate::env::config::EnvConfig;
use crate::env::observation::bounded_phase_velocity_error;
use crate::physics::friction::backed_off_friction;
use crate::sim::record::TerminationReason;

/// Cap of the squared invariance error in the reward [rad^2].
pub const INVARIANCE_CAP: f64 = 1.0;

/// What one env step reports besides the observation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepInfo {
    /// Total reward.
    pub reward: f64,
    /// Weighted invariance term (non-zero only at a window end).
    pub reward_invariance: f64,
    /// Weighted friction term.
    pub reward_friction: f64,
    /// Weighted thrust-effort term.
    pub reward_thrust: f64,
    /// Step bonus.
    pub reward_step: f64,
    /// Termination penalty (non-zero only in the step that terminates).
    pub reward_termination: f64,
    /// Speed-tracking penalty (non-zero only in a step that completes a gait step).
    pub reward_speed: f64,
    /// The episode ended in a failure.
    pub terminated: bool,
    /// The episode reached `max_gait_steps`.
    pub truncated: bool,
    /// Why the episode failed.
    pub termination: Option<TerminationReason>,
    /// Ground force on the stance foot at the end of the DS interval `(tangential, normal)` \[N\].
    pub stance_force: [f64; 2],
    /// Ground force on the rear foot at the end of the DS interval \[N\] (zero when not in contact).
    pub rear_force: [f64; 2],
    /// The rear foot was on the ground at the end of the DS interval.
    pub rear_contact: bool,
    /// Smallest friction margin `mu N - |T|` over the feet in contact during the step \[N\].
    pub min_friction_margin: f64,
    /// Smallest stance normal force during the DS interval \[N\].
    pub min_stance_normal: f64,
    /// Horizontal impulse of the push in this step's single support [N s] (0: none).
    pub push: f64,
    /// The window ended in this step (and single support ran).
    pub window_end: bool,
    /// Invariance error at the window end (0 when `window_end` is false).
    pub invariance_error: f64,
    /// Output part of the invariance error at the window end, `sqrt(|y|^2 + (t_s |y'|)^2)` \[rad\]
    /// (0 when `window_end` is false).
    pub invariance_output_error: f64,
    /// Phase-velocity part at the window end, `q1' - q1'_nominal(theta)` [rad/s] (0 when
    /// `window_end` is false; +-[`VELOCITY_BOUND`](crate::env::observation::VELOCITY_BOUND) where the nominal orbit is undefined).
    pub phase_velocity_error: f64,
    /// Mean hip speed of the gait step completed in this env step [m/s] (0 when none was).
    pub gait_step_speed: f64,
    /// Forward displacement of the hip in this env step \[m\].
    pub hip_advance: f64,
    /// Mechanical work of the hip motors in this env step \[J\] (`|u q'|` integrated).
    pub hip_work: f64,
    /// Energy the thrusters drew in this env step by their power model \[J\] (`Thruster::power`).
    pub thrust_energy: f64,
    /// Completed gait steps in the episode.
    pub gait_steps: u32,
    /// A gait step was completed in this env step.
    pub step_completed: bool,
    /// Simulated time \[s\].
    pub time: f64,
    /// Applied thrust of each thruster \[N\].
    pub thrust: Vec<f64>,
    /// The residual shield (`residual.shield`) applied the reference's input (the stance guard's
    /// thrust, the NMPC's inputs in the window) in place of the corrected one.
    pub shielded: bool,
}

/// The value of one [`StepInfo`] key.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum InfoValue<'a> {
    /// A real number.
    Real(f64),
    /// A flag.
    Flag(bool),
    /// A count.
    Count(u32),
    /// A ground force `(tangential, normal)` \[N\].
    Force([f64; 2]),
    /// One value per thruster \[N\].
    PerThruster(&'a [f64]),
}

/// Number of [`StepInfo::entries`].
pub const INFO_LEN: usize = 25;

impl StepInfo {
    /// Every key of the info with its value, in the order the env reports them (besides
    /// `termination_reason`, present only in a step that terminated, and the reward itself). The
    /// one list of the info's keys: the single env's dict, the vector env's arrays and the Python
    /// package's key lists are built from it.
    pub fn entries(&self) -> [(&'static str, InfoValue<'_>); INFO_LEN] {
        use InfoValue::*;
        [
            ("reward_invariance", Real(self.reward_invariance)),
            ("reward_friction", Real(self.reward_friction)),
            ("reward_thrust", Real(self.reward_thrust)),
            ("reward_step", Real(self.reward_step)),
            ("reward_speed", Real(self.reward_speed)),
            ("reward_termination", Real(self.reward_termination)),
            ("stance_force", Force(self.stance_force)),
            ("rear_force", Force(self.rear_force)),
            ("rear_contact", Flag(self.rear_contact)),
            ("min_friction_margin", Real(self.min_friction_margin)),
            ("min_stance_normal", Real(self.min_stance_normal)),
            ("push", Real(self.push)),
            ("window_end", Flag(self.window_end)),
            ("invariance_error", Real(self.invariance_error)),
            ("invariance_output_error", Real(self.invariance_output_error)),
            ("phase_velocity_error", Real(self.phase_velocity_error)),
            ("gait_step_speed", Real(self.gait_step_speed)),
            ("hip_advance", Real(self.hip_advance)),
            ("hip_work", Real(self.hip_work)),
            ("thrust_energy", Real(self.thrust_energy)),
            ("gait_steps", Count(self.gait_steps)),
            ("step_completed", Flag(self.step_completed)),
            ("time", Real(self.time)),
            ("thrust", PerThruster(&self.thrust)),
            ("shielded", Flag(self.shielded)),
        ]
    }

    /// The keys of [`StepInfo::entries`], in order.
    pub fn keys() -> [&'static str; INFO_LEN] {
        StepInfo::default().entries().map(|(k, _)| k)
    }

    /// The window-end invariance figures of a state with error `e`: the squared invariance error
    /// (docs/MODEL.md §9) [rad^2], capped at [`INVARIANCE_CAP`] (also where the nominal orbit is
    /// undefined), and its two parts.
    pub(crate) fn record_invariance(&mut self, e: &InvarianceError) {
        self.invariance_error = if e.total.is_finite() { (e.total * e.total).min(INVARIANCE_CAP) } else { INVARIANCE_CAP };
        let ts = INVARIANCE_TIME_SCALE;
        let output = e.output.hypot(ts * e.output_rate);
        self.invariance_output_error = if output.is_finite() { output.min(INVARIANCE_CAP.sqrt()) } else { INVARIANCE_CAP.sqrt() };
        self.phase_velocity_error = bounded_phase_velocity_error(e.phase_velocity);
    }

    /// Fills in the reward terms and their sum from the step's figures, then bounds the reported
    /// force margins by the robot's weight `weight` [N] (docs/MODEL.md §15). `thrust_range`: each
    /// thruster's `(min, max)` [N]; `nominal_speed` [m/s]; `nominal_friction`: the nominal model's
    /// friction coefficient (the cone of `friction_reward_backoff`).
    pub(crate) fn reward(
        &mut self,
        cfg: &EnvConfig,
        weight: f64,
        thrust_range: &[(f64, f64)],
        nominal_speed: f64,
        nominal_friction: f64,
        terminates: bool,
    ) {
        self.reward_invariance = -cfg.invariance_weight * self.invariance_error;
        let mut margin = self.min_friction_margin;
        if cfg.friction_reward_backoff > 0.0 {
            let mu = backed_off_friction(cfg.friction_reward_backoff, nominal_friction);
            let rear = if self.rear_contact { Some(self.rear_force) } else { None };
            for [tangential, normal] in std::iter::once(self.stance_force).chain(rear) {
                margin = margin.min(mu * normal - tangential.abs());
            }
        }
        self.reward_friction = -cfg.friction_weight * friction_cost(cfg, weight, margin, self.min_stance_normal);
        let effort: f64 = self
            .thrust
            .iter()
            .zip(thrust_range)
            .map(|(f, (lo, hi))| {
                let scale = lo.abs().max(hi.abs());
                if scale > 0.0 {
                    (f / scale).powi(2)
                } else {
                    0.0
                }
            })
            .sum();
        self.reward_thrust = -cfg.thrust_weight * effort;
        self.reward_step = if self.step_completed { cfg.step_bonus } else { 0.0 };
        if self.step_completed {
            let relative = (self.gait_step_speed - nominal_speed) / nominal_speed;
            self.reward_speed = -cfg.speed_weight * relative.clamp(-1.0, 1.0).powi(2);
        }
        self.reward_termination = if terminates { -cfg.termination_penalty } else { 0.0 };
        self.reward = self.reward_invariance
            + self.reward_friction
            + self.reward_thrust
            + self.reward_step
            + self.reward_speed
            + self.reward_termination;
        // -inf when the interval ended in a termination, or far below -W when a new torque action
        // moved the ground forces out of the cone at once (no crossing to locate): report the
        // bounded value used above.
        if !self.min_friction_margin.is_finite() || self.min_friction_margin < -weight {
            self.min_friction_margin = if self.min_friction_margin > 0.0 { f64::MAX } else { -weight };
        }
        if !self.min_stance_normal.is_finite() || self.min_stance_normal < -weight {
            self.min_stance_normal = if self.min_stance_normal > 0.0 { f64::MAX } else { -weight };
        }
    }
}

/// `clip(1 - m / c, 0, 2)^2` for the friction margin and for the stance normal force, each
/// divided by the robot's weight `weight` (`m`) with threshold `c = friction_margin_threshold`.
fn friction_cost(cfg: &EnvConfig, weight: f64, margin: f64, normal: f64) -> f64 {
    let c = cfg.friction_margin_threshold;
    let term = |v: f64| {
        let x = if v.is_nan() { 2.0 } else { (1.0 - v / weight / c).clamp(0.0, 2.0) };
        x * x
    };
    term(margin) + term(normal)
}
