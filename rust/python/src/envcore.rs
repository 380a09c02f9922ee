//! The environment semantics in plain Rust (no Python): one env step = one DS control interval,
//! plus the single-support phase after the window's last interval; observation, reward terms and
//! episode end. `Simulator` and `VecSimulator` (lib.rs) are thin Python shells around [`EnvCore`],
//! so the single and the vector env share every line of this file.
//!
//! The documentation users read is the docstring of `thruster_biped.env.ThrusterBipedEnv`; keep the
//! two in step.
//!
//! Everything physical comes from the core: the action map (`decode_action`), the reset noise
//! (`perturbed_start`), the invariance error (`invariance_error`) and the NMPC baseline (`Nmpc`),
//! so that the env, the baseline and the benchmarks share one definition of each.

use std::sync::Arc;

use thruster_biped_core::control::{output_error, ControlParams};
use std::borrow::Cow;

use thruster_biped_core::dynamics::{foot_position, pinned_to_floating, Foot};
use rand::RngExt;
use thruster_biped_core::action::normalise_thrust;
use thruster_biped_core::initial::SeededRng;
use thruster_biped_core::invariance::INVARIANCE_TIME_SCALE;
use thruster_biped_core::{
    decode_action, ds_interval, invariance_error, HipTorque, perturbed_start, seeded_rng, single_support_with_push, ActionMode, Biped,
    BipedError, BipedModel, BipedState, DsAction, Nmpc, NmpcDecision, NmpcParams, NmpcVariant, Phase, Push, TerminationReason, ThrustLaw,
    Trajectory, VelocityRecoveryThrust,
};

/// Bound of the joint angles and of the outputs `y` in the observation [rad].
pub const ANGLE_BOUND: f64 = std::f64::consts::PI;
/// Bound of every angular velocity in the observation [rad/s].
pub const VELOCITY_BOUND: f64 = 50.0;

/// Cap of the squared invariance error in the reward [rad^2].
pub const INVARIANCE_CAP: f64 = 1.0;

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
    /// Channels of the action: the thrusters, or the thrusters and the two hip torques.
    pub action_mode: ActionMode,
    /// Weight of the invariance penalty (applied at each window end).
    pub invariance_weight: f64,
    /// Weight of the friction penalty (every interval).
    pub friction_weight: f64,
    /// Friction / normal-force margin, as a fraction of the robot's weight, under which the
    /// friction penalty starts.
    pub friction_margin_threshold: f64,
    /// Weight of the thrust-effort penalty (every interval).
    pub thrust_weight: f64,
    /// Bonus per completed gait step.
    pub step_bonus: f64,
    /// Penalty charged once, in the step that terminates the episode (a fall, slip, lift-off,
    /// stall or numerical failure), so that ending an episode early never pays.
    pub termination_penalty: f64,
    /// Weight of the speed-tracking penalty `((v - v_nominal) / v_nominal)^2`, charged at each
    /// completed gait step with `v` that step's mean hip speed [1].
    pub speed_weight: f64,
    /// Actions are bounded corrections around the built-in reference (the default thrust law's
    /// thrust; in `"full"` mode also the window's virtual-constraint controller's hip torques)
    /// instead of absolute inputs.
    pub residual_actions: bool,
    /// Largest thrust correction of a residual action, `+1` of a thruster entry [N].
    pub residual_thrust_scale: f64,
    /// Largest hip-torque correction of a residual action, `+1` of a torque entry [N m].
    pub residual_torque_scale: f64,
    /// Standard deviation of the Gaussian sensor noise on the observed joint angles [rad]; the
    /// observed joint velocities get ten times it [rad/s] (the invariance error's 0.1 s time
    /// scale), and the derived entries (outputs, phase-velocity error, foot height) are computed
    /// from the noisy values (0: exact observations).
    pub observation_noise_scale: f64,
    /// Control intervals between a policy's action and its application (0 or 1): with 1, each
    /// step applies the previous step's action, and the first step after a reset its own.
    pub action_delay: u32,
    /// Static friction coefficient of the ground (the model's `friction`).
    pub friction: f64,
    /// Largest thrust of the (default) thruster [N] (the model's `max_thrust`).
    pub max_thrust: f64,
    /// Saturation of the hip torques in both phases, the actuator limit [N m] (the model's
    /// `torque_limit`; `+1` of a torque action in `"full"` mode).
    pub torque_limit: f64,
    /// Hip-torque limit of the single-support controller and its ERG [N m] (the control's
    /// `single_support_torque_limit`; `inf`: the actuator limit `torque_limit` alone). The paper's
    /// Fig. 9 presets (5.0, 0.85, 0.75) set this one; the DS window keeps `torque_limit`.
    pub single_support_torque_limit: f64,
    /// Domain randomisation at each reset: every point mass scaled by `1 + r U(-1, 1)`, each drawn
    /// independently (0: off).
    pub randomize_masses: f64,
    /// Leg length (with the leg's mass point) and torso length scaled by `1 + r U(-1, 1)` (0: off).
    pub randomize_lengths: f64,
    /// Friction coefficient scaled by `1 + r U(-1, 1)` (0: off).
    pub randomize_friction: f64,
    /// Thrust limit scaled by `1 + r U(-1, 1)` (0: off).
    pub randomize_thrust_limit: f64,
    /// Probability of a push in each single support (0: off).
    pub push_probability: f64,
    /// Largest horizontal impulse of a push on the hip [N s]; each push draws `U(-1, 1)` times it,
    /// at a phase drawn in [0.2, 0.8].
    pub push_impulse: f64,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            max_gait_steps: 20,
            reset_noise_scale: 0.01,
            action_mode: ActionMode::Thrust,
            invariance_weight: 100.0,
            friction_weight: 0.1,
            friction_margin_threshold: 0.1,
            thrust_weight: 0.05,
            step_bonus: 1.0,
            termination_penalty: 10.0,
            speed_weight: 50.0,
            residual_actions: false,
            residual_thrust_scale: 20.0,
            residual_torque_scale: 1.0,
            observation_noise_scale: 0.0,
            action_delay: 0,
            friction: 0.3,
            max_thrust: 60.0,
            torque_limit: 5.0,
            single_support_torque_limit: f64::INFINITY,
            randomize_masses: 0.0,
            randomize_lengths: 0.0,
            randomize_friction: 0.0,
            randomize_thrust_limit: 0.0,
            push_probability: 0.0,
            push_impulse: 0.01,
        }
    }
}

