//! The environment semantics in plain Rust (no Python): one env step = one DS control interval,
//! plus the single-support phase after the window's last interval; observation, reward terms and
//! episode end. `Simulator` and `VecSimulator` (lib.rs) are thin Python shells around [`EnvCore`],
//! so the single and the vector env share every line of this file.
//!
//! The documentation users read is the docstring of `thruster_biped.env.ThrusterBipedEnv`; keep the
//! two in step.
//!
//! Adapters written here while the core does not export them (same semantics, to be replaced by the
//! core's routines when they land): the affine action map (the core's `decode_action` in thrust
//! mode), the reset noise (`perturbed_start` with a `StdRng` seeded by `seed_from_u64`, same draws,
//! plus a projection that keeps a rear foot on the ground at rest) and the invariance error (the
//! square of the core's `invariance_error().total`, from clipped entries, `theta` clamped to [0, 1]).

use std::sync::Arc;

use nalgebra::{Matrix2, SMatrix, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use thruster_biped_core::control::output_error;
use thruster_biped_core::dynamics::{foot_jacobian, foot_position, pinned_to_floating, Foot};
use thruster_biped_core::{
    BipedModel,
    ds_interval, single_support, Biped, BipedError, BipedState, DsAction, Phase, TerminationReason,
};

/// Bound of the joint angles and of the outputs `y` in the observation [rad].
pub const ANGLE_BOUND: f64 = std::f64::consts::PI;
/// Bound of every angular velocity in the observation [rad/s].
pub const VELOCITY_BOUND: f64 = 50.0;

/// Entries of the observation before the last action.
pub const OBS_BASE: usize = 15;

/// Names of the observation entries, in order (the last action adds `last_action_<i>`).
pub const OBS_NAMES: [&str; OBS_BASE] = [
    "q1", "q2", "q3", "qd1", "qd2", "qd3", "window_time_left", "stance_contact", "rear_contact", "rear_foot_height",
    "y1", "y2", "yd1", "yd2", "phase_velocity_error",
];

/// Keyword parameters of the environment (validated by [`EnvConfig::validate`]).
#[derive(Clone, Debug, PartialEq)]
pub struct EnvConfig {
    /// Episode length in gait steps before truncation.
    pub max_gait_steps: u32,
    /// Relative amplitude of the uniform noise on the initial joint velocities.
    pub reset_noise_scale: f64,
    /// Weight of the invariance penalty (applied at each window end).
    pub invariance_weight: f64,
    /// Time scale converting velocity errors into angle errors in the invariance error [s].
    pub invariance_time_scale: f64,
    /// Weight of the friction penalty (every interval).
    pub friction_weight: f64,
    /// Friction / normal-force margin, as a fraction of the robot's weight, under which the
    /// friction penalty starts.
    pub friction_margin_threshold: f64,
    /// Weight of the thrust-effort penalty (every interval).
    pub thrust_weight: f64,
    /// Bonus per completed gait step.
    pub step_bonus: f64,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            max_gait_steps: 20,
            reset_noise_scale: 0.01,
            invariance_weight: 20.0,
            invariance_time_scale: 0.1,
            friction_weight: 0.1,
            friction_margin_threshold: 0.1,
            thrust_weight: 0.05,
            step_bonus: 1.0,
        }
    }
}

impl EnvConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), BipedError> {
        if self.max_gait_steps == 0 {
            return Err(BipedError::InvalidParameter { name: "max_gait_steps", reason: "must be >= 1".into() });
        }
        let non_negative = [
            ("reset_noise_scale", self.reset_noise_scale),
            ("invariance_weight", self.invariance_weight),
            ("invariance_time_scale", self.invariance_time_scale),
            ("friction_weight", self.friction_weight),
            ("thrust_weight", self.thrust_weight),
            ("step_bonus", self.step_bonus),
        ];
        for (name, v) in non_negative {
            if !v.is_finite() || v < 0.0 {
                return Err(BipedError::InvalidParameter { name, reason: format!("must be finite and >= 0, got {v}") });
            }
        }
        if self.reset_noise_scale >= 1.0 {
            return Err(BipedError::InvalidParameter {
                name: "reset_noise_scale",
                reason: format!("must be < 1 (relative noise), got {}", self.reset_noise_scale),
            });
        }
        let t = self.friction_margin_threshold;
        if !t.is_finite() || t <= 0.0 {
            return Err(BipedError::InvalidParameter {
                name: "friction_margin_threshold",
                reason: format!("must be finite and > 0, got {t}"),
            });
        }
        Ok(())
    }
}