impl EnvConfig {
    /// `base` with this configuration's model keywords, the lengths scaled by `length`, the four
    /// point masses (torso, hip, each leg) by `masses`, friction and thrust limit by their factors;
    /// validated (non-finite or out-of-range parameters are an `InvalidParameter`).
    pub fn apply_model(&self, base: &Biped, length: f64, torso_length: f64, masses: [f64; 4], friction: f64, thrust: f64) -> Result<Biped, BipedError> {
        let mut model = base.model.clone();
        model.friction = self.friction * friction;
        model.torque_limit = self.torque_limit;
        for t in &mut model.thrusters {
            t.max_thrust = self.max_thrust * thrust;
        }
        let leg = BipedModel::default();
        model.leg_length = leg.leg_length * length;
        model.leg_com = leg.leg_com * length;
        model.torso_com = leg.torso_com * torso_length;
        model.torso_mass = leg.torso_mass * masses[0];
        model.hip_mass = leg.hip_mass * masses[1];
        model.leg_mass = leg.leg_mass * 0.5 * (masses[2] + masses[3]);
        let governor = base.governor.clone();
        let control = ControlParams { single_support_torque_limit: self.single_support_torque_limit, ..base.control };
        Biped::new(model, base.gait.clone(), control, base.settings.clone())?.with_governor(governor)
    }

    /// Whether any domain randomisation is on.
    pub fn randomizes(&self) -> bool {
        self.randomize_masses > 0.0 || self.randomize_lengths > 0.0 || self.randomize_friction > 0.0 || self.randomize_thrust_limit > 0.0
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), BipedError> {
        if self.max_gait_steps == 0 {
            return Err(BipedError::InvalidParameter { name: "max_gait_steps", reason: "must be >= 1".into() });
        }
        let non_negative = [
            ("reset_noise_scale", self.reset_noise_scale),
            ("invariance_weight", self.invariance_weight),
            ("friction_weight", self.friction_weight),
            ("thrust_weight", self.thrust_weight),
            ("step_bonus", self.step_bonus),
            ("termination_penalty", self.termination_penalty),
            ("speed_weight", self.speed_weight),
        ];
        // Bounded so that every reward term stays finite (a friction cost is at most 8 per step).
        const MAX_REWARD_WEIGHT: f64 = 1e6;
        // [N], 17 times the default 60 N: beyond it the dynamics overflow (NaN forces at 1e20 N).
        const MAX_THRUST_LIMIT: f64 = 1e3;
        for (name, v) in non_negative {
            if !v.is_finite() || !(0.0..=MAX_REWARD_WEIGHT).contains(&v) {
                return Err(BipedError::InvalidParameter { name, reason: format!("must be in [0, {MAX_REWARD_WEIGHT:e}], got {v}") });
            }
        }
        // Named here: the model's own check would name its internal field `thrusters`.
        if !(0.0..=MAX_THRUST_LIMIT).contains(&self.max_thrust) {
            return Err(BipedError::InvalidParameter {
                name: "max_thrust",
                reason: format!("must be in [0, {MAX_THRUST_LIMIT}] N, got {}", self.max_thrust),
            });
        }
        for (name, v) in [
            ("randomize_masses", self.randomize_masses),
            ("randomize_lengths", self.randomize_lengths),
            ("randomize_friction", self.randomize_friction),
            ("randomize_thrust_limit", self.randomize_thrust_limit),
        ] {
            if !v.is_finite() || !(0.0..0.5).contains(&v) {
                return Err(BipedError::InvalidParameter { name, reason: format!("must be in [0, 0.5), got {v}") });
            }
        }
        if !(0.0..=1.0).contains(&self.push_probability) {
            return Err(BipedError::InvalidParameter {
                name: "push_probability",
                reason: format!("must be in [0, 1], got {}", self.push_probability),
            });
        }
        if !self.push_impulse.is_finite() || self.push_impulse < 0.0 {
            return Err(BipedError::InvalidParameter {
                name: "push_impulse",
                reason: format!("must be finite and >= 0, got {}", self.push_impulse),
            });
        }
        if self.reset_noise_scale >= 1.0 {
            return Err(BipedError::InvalidParameter {
                name: "reset_noise_scale",
                reason: format!("must be < 1 (relative noise), got {}", self.reset_noise_scale),
            });
        }
        for (name, v) in [("residual_thrust_scale", self.residual_thrust_scale), ("residual_torque_scale", self.residual_torque_scale)] {
            if !v.is_finite() || v <= 0.0 {
                return Err(BipedError::InvalidParameter { name, reason: format!("must be finite and > 0, got {v}") });
            }
        }
        let noise = self.observation_noise_scale;
        if !noise.is_finite() || !(0.0..=0.1).contains(&noise) {
            return Err(BipedError::InvalidParameter { name: "observation_noise_scale", reason: format!("must be in [0, 0.1] rad, got {noise}") });
        }
        if self.action_delay > 1 {
            return Err(BipedError::InvalidParameter { name: "action_delay", reason: format!("must be 0 or 1 control intervals, got {}", self.action_delay) });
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
    /// Mean hip speed of the nominal gait [m/s]: the reference of the speed penalty and of the
    /// benchmark's speed error (see [`nominal_speed`]).
    pub nominal_speed: f64,
}

impl EnvSpec {
    /// Validates the configuration and derives the bounds.
    pub fn new(sys: Biped, config: EnvConfig) -> Result<Self, BipedError> {
        config.validate()?;
        let sys = config.apply_model(&sys, 1.0, 1.0, [1.0; 4], 1.0, 1.0)?;
        let start = sys.nominal_start();
        let n = config.action_mode.dim(&sys.model);
        let window = sys.settings.window_duration();
        let foot = 2.0 * sys.model.leg_length;
        let (a, v) = (ANGLE_BOUND, VELOCITY_BOUND);
        let mut high = vec![a, a, a, v, v, v, window, 1.0, 1.0, foot, a, a, v, v, v];
        let mut low = vec![-a, -a, -a, -v, -v, -v, 0.0, 0.0, 0.0, -foot, -a, -a, -v, -v, -v];
        high.extend(std::iter::repeat_n(1.0, n));
        low.extend(std::iter::repeat_n(-1.0, n));
        let thrust_range = sys.model.thrusters.iter().map(|t| (t.min_thrust(), t.max_thrust)).collect();
        let nominal_speed = nominal_speed(&sys)?;
        Ok(Self {
            sys,
            config,
            start,
            obs_low: low.iter().map(|&x| x as f32).collect(),
            obs_high: high.iter().map(|&x| x as f32).collect(),
            thrust_range,
            nominal_speed,
        })
    }

    /// Length of the observation vector.
    pub fn obs_dim(&self) -> usize {
        self.obs_low.len()
    }

    /// Number of action entries (one per thruster, plus two hip torques in `full` mode).
    pub fn act_dim(&self) -> usize {
        self.config.action_mode.dim(&self.sys.model)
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
    /// Horizontal impulse of the push in this step's single support [N s] (0: none).
    pub push: f64,
    /// The window ended in this step (and single support ran).
    pub window_end: bool,
    /// Invariance error at the window end (0 when `window_end` is false).
    pub invariance_error: f64,
    /// Output part of the invariance error at the window end, `sqrt(|y|^2 + (t_s |y'|)^2)` [rad]
    /// (0 when `window_end` is false).
    pub invariance_output_error: f64,
    /// Phase-velocity part at the window end, `q1' - q1'_nominal(theta)` [rad/s] (0 when
    /// `window_end` is false; +-[`VELOCITY_BOUND`] where the nominal orbit is undefined).
    pub phase_velocity_error: f64,
    /// Mean hip speed of the gait step completed in this env step [m/s] (0 when none was).
    pub gait_step_speed: f64,
    /// Forward displacement of the hip in this env step [m].
    pub hip_advance: f64,
    /// Mechanical work of the hip motors in this env step [J] (`|u q'|` integrated).
    pub hip_work: f64,
    /// Energy the thrusters drew in this env step by their power model [J] (`Thruster::power`).
    pub thrust_energy: f64,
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
    /// The system of the current episode: the spec's, or a domain-randomised copy.
    sys: Arc<Biped>,
    state: BipedState,
    rng: SeededRng,
    /// The NMPC baseline bound to this env and the model it plans on (built on first use, its plan
    /// reset with the episode).
    nmpc: Option<(Box<Nmpc>, NmpcModel)>,
    /// The default thrust law bound to this env (its level is chosen once per window).
    default_law: VelocityRecoveryThrust,
    last_action: Vec<f64>,
    /// No episode is running (never reset, or terminated/truncated): `step` refuses until `reset`.
    done: bool,
    /// Every integration step of the current episode, when recording is on (for plots).
    recording: Option<Trajectory>,
    /// Time [s] and hip x [m] at the start of the current gait step (the last impact, or the reset).
    gait_step_start: (f64, f64),
    /// The action waiting for its application under `action_delay = 1` (clipped).
    delayed_action: Option<Vec<f64>>,
    /// The observation of the current state, as last written (noise drawn once per state).
    observation: Vec<f32>,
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
        let spec_obs_dim = spec.obs_dim();
        let sys = Arc::new(spec.sys.clone());
        Self {
            spec,
            sys,
            state,
            rng: seeded_rng(seed),
            nmpc: None,
            default_law: VelocityRecoveryThrust::default(),
            last_action,
            done: true,
            recording: None,
            gait_step_start: (0.0, 0.0),
            delayed_action: None,
            observation: vec![0.0; spec_obs_dim],
        }
    }

    /// Turns the recording of every integration step on or off; it restarts at each reset.
    pub fn set_recording(&mut self, on: bool) {
        self.recording = on.then(Trajectory::default);
    }

    /// The samples and events of the current episode, when recording is on.
    pub fn trajectory(&self) -> Option<&Trajectory> {
        self.recording.as_ref()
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
            self.rng = seeded_rng(s);
        }
        let cfg = &self.spec.config;
        if cfg.randomizes() {
            // Seven draws whatever the ranges, so the generator advances the same way.
            let mut u = [0.0; 7];
            for v in u.iter_mut() {
                *v = self.rng.random_range(-1.0..=1.0);
            }
            let (rm, rl) = (cfg.randomize_masses, cfg.randomize_lengths);
            let masses = [1.0 + rm * u[0], 1.0 + rm * u[1], 1.0 + rm * u[2], 1.0 + rm * u[3]];
            let sys = cfg.apply_model(&self.spec.sys, 1.0 + rl * u[4], 1.0 + rl * u[4], masses,
                1.0 + cfg.randomize_friction * u[5], 1.0 + cfg.randomize_thrust_limit * u[6])?;
            self.sys = Arc::new(sys);
            if matches!(self.nmpc, Some((_, NmpcModel::True))) {
                self.nmpc = None; // built again for the new plant
            }
        }
        self.state = perturbed_start(&self.sys, &mut self.rng, cfg.reset_noise_scale)?;
        if let Some((n, _)) = self.nmpc.as_mut() {
            n.reset();
        }
        self.last_action.fill(0.0);
        self.done = false;
        self.gait_step_start = (self.state.time, self.state.qe[3]);
        self.delayed_action = None;
        if let Some(t) = self.recording.as_mut() {
            *t = Trajectory::default();
        }
        self.write_observation();
        self.observe(obs);
        Ok(())
    }

    /// One env step; writes the next observation into `obs`. Invalid actions are refused with
    /// [`BipedError::WrongLength`] / [`BipedError::NonFinite`] before anything changes.
    pub fn step(&mut self, action: &[f64], obs: &mut [f32]) -> Result<StepInfo, BipedError> {
        let spec = Arc::clone(&self.spec);
        let sys = Arc::clone(&self.sys);
        let sys = sys.as_ref();
        let cfg = &spec.config;
        // Length and finiteness are checked (and out-of-range entries clipped) by the core.
        let decoded = decode_action(&sys.model, cfg.action_mode, action)?;
        if self.done {
            return Err(needs_reset_error());
        }
        let clipped: Vec<f64> = action.iter().map(|a| a.clamp(-1.0, 1.0)).collect();
        let delayed = if cfg.action_delay > 0 { self.delayed_action.replace(clipped.clone()) } else { None };
        let applied = delayed.as_deref().unwrap_or(&clipped);
        let (thrust, hip_torque) = if cfg.residual_actions {
            self.residual_input(sys, applied)?
        } else if delayed.is_some() {
            let d = decode_action(&sys.model, cfg.action_mode, applied)?;
            (d.thrust, d.hip_torque)
        } else {
            (decoded.thrust, decoded.hip_torque)
        };
        let (start_time, start_hip_x) = (self.state.time, self.state.qe[3]);

        let mut info = StepInfo { thrust: thrust.clone(), ..Default::default() };
        let mut termination;
        let mut state = self.state.clone();
        // The thrusters are on for the DS interval only, up to a termination inside it.
        let mut thrust_duration = 0.0;
        match numerical(ds_interval(sys, &state, &DsAction { thrust: &thrust, hip_torque }, self.recording.as_mut()))? {
            None => termination = Some(TerminationReason::Numerical),
            Some(out) => {
                info.thrust = out.thrust.clone();
                info.min_friction_margin = out.min_friction_margin;
                info.min_stance_normal = out.min_stance_normal;
                info.hip_work = out.hip_work;
                thrust_duration = out.state.time - start_time;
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
                    self.record_invariance(&state, &mut info);
                    let push = self.draw_push();
                    info.push = push.map_or(0.0, |p| p.impulse[0]);
                    match numerical(single_support_with_push(sys, &state, push, self.recording.as_mut()))? {
                        None => termination = Some(TerminationReason::Numerical),
                        Some(ss) => {
                            info.min_friction_margin = info.min_friction_margin.min(ss.min_friction_margin);
                            info.hip_work += ss.hip_work;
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
        info.thrust_energy = sys.model.thrusters.iter().zip(&info.thrust).map(|(t, &f)| t.power(f) * thrust_duration).sum();
        info.hip_advance = self.state.qe[3] - start_hip_x;
        if info.step_completed {
            let (t0, x0) = self.gait_step_start;
            let duration = self.state.time - t0;
            info.gait_step_speed = if duration > 0.0 { (self.state.qe[3] - x0) / duration } else { 0.0 };
            self.gait_step_start = (self.state.time, self.state.qe[3]);
        }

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
        if info.step_completed {
            let relative = (info.gait_step_speed - spec.nominal_speed) / spec.nominal_speed;
            info.reward_speed = -cfg.speed_weight * relative.clamp(-1.0, 1.0).powi(2);
        }
        info.reward_termination = if termination.is_some() { -cfg.termination_penalty } else { 0.0 };
        info.reward = info.reward_invariance
            + info.reward_friction
            + info.reward_thrust
            + info.reward_step
            + info.reward_speed
            + info.reward_termination;
        // -inf when the interval ended in a termination, or far below -W when a new torque action
        // moved the ground forces out of the cone at once (no crossing to locate): report the
        // bounded value used above.
        if !info.min_friction_margin.is_finite() || info.min_friction_margin < -spec.weight() {
            info.min_friction_margin = if info.min_friction_margin > 0.0 { f64::MAX } else { -spec.weight() };
        }
        if !info.min_stance_normal.is_finite() || info.min_stance_normal < -spec.weight() {
            info.min_stance_normal = if info.min_stance_normal > 0.0 { f64::MAX } else { -spec.weight() };
        }

        info.termination = termination;
        info.terminated = termination.is_some();
        info.gait_steps = self.state.gait_steps;
        info.truncated = !info.terminated && self.state.gait_steps >= cfg.max_gait_steps;
        info.time = self.state.time;
        self.done = info.terminated || info.truncated;
        self.write_observation();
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

    /// The push of the coming single support, if one is drawn (three draws whenever pushes are on,
    /// so the generator advances the same way).
    fn draw_push(&mut self) -> Option<Push> {
        let cfg = &self.spec.config;
        if cfg.push_probability == 0.0 {
            return None;
        }
        let u: [f64; 3] = [self.rng.random_range(0.0..1.0), self.rng.random_range(0.0..=1.0), self.rng.random_range(-1.0..=1.0)];
        (u[0] < cfg.push_probability).then(|| Push { theta: 0.2 + 0.6 * u[1], impulse: nalgebra::Vector2::new(cfg.push_impulse * u[2], 0.0) })
    }

    /// The window-end invariance figures of `state` into `info`: the squared invariance error of
    /// the core (`invariance_error(..).total`, docs/MODEL.md §9) [rad^2], capped at
    /// [`INVARIANCE_CAP`] (also where the nominal orbit is undefined), and its two parts.
    fn record_invariance(&self, state: &BipedState, info: &mut StepInfo) {
        let e = invariance_error(&self.sys, state);
        info.invariance_error = if e.total.is_finite() { (e.total * e.total).min(INVARIANCE_CAP) } else { INVARIANCE_CAP };
        let ts = INVARIANCE_TIME_SCALE;
        let output = e.output.hypot(ts * e.output_rate);
        info.invariance_output_error = if output.is_finite() { output.min(INVARIANCE_CAP.sqrt()) } else { INVARIANCE_CAP.sqrt() };
        info.phase_velocity_error = bounded_phase_velocity_error(e.phase_velocity);
    }

    /// The physical input of a residual action (entries already clipped to [-1, 1]): the default
    /// thrust law's thrust (normalised) plus `a_i * residual_thrust_scale`, decoded like an
    /// absolute action, and in `"full"` mode the built-in controller's torques plus `a * residual_torque_scale`.
    fn residual_input(&mut self, sys: &Biped, action: &[f64]) -> Result<(Vec<f64>, HipTorque), BipedError> {
        let cfg = &self.spec.config;
        let n = sys.model.thrusters.len();
        let mut reference = vec![0.0; n];
        // The reference law works from the nominal model, like any controller on the robot (under
        // domain randomisation the episode's plant differs). One that meets singular dynamics leaves
        // the thrusters off: the interval itself then reports the failure.
        let seen = nominal_view(&self.spec, &self.state);
        if numerical(self.default_law.window_thrust(&self.spec.sys, &seen, &mut reference))?.is_none() {
            reference.fill(0.0);
        }
        let normalised: Vec<f64> = (0..n)
            .map(|i| {
                let (lo, hi) = (sys.model.thrusters[i].min_thrust(), sys.model.thrusters[i].max_thrust);
                let per_unit = if hi > lo { 2.0 * cfg.residual_thrust_scale / (hi - lo) } else { 0.0 };
                normalise_thrust(&sys.model, i, reference[i]) + action[i] * per_unit
            })
            .collect();
        let thrust = decode_action(&sys.model, ActionMode::Thrust, &normalised)?.thrust;
        let hip_torque = match cfg.action_mode {
            ActionMode::Thrust => HipTorque::Builtin,
            ActionMode::Full => HipTorque::BuiltinPlus(nalgebra::Vector2::new(action[n], action[n + 1]) * cfg.residual_torque_scale),
        };
        Ok((thrust, hip_torque))
    }

    /// The default thrust law's action (thrust-only mode) for the current state: the level that
    /// returns the nominal stance velocity at the window's end (docs/MODEL.md §10), normalised.
    pub fn default_law_action(&mut self) -> Result<Vec<f64>, BipedError> {
        if self.done {
            return Err(needs_reset_error());
        }
        if self.spec.config.residual_actions {
            // The reference of a residual action is the default law (and the built-in torques).
            return Ok(vec![0.0; self.spec.act_dim()]);
        }
        if self.spec.config.action_mode != ActionMode::Thrust {
            return Err(BipedError::InvalidParameter {
                name: "action_mode",
                reason: "the default thrust law drives the thrusters only (action_mode=\"thrust\", or residual_actions=True)".into(),
            });
        }
        let mut thrust = vec![0.0; self.sys.model.thrusters.len()];
        // On the nominal model, as the residual reference (see `residual_input`).
        let seen = nominal_view(&self.spec, &self.state);
        self.default_law.window_thrust(&self.spec.sys, &seen, &mut thrust)?;
        Ok(thrust.iter().enumerate().map(|(i, &f)| normalise_thrust(&self.sys.model, i, f)).collect())
    }

    /// The NMPC baseline's decision for the current state (its plan persists over the episode), by
    /// the NMPC `variant`: [`NmpcVariant::WindowOnly`] with the system's parameters
    /// ([`NmpcParams::for_system`]), or [`NmpcVariant::AcrossImpact`] with
    /// [`NmpcParams::across_impact`] (keeping the system's speed adaptation). Asking for the other
    /// variant than the bound one builds it anew (its plan starts over). `model`: the system it plans
    /// on, the nominal one or the episode's plant (they differ under domain randomisation only).
    pub fn nmpc_decision(&mut self, variant: NmpcVariant, model: NmpcModel) -> Result<NmpcDecision, BipedError> {
        if self.done {
            return Err(needs_reset_error());
        }
        if !matches!(self.state.phase, Phase::Window { .. }) {
            return Err(BipedError::WrongPhase("the env is always inside a DS window between steps".into()));
        }
        if self.spec.config.residual_actions {
            return Err(BipedError::InvalidParameter {
                name: "residual_actions",
                reason: "the NMPC decides absolute inputs: bind it to an env with residual_actions=False".into(),
            });
        }
        let planned: &Biped = match model {
            NmpcModel::Nominal => &self.spec.sys,
            NmpcModel::True => &self.sys,
        };
        if self.nmpc.as_ref().map(|(n, m)| (n.params.variant, *m)) != Some((variant, model)) {
            let mode = self.spec.config.action_mode;
            let system = NmpcParams::for_system(planned, mode);
            let params = match variant {
                NmpcVariant::WindowOnly => system,
                NmpcVariant::AcrossImpact => NmpcParams { speed_adaptation_gain: system.speed_adaptation_gain, ..NmpcParams::across_impact(mode) },
            };
            self.nmpc = Some((Box::new(Nmpc::new(planned, params)?), model));
        }
        let seen = match model {
            NmpcModel::Nominal => nominal_view(&self.spec, &self.state),
            NmpcModel::True => Cow::Borrowed(&self.state),
        };
        let (nmpc, _) = self.nmpc.as_mut().expect("built above");
        nmpc.decide(planned, &seen)
    }

    /// The first [`OBS_BASE`] observation entries, clipped to their bounds, non-finite values
    /// replaced (NaN by 0, infinities by the bound).
    fn raw_observation(&self, state: &BipedState) -> [f64; OBS_BASE] {
        let sys = &self.sys;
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
        let phase_error = bounded_phase_velocity_error(sys.orbit().phase_velocity_error(out.theta, qd[0]));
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

    /// Computes the observation of the current state (drawing its sensor noise, if any).
    fn write_observation(&mut self) {
        let noise = self.spec.config.observation_noise_scale;
        let v = if noise > 0.0 {
            let mut measured = self.state.clone();
            for i in 0..3 {
                measured.qe[i] += noise * standard_normal(&mut self.rng);
                measured.qde[i] += 10.0 * noise * standard_normal(&mut self.rng);
            }
            self.raw_observation(&measured)
        } else {
            self.raw_observation(&self.state)
        };
        let spec = &self.spec;
        let (physical, actions) = self.observation.split_at_mut(OBS_BASE);
        for (i, (o, x)) in physical.iter_mut().zip(v).enumerate() {
            *o = (x as f32).clamp(spec.obs_low[i], spec.obs_high[i]);
        }
        for (o, a) in actions.iter_mut().zip(&self.last_action) {
            *o = (*a as f32).clamp(-1.0, 1.0);
        }
    }

    /// Writes the observation of the current state (the same on every call until the next step
    /// or reset, noise included).
    pub fn observe(&self, obs: &mut [f32]) {
        obs.copy_from_slice(&self.observation);
    }
}

/// Mean hip speed of the nominal gait of `sys` [m/s]: the hip's advance over one step on the
/// nominal orbit, `L (sin q1_end - sin q1_start)` (the hip sits at the end of the stance leg),
/// over the orbit's step period (docs/MODEL.md §15). A property of the gait and the zero dynamics,
/// so that every model the env accepts has one, whether or not its window can hold the orbit.
pub fn nominal_speed(sys: &Biped) -> Result<f64, BipedError> {
    let advance = sys.model.leg_length * (sys.gait.q1_end.sin() - sys.gait.q1_start.sin());
    let speed = advance / sys.orbit().step_period;
    if speed.is_finite() && speed > 0.0 {
        Ok(speed)
    } else {
        Err(BipedError::InvalidParameter { name: "model", reason: "the nominal orbit does not complete a step".into() })
    }
}

/// `state` as a controller on the nominal model of `spec` sees it: the measured joint angles,
/// velocities and stance foot, with the hip (and the rear foot, while on the ground) placed by the
/// nominal geometry, so that the state is consistent with that model's contacts when the episode's
/// lengths differ (docs/MODEL.md §14). Without randomisation, the state itself.
fn nominal_view<'a>(spec: &EnvSpec, state: &'a BipedState) -> Cow<'a, BipedState> {
    if !spec.config.randomizes() {
        return Cow::Borrowed(state);
    }
    let model = &spec.sys.model;
    let mut seen = state.clone();
    let (qe, qde) = pinned_to_floating(model, &state.q(), &state.qd(), state.stance_anchor);
    seen.qe = qe;
    seen.qde = qde;
    if seen.rear_anchor.is_some() {
        seen.rear_anchor = Some(foot_position(model, &qe, Foot::Swing)[0]);
    }
    Cow::Owned(seen)
}

/// Which system the NMPC baseline plans on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NmpcModel {
    /// The env's nominal model, whatever the episode's plant (a controller on a real robot).
    Nominal,
    /// The episode's plant, domain randomisation included (an oracle).
    True,
}

impl NmpcModel {
    /// Parses `"nominal"` or `"true"`.
    pub fn parse(name: &str) -> Result<Self, BipedError> {
        match name {
            "nominal" => Ok(Self::Nominal),
            "true" => Ok(Self::True),
            other => Err(BipedError::InvalidParameter { name: "model", reason: format!("unknown NMPC model {other:?}; valid: \"nominal\", \"true\"") }),
        }
    }
}

/// The phase-velocity error as the observation and the info report it [rad/s]: clamped to
/// +-[`VELOCITY_BOUND`], and `+VELOCITY_BOUND` where the nominal orbit is undefined.
fn bounded_phase_velocity_error(error: f64) -> f64 {
    if error.is_nan() {
        VELOCITY_BOUND
    } else {
        error.clamp(-VELOCITY_BOUND, VELOCITY_BOUND)
    }
}

/// A standard normal draw (Box-Muller on two uniforms of the env's generator).
fn standard_normal(rng: &mut SeededRng) -> f64 {
    let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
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

    fn core(config: EnvConfig, seed: u64) -> EnvCore {
        EnvCore::new(Arc::new(EnvSpec::new(Biped::default(), config).unwrap()), seed)
    }

    /// Full mode: three action entries (thrust, two torques); the torques reach the simulator.
    #[test]
    fn full_mode_drives_the_hip_torques() {
        let full = EnvConfig { action_mode: ActionMode::Full, ..EnvConfig::default() };
        let (mut a, mut b) = (core(full.clone(), 1), core(full, 1));
        assert_eq!(a.spec().act_dim(), 3);
        let mut o = vec![0.0f32; a.spec().obs_dim()];
        a.reset(Some(1), &mut o).unwrap();
        b.reset(Some(1), &mut o).unwrap();
        a.step(&[0.0, 0.1, 0.1], &mut o).unwrap();
        b.step(&[0.0, -0.1, -0.1], &mut o).unwrap();
        assert!((a.state().qde - b.state().qde).norm() > 1e-3);
    }

    /// The bound NMPC decides inside the window and refuses before reset.
    #[test]
    fn nmpc_decisions_follow_the_episode() {
        let mut a = core(EnvConfig::default(), 2);
        assert!(a.nmpc_decision(NmpcVariant::WindowOnly, NmpcModel::Nominal).is_err());
        let mut o = vec![0.0f32; a.spec().obs_dim()];
        a.reset(Some(2), &mut o).unwrap();
        for _ in 0..12 {
            let d = a.nmpc_decision(NmpcVariant::WindowOnly, NmpcModel::Nominal).unwrap();
            assert!(!d.fallback && d.action.len() == 1);
            let info = a.step(&d.action, &mut o).unwrap();
            assert!(!info.terminated);
        }
        assert_eq!(a.state().gait_steps, 1);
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

    /// The recorded episode is the core simulator's own trajectory of the same actions.
    #[test]
    fn recording_matches_the_core_rollout() {
        let mut a = core(EnvConfig::default(), 4);
        a.set_recording(true);
        let mut o = vec![0.0f32; a.spec().obs_dim()];
        a.reset(Some(4), &mut o).unwrap();
        let start = a.state().clone();
        for _ in 0..20 {
            a.step(&[-0.1], &mut o).unwrap();
        }
        let recorded = a.trajectory().unwrap();
        let sys = &a.spec().sys;
        let thrust = [decode_action(&sys.model, ActionMode::Thrust, &[-0.1]).unwrap().thrust[0]];
        let mut reference = Trajectory::default();
        let mut s = start;
        while s.gait_steps < 2 {
            s = match s.phase {
                Phase::Window { .. } => ds_interval(sys, &s, &DsAction { thrust: &thrust, hip_torque: HipTorque::Builtin }, Some(&mut reference)).unwrap().state,
                Phase::SingleSupport => single_support_with_push(sys, &s, None, Some(&mut reference)).unwrap().state,
            };
        }
        assert_eq!(recorded, &reference);
        assert!(recorded.samples.len() > 100);
        a.reset(Some(4), &mut o).unwrap();
        assert!(a.trajectory().unwrap().samples.is_empty(), "a reset starts a new recording");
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