/// The immutable part shared by every sub-environment: system, configuration, bounds.
#[derive(Debug)]
pub struct EnvSpec {
    /// The simulated system.
    pub sys: Biped,
    /// Keyword parameters.
    pub config: EnvConfig,
    /// The nominal start state (before noise).
    pub start: BipedState,
    /// Lower observation bounds.
    pub obs_low: Vec<f32>,
    /// Upper observation bounds.
    pub obs_high: Vec<f32>,
    /// Thrust range of each thruster `(min, max)` [N].
    pub thrust_range: Vec<(f64, f64)>,
}

impl EnvSpec {
    /// Validates the configuration and derives the bounds.
    pub fn new(sys: Biped, config: EnvConfig) -> Result<Self, BipedError> {
        config.validate()?;
        let start = sys.nominal_start();
        let n = sys.model.thrusters.len();
        let window = sys.settings.window_duration();
        let foot = 2.0 * sys.model.leg_length;
        let (a, v) = (ANGLE_BOUND, VELOCITY_BOUND);
        let mut high = vec![a, a, a, v, v, v, window, 1.0, 1.0, foot, a, a, v, v, v];
        let mut low = vec![-a, -a, -a, -v, -v, -v, 0.0, 0.0, 0.0, -foot, -a, -a, -v, -v, -v];
        high.extend(std::iter::repeat_n(1.0, n));
        low.extend(std::iter::repeat_n(-1.0, n));
        let thrust_range = sys.model.thrusters.iter().map(|t| (t.min_thrust(), t.max_thrust)).collect();
        Ok(Self {
            sys,
            config,
            start,
            obs_low: low.iter().map(|&x| x as f32).collect(),
            obs_high: high.iter().map(|&x| x as f32).collect(),
            thrust_range,
        })
    }

    /// Length of the observation vector.
    pub fn obs_dim(&self) -> usize {
        self.obs_low.len()
    }

    /// Number of action entries (one per thruster).
    pub fn act_dim(&self) -> usize {
        self.thrust_range.len()
    }

    /// Robot weight `M g` [N], the scale of the friction penalty.
    fn weight(&self) -> f64 {
        self.sys.model.total_mass() * self.sys.model.gravity
    }
}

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
    /// The episode ended in a failure.
    pub terminated: bool,
    /// The episode reached `max_gait_steps`.
    pub truncated: bool,
    /// Why the episode failed.
    pub termination: Option<TerminationReason>,
    /// Ground force on the stance foot at the end of the DS interval `(tangential, normal)` [N].
    pub stance_force: [f64; 2],
    /// Ground force on the rear foot at the end of the DS interval [N] (zero when not in contact).
    pub rear_force: [f64; 2],
    /// The rear foot was on the ground at the end of the DS interval.
    pub rear_contact: bool,
    /// Smallest friction margin `mu N - |T|` over the feet in contact during the step [N].
    pub min_friction_margin: f64,
    /// Smallest stance normal force during the DS interval [N].
    pub min_stance_normal: f64,
    /// The window ended in this step (and single support ran).
    pub window_end: bool,
    /// Invariance error at the window end (0 when `window_end` is false).
    pub invariance_error: f64,
    /// Completed gait steps in the episode.
    pub gait_steps: u32,
    /// A gait step was completed in this env step.
    pub step_completed: bool,
    /// Simulated time [s].
    pub time: f64,
    /// Applied thrust of each thruster [N].
    pub thrust: Vec<f64>,
}

/// One environment: mutable state plus its random generator.
#[derive(Debug)]
pub struct EnvCore {
    spec: Arc<EnvSpec>,
    state: BipedState,
    rng: StdRng,
    last_action: Vec<f64>,
    /// No episode is running (never reset, or terminated/truncated): `step` refuses until `reset`.
    done: bool,
}

/// Error of [`EnvCore::step`] when called before `reset` or after the episode ended.
pub fn needs_reset_error() -> BipedError {
    BipedError::WrongPhase("the episode has ended (or never started): call reset() before step()".into())
}

impl EnvCore {
    /// A new environment whose generator is seeded with `seed` (call [`EnvCore::reset`] before stepping).
    pub fn new(spec: Arc<EnvSpec>, seed: u64) -> Self {
        let state = spec.start.clone();
        let last_action = vec![0.0; spec.act_dim()];
        Self { spec, state, rng: StdRng::seed_from_u64(seed), last_action, done: true }
    }

    /// The shared part.
    pub fn spec(&self) -> &Arc<EnvSpec> {
        &self.spec
    }

    /// The current simulator state.
    pub fn state(&self) -> &BipedState {
        &self.state
    }

    /// Starts an episode: reseeds the generator when `seed` is given (otherwise it continues),
    /// draws the initial state and writes the first observation into `obs`.
    pub fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), BipedError> {
        if let Some(s) = seed {
            self.rng = StdRng::seed_from_u64(s);
        }
        let state = self.initial_state()?;
        self.state = state;
        self.last_action.fill(0.0);
        self.done = false;
        self.observe(obs);
        Ok(())
    }

    /// The nominal start with relative uniform noise on the joint velocities, kept consistent with
    /// the feet in contact: the perturbed `q'` is projected onto the velocities that leave the rear
    /// foot (when down) at rest, and the hip velocity follows from the pinned stance foot.
    fn initial_state(&mut self) -> Result<BipedState, BipedError> {
        let spec = &self.spec;
        let mut state = spec.start.clone();
        let scale = spec.config.reset_noise_scale;
        // Always draw, so that the generator advances the same way whatever the scale.
        let u: [f64; 3] = [self.rng.random_range(-1.0..=1.0), self.rng.random_range(-1.0..=1.0), self.rng.random_range(-1.0..=1.0)];
        if scale == 0.0 {
            return Ok(state);
        }
        let q = state.q();
        let qd0 = state.qd();
        let mut qd = Vector3::new(qd0[0] * (1.0 + scale * u[0]), qd0[1] * (1.0 + scale * u[1]), qd0[2] * (1.0 + scale * u[2]));
        let model = &spec.sys.model;
        if state.rear_anchor.is_some() {
            qd = rear_at_rest(model, &q, &qd)?;
        }
        let (qe, qde) = pinned_to_floating(model, &q, &qd, state.stance_anchor);
        state.qe = qe;
        state.qde = qde;
        Ok(state)
    }

    /// One env step; writes the next observation into `obs`. Invalid actions are refused with
    /// [`BipedError::WrongLength`] / [`BipedError::NonFinite`] before anything changes.
    pub fn step(&mut self, action: &[f64], obs: &mut [f32]) -> Result<StepInfo, BipedError> {
        let spec = Arc::clone(&self.spec);
        let n = spec.act_dim();
        if action.len() != n {
            return Err(BipedError::WrongLength { what: "action", expected: n, got: action.len() });
        }
        if action.iter().any(|v| !v.is_finite()) {
            return Err(BipedError::NonFinite { what: "action" });
        }
        if self.done {
            return Err(needs_reset_error());
        }
        let sys = &spec.sys;
        let cfg = &spec.config;
        let clipped: Vec<f64> = action.iter().map(|a| a.clamp(-1.0, 1.0)).collect();
        let thrust: Vec<f64> =
            clipped.iter().zip(&spec.thrust_range).map(|(a, (lo, hi))| lo + 0.5 * (a + 1.0) * (hi - lo)).collect();

        let mut info = StepInfo { thrust: thrust.clone(), ..Default::default() };
        let mut termination;
        let mut state = self.state.clone();
        match numerical(ds_interval(sys, &state, &DsAction { thrust: &thrust, hip_torque: None }, None))? {
            None => termination = Some(TerminationReason::Numerical),
            Some(out) => {
                info.thrust = out.thrust.clone();
                info.min_friction_margin = out.min_friction_margin;
                info.min_stance_normal = out.min_stance_normal;
                let stance = out.forces.stance.unwrap_or_default();
                info.stance_force = [stance.tangential, stance.normal];
                if let Some(rear) = out.forces.swing {
                    info.rear_force = [rear.tangential, rear.normal];
                }
                info.rear_contact = out.state.rear_anchor.is_some();
                termination = out.termination;
                state = out.state;
                if termination.is_none() && out.events.window_end {
                    info.window_end = true;
                    info.invariance_error = self.invariance_error(&state);
                    match numerical(single_support(sys, &state, None))? {
                        None => termination = Some(TerminationReason::Numerical),
                        Some(ss) => {
                            info.min_friction_margin = info.min_friction_margin.min(ss.min_friction_margin);
                            termination = ss.termination;
                            info.step_completed = ss.impact.is_some() && ss.termination.is_none();
                            state = ss.state;
                        }
                    }
                }
            }
        }
        self.state = state;
        self.last_action = clipped;

        // Rewards.
        info.reward_invariance = -cfg.invariance_weight * info.invariance_error;
        info.reward_friction = -cfg.friction_weight * self.friction_cost(info.min_friction_margin, info.min_stance_normal);
        let effort: f64 = info
            .thrust
            .iter()
            .zip(&spec.thrust_range)
            .map(|(f, (lo, hi))| {
                let scale = lo.abs().max(hi.abs());
                if scale > 0.0 {
                    (f / scale).powi(2)
                } else {
                    0.0
                }
            })
            .sum();
        info.reward_thrust = -cfg.thrust_weight * effort;
        info.reward_step = if info.step_completed { cfg.step_bonus } else { 0.0 };
        info.reward = info.reward_invariance + info.reward_friction + info.reward_thrust + info.reward_step;
        if !info.min_friction_margin.is_finite() {
            // -inf when the interval ended in a termination: report the bounded value used above.
            info.min_friction_margin = if info.min_friction_margin > 0.0 { f64::MAX } else { -spec.weight() };
        }
        if !info.min_stance_normal.is_finite() {
            info.min_stance_normal = if info.min_stance_normal > 0.0 { f64::MAX } else { -spec.weight() };
        }

        info.termination = termination;
        info.terminated = termination.is_some();
        info.gait_steps = self.state.gait_steps;
        info.truncated = !info.terminated && self.state.gait_steps >= cfg.max_gait_steps;
        info.time = self.state.time;
        self.done = info.terminated || info.truncated;
        self.observe(obs);
        Ok(info)
    }

    /// `clip(1 - m / c, 0, 2)^2` for the friction margin and for the stance normal force, each
    /// divided by the robot's weight (`m`) with threshold `c = friction_margin_threshold`.
    fn friction_cost(&self, margin: f64, normal: f64) -> f64 {
        let w = self.spec.weight();
        let c = self.spec.config.friction_margin_threshold;
        let term = |v: f64| {
            let x = if v.is_nan() { 2.0 } else { (1.0 - v / w / c).clamp(0.0, 2.0) };
            x * x
        };
        term(margin) + term(normal)
    }

    /// `|y|^2 + tau^2 (|y'|^2 + e_v^2)` at `state`, from the (clipped) observation entries.
    fn invariance_error(&self, state: &BipedState) -> f64 {
        let v = self.raw_observation(state);
        let tau = self.spec.config.invariance_time_scale;
        v[10] * v[10] + v[11] * v[11] + tau * tau * (v[12] * v[12] + v[13] * v[13] + v[14] * v[14])
    }

    /// The first [`OBS_BASE`] observation entries, clipped to their bounds, non-finite values
    /// replaced (NaN by 0, infinities by the bound).
    fn raw_observation(&self, state: &BipedState) -> [f64; OBS_BASE] {
        let sys = &self.spec.sys;
        let settings = &sys.settings;
        let q = state.q();
        let qd = state.qd();
        let (time_left, rear) = match state.phase {
            Phase::Window { interval } => {
                (settings.ds_interval * settings.window_intervals.saturating_sub(interval) as f64, state.rear_anchor.is_some())
            }
            Phase::SingleSupport => (0.0, false),
        };
        let rear_height = foot_position(&sys.model, &state.qe, Foot::Swing)[1];
        let out = output_error(&sys.gait, &q, &qd);
        let target = sys.orbit().stance_velocity(out.theta.clamp(0.0, 1.0));
        let phase_error = qd[0] - target;
        let raw = [
            q[0], q[1], q[2], qd[0], qd[1], qd[2], time_left, 1.0, if rear { 1.0 } else { 0.0 }, rear_height, out.y[0],
            out.y[1], out.y_dot[0], out.y_dot[1], phase_error,
        ];
        let mut v = [0.0; OBS_BASE];
        for i in 0..OBS_BASE {
            let (lo, hi) = (self.spec.obs_low[i] as f64, self.spec.obs_high[i] as f64);
            v[i] = if raw[i].is_nan() { 0.0 } else { raw[i].clamp(lo, hi) };
        }
        v
    }

    /// Writes the observation of the current state.
    pub fn observe(&self, obs: &mut [f32]) {
        let v = self.raw_observation(&self.state);
        let spec = &self.spec;
        for i in 0..OBS_BASE {
            obs[i] = (v[i] as f32).clamp(spec.obs_low[i], spec.obs_high[i]);
        }
        for (k, a) in self.last_action.iter().enumerate() {
            obs[OBS_BASE + k] = (*a as f32).clamp(-1.0, 1.0);
        }
    }
}

/// The joint velocities nearest to `qd` (least squares) that leave the rear (swing) foot at rest
/// with the stance foot pinned: `qd - A^T (A A^T)^-1 A qd`, `A = J_rear E`, `E = d qe'/d q'`.
fn rear_at_rest(model: &BipedModel, q: &Vector3<f64>, qd: &Vector3<f64>) -> Result<Vector3<f64>, BipedError> {
    let (qe, _) = pinned_to_floating(model, q, &Vector3::zeros(), 0.0);
    let (c, s) = (q[0].cos(), q[0].sin());
    let l = model.leg_length;
    let mut e = SMatrix::<f64, 5, 3>::zeros();
    e[(0, 0)] = 1.0;
    e[(1, 1)] = 1.0;
    e[(2, 2)] = 1.0;
    e[(3, 0)] = l * c;
    e[(4, 0)] = -l * s;
    let a: SMatrix<f64, 2, 3> = foot_jacobian(model, &qe, Foot::Swing) * e;
    let gram: Matrix2<f64> = a * a.transpose();
    let inv = gram.try_inverse().ok_or(BipedError::Singular { what: "rear-foot constraint at reset" })?;
    Ok(qd - a.transpose() * (inv * (a * qd)))
}

/// Singular dynamics and non-finite states reached while simulating are a `numerical`
/// termination (`Ok(None)`), not an exception; every other error propagates.
fn numerical<T>(r: Result<T, BipedError>) -> Result<Option<T>, BipedError> {
    match r {
        Ok(v) => Ok(Some(v)),
        Err(BipedError::Singular { .. }) | Err(BipedError::NonFinite { what: "state" }) => Ok(None),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use thruster_biped_core::dynamics::foot_velocity;

    fn core(config: EnvConfig, seed: u64) -> EnvCore {
        EnvCore::new(Arc::new(EnvSpec::new(Biped::default(), config).unwrap()), seed)
    }

    #[test]
    fn projection_keeps_the_rear_foot_at_rest() {
        let model = BipedModel::default();
        let q = Vector3::new(-0.2, 0.4, -0.65);
        let qd = rear_at_rest(&model, &q, &Vector3::new(1.9, -0.3, -2.0)).unwrap();
        let (qe, qde) = pinned_to_floating(&model, &q, &qd, 0.0);
        assert!(foot_velocity(&model, &qe, &qde, Foot::Swing).norm() < 1e-12);
        assert!(foot_velocity(&model, &qe, &qde, Foot::Stance).norm() < 1e-12);
        // Already admissible velocities are unchanged.
        let again = rear_at_rest(&model, &q, &qd).unwrap();
        assert!((again - qd).norm() < 1e-12);
    }

    #[test]
    fn same_seed_same_episode_and_window_chaining() {
        let mut a = core(EnvConfig::default(), 3);
        let mut b = core(EnvConfig::default(), 99);
        let (mut oa, mut ob) = (vec![0.0f32; a.spec().obs_dim()], vec![0.0f32; b.spec().obs_dim()]);
        a.reset(Some(7), &mut oa).unwrap();
        b.reset(Some(7), &mut ob).unwrap();
        assert_eq!(oa, ob);
        for k in 1..=10 {
            let ia = a.step(&[0.0], &mut oa).unwrap();
            let ib = b.step(&[0.0], &mut ob).unwrap();
            assert_eq!(oa, ob);
            assert_eq!(ia, ib);
            assert_eq!(ia.window_end, k == 10);
        }
        assert_eq!(a.state().gait_steps, 1);
        assert_eq!(a.state().phase, Phase::Window { interval: 0 });
    }

    #[test]
    fn bad_actions_and_configs_are_refused() {
        let mut a = core(EnvConfig::default(), 0);
        let mut o = vec![0.0f32; a.spec().obs_dim()];
        assert!(matches!(a.step(&[0.0], &mut o), Err(BipedError::WrongPhase(_))));
        a.reset(None, &mut o).unwrap();
        assert!(matches!(a.step(&[f64::NAN], &mut o), Err(BipedError::NonFinite { .. })));
        assert!(matches!(a.step(&[0.0, 0.0], &mut o), Err(BipedError::WrongLength { .. })));
        let bad = EnvConfig { reset_noise_scale: -1.0, ..EnvConfig::default() };
        assert!(EnvSpec::new(Biped::default(), bad).is_err());
    }
}
