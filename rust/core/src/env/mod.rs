//! Layer 6, the reinforcement-learning environment: one env step is one DS control interval, plus
//! the single-support phase after the window's last interval (`thrust_phases="window"`, the
//! default), or one control interval everywhere, single support included (`"gait"`). [`Env`] is one environment (its
//! configuration, observation, rewards and episode end); [`VecEnv`] steps many in parallel with
//! autoreset. The Python package's `ThrusterBipedEnv` and `ThrusterBipedVectorEnv` are thin shells
//! around them, and the user documentation is the docstring of `thruster_biped.env.ThrusterBipedEnv`;
//! keep the two in step.
//!
//! Everything physical comes from the layers below: the action map (`decode_action`), the reset
//! noise (`perturbed_start`), the invariance error and the NMPC baseline, so that the env, the
//! baseline and the benchmarks share one definition of each.

pub mod config;
pub mod observation;
pub mod reward;
pub mod snapshot;
pub mod vec_env;

use std::borrow::Cow;
use std::sync::Arc;

use rand::RngExt;

pub use config::{ConfigKind, ConfigValue, EnvConfig, SingleSupportLaw, ThrustPhases, ThrusterSet, WindowLaw};
pub use observation::{OBS_BASE, OBS_NAMES};
pub use reward::{InfoValue, StepInfo};
pub use vec_env::{VecEnv, VecStep};

use crate::error::BipedError;
use crate::model::{BipedState, Phase};
use crate::physics::kinematics::{foot_position, pinned_to_floating, Foot};
use crate::policies::action::{decode_action, normalise_thrust, ActionMode};
use crate::policies::baseline::VelocityRecoveryThrust;
use crate::policies::nmpc::{interval_margin, LabelConvergence, Nmpc, NmpcDecision, NmpcLabel, NmpcParams, NmpcVariant};
use crate::policies::stance_guard::{self, stance_guard_thrust, StanceGuardParams};
use crate::sim::hybrid::ThrustLaw;
use crate::sim::push::{Push, PUSH_PHASE_SPAN, PUSH_PHASE_START};
use crate::sim::record::{TerminationReason, Trajectory};
use crate::sim::single_support::{single_support_with_push, SsRun};
use crate::sim::start::{perturbed_start, seeded_rng, SeededRng};
use crate::sim::system::Biped;
use crate::sim::window::{ds_interval, DsAction, HipTorque};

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
    /// Single-support RK4 steps per control interval (`ds_interval / ss_step`), with
    /// `thrust_phases="gait"`.
    pub ss_steps_per_interval: u64,
}

impl EnvSpec {
    /// Validates the configuration and derives the bounds.
    pub fn new(sys: Biped, config: EnvConfig) -> Result<Self, BipedError> {
        config.validate()?;
        let sys = config.apply_model(&sys, 1.0, 1.0, [1.0; 4], 1.0, 1.0)?;
        let start = sys.nominal_start();
        let (obs_low, obs_high) = observation::observation_bounds(&sys, config.action_mode.dim(sys.model()));
        let thrust_range = sys.model().thrusters.iter().map(|t| (t.min_thrust(), t.max_thrust)).collect();
        let nominal_speed = nominal_speed(&sys)?;
        let settings = sys.settings();
        let ratio = settings.ds_interval / settings.ss_step;
        if config.thrust_phases == ThrustPhases::Gait && (ratio.round() < 1.0 || (ratio - ratio.round()).abs() > 1e-9) {
            return Err(BipedError::InvalidParameter {
                name: "thrust_phases",
                reason: format!("\"gait\" needs ds_interval a whole multiple of ss_step, got {ratio}"),
            });
        }
        let ss_steps_per_interval = ratio.round().max(1.0) as u64;
        Ok(Self { sys, config, start, obs_low, obs_high, thrust_range, nominal_speed, ss_steps_per_interval })
    }

    /// Length of the observation vector.
    pub fn obs_dim(&self) -> usize {
        self.obs_low.len()
    }

    /// Number of action entries (one per thruster, plus two hip torques in `full` mode).
    pub fn act_dim(&self) -> usize {
        self.config.action_mode.dim(self.sys.model())
    }

    /// Robot weight `M g` [N], the scale of the friction penalty.
    pub fn weight(&self) -> f64 {
        self.sys.model().total_mass() * self.sys.model().gravity
    }
}

/// One environment: mutable state plus its random generator.
#[derive(Debug)]
pub struct Env {
    spec: Arc<EnvSpec>,
    /// The system of the current episode: the spec's, or a domain-randomised copy.
    sys: Arc<Biped>,
    state: BipedState,
    rng: SeededRng,
    /// The NMPC baseline bound to this env and the model it plans on (built on first use, its plan
    /// reset with the episode).
    nmpc: Option<(Box<Nmpc>, NmpcModel)>,
    /// The NMPC decision of the current env step and what it was asked with: asking again before
    /// the env steps returns it (the plan advances once per env step; cleared by every step,
    /// reset and restore).
    nmpc_memo: Option<NmpcMemo>,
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
    /// The domain-randomisation draws of the current episode (None without randomisation).
    episode_draws: Option<[f64; 7]>,
    /// The single support in progress (`thrust_phases="gait"` only; between the window's end and
    /// the next impact).
    ss_run: Option<SsRun>,
}

/// What an NMPC decision was asked with, and the decision.
#[derive(Clone, Debug)]
struct NmpcMemo {
    request: (NmpcVariant, NmpcModel, SingleSupportThrust),
    decision: NmpcDecision,
}

/// Error of [`Env::step`] when called before `reset` or after the episode ended.
pub fn needs_reset_error() -> BipedError {
    BipedError::WrongPhase("the episode has ended (or never started): call reset() before step()".into())
}

impl Env {
    /// A new environment of the default system with the keyword parameters `config`, its
    /// generator seeded with `seed` (call [`Env::reset`] before stepping).
    pub fn new(config: EnvConfig, seed: u64) -> Result<Self, BipedError> {
        Ok(Self::with_spec(Arc::new(EnvSpec::new(Biped::default(), config)?), seed))
    }

    /// A new environment of `spec` (shared, for example by the sub-environments of a [`VecEnv`]),
    /// its generator seeded with `seed` (call [`Env::reset`] before stepping).
    pub fn with_spec(spec: Arc<EnvSpec>, seed: u64) -> Self {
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
            nmpc_memo: None,
            default_law: VelocityRecoveryThrust::default(),
            last_action,
            done: true,
            recording: None,
            gait_step_start: (0.0, 0.0),
            delayed_action: None,
            observation: vec![0.0; spec_obs_dim],
            episode_draws: None,
            ss_run: None,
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

    /// The system the episode runs on: the domain-randomised plant drawn at the last reset, the
    /// nominal one (`spec().sys`) without randomisation.
    pub fn plant(&self) -> &Biped {
        &self.sys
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
            let sys = episode_system(&self.spec, &u)?;
            self.episode_draws = Some(u);
            self.sys = Arc::new(sys);
            if matches!(self.nmpc, Some((_, NmpcModel::True))) {
                self.nmpc = None; // built again for the new plant
            }
        }
        self.state = perturbed_start(&self.sys, &mut self.rng, cfg.reset_noise_scale)?;
        if let Some((n, _)) = self.nmpc.as_mut() {
            n.reset();
        }
        self.nmpc_memo = None;
        self.last_action.fill(0.0);
        self.ss_run = None;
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
        let decoded = decode_action(sys.model(), cfg.action_mode, action)?;
        if self.done {
            return Err(needs_reset_error());
        }
        // The env steps: the next NMPC decision is a new one.
        self.nmpc_memo = None;
        let clipped: Vec<f64> = action.iter().map(|a| a.clamp(-1.0, 1.0)).collect();
        let delayed = if cfg.action_delay > 0 { self.delayed_action.replace(self.commanded(&clipped)) } else { None };
        let applied = delayed.as_deref().unwrap_or(&clipped);
        let (thrust, hip_torque, shielded) = if cfg.residual_actions {
            let input = self.residual_input(sys, applied)?;
            (input.thrust, input.hip_torque, input.shielded)
        } else if delayed.is_some() {
            let d = decode_action(sys.model(), cfg.action_mode, applied)?;
            (d.thrust, d.hip_torque, false)
        } else {
            (decoded.thrust, decoded.hip_torque, false)
        };
        let start_hip_x = self.state.qe[3];

        let mut info = StepInfo { thrust: thrust.clone(), shielded, ..Default::default() };
        let (state, termination, thrust_duration) = if self.state.phase == Phase::SingleSupport {
            self.single_support_interval(sys, &thrust, &mut info)?
        } else {
            self.window_interval(sys, &thrust, hip_torque, &mut info)?
        };
        self.state = state;
        self.last_action = clipped;
        info.thrust_energy = sys.model().thrusters.iter().zip(&info.thrust).map(|(t, &f)| t.power(f) * thrust_duration).sum();
        info.hip_advance = self.state.qe[3] - start_hip_x;
        if info.step_completed {
            let (t0, x0) = self.gait_step_start;
            let duration = self.state.time - t0;
            info.gait_step_speed = if duration > 0.0 { (self.state.qe[3] - x0) / duration } else { 0.0 };
            self.gait_step_start = (self.state.time, self.state.qe[3]);
        }

        info.reward(cfg, spec.weight(), &spec.thrust_range, spec.nominal_speed, spec.sys.model().friction, termination.is_some());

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

    /// What `clipped` commands in the current phase, as the delay holds it back: in single support
    /// the built-in controller drives the hips, so the torque entries (`"full"` mode) command
    /// nothing and are held as 0 (no correction of the built-in torques, or 0 N m). Otherwise
    /// a phase's ignored entries would reach the actuators only under a delay (docs/MODEL.md §16).
    fn commanded(&self, clipped: &[f64]) -> Vec<f64> {
        let mut held = clipped.to_vec();
        if self.state.phase == Phase::SingleSupport {
            held[self.sys.model().thrusters.len()..].fill(0.0);
        }
        held
    }

    /// One DS interval, and at the window's end the single support after it (with
    /// `thrust_phases="window"`) or its start (with `"gait"`): the state reached, the termination and
    /// how long the thrusters were on [s].
    fn window_interval(
        &mut self,
        sys: &Biped,
        thrust: &[f64],
        hip_torque: HipTorque,
        info: &mut StepInfo,
    ) -> Result<(BipedState, Option<TerminationReason>, f64), BipedError> {
        let start_time = self.state.time;
        let out = match numerical(ds_interval(sys, &self.state, &DsAction { thrust, hip_torque }, self.recording.as_mut()))? {
            None => return Ok((self.state.clone(), Some(TerminationReason::Numerical), 0.0)),
            Some(out) => out,
        };
        info.thrust = out.thrust.clone();
        info.min_friction_margin = out.min_friction_margin;
        info.min_stance_normal = out.min_stance_normal;
        info.hip_work = out.hip_work;
        // The thrusters are on for the DS interval only, up to a termination inside it.
        let thrust_duration = out.state.time - start_time;
        let stance = out.forces.stance.unwrap_or_default();
        info.stance_force = [stance.tangential, stance.normal];
        if let Some(rear) = out.forces.swing {
            info.rear_force = [rear.tangential, rear.normal];
        }
        info.rear_contact = out.state.rear_anchor.is_some();
        let mut termination = out.termination;
        let mut state = out.state;
        if termination.is_none() && out.events.window_end {
            info.window_end = true;
            info.record_invariance(&sys.invariance_error(&state));
            let push = self.draw_push();
            info.push = push.map_or(0.0, |p| p.impulse[0]);
            if self.spec.config.thrust_phases == ThrustPhases::Gait {
                match numerical(SsRun::begin(sys, &state, push, self.recording.as_mut()))? {
                    None => termination = Some(TerminationReason::Numerical),
                    Some(run) => {
                        termination = run.outcome().termination;
                        state = run.state().clone();
                        self.ss_run = (!run.finished()).then_some(run);
                    }
                }
            } else {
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
        Ok((state, termination, thrust_duration))
    }

    /// One control interval of single support under `thrust` (`thrust_phases="gait"`), up to the
    /// impact: the state reached, the termination and how long the thrusters were on [s].
    fn single_support_interval(
        &mut self,
        sys: &Biped,
        thrust: &[f64],
        info: &mut StepInfo,
    ) -> Result<(BipedState, Option<TerminationReason>, f64), BipedError> {
        let mut run = self.ss_run.take().ok_or_else(|| BipedError::WrongPhase("single support without a run in progress".into()))?;
        let steps = self.spec.ss_steps_per_interval;
        let advanced = numerical(
            run.set_thrust(sys, thrust, self.recording.as_mut()).and_then(|()| run.advance(sys, steps, self.recording.as_mut())),
        )?;
        if advanced.is_none() {
            return Ok((run.state().clone(), Some(TerminationReason::Numerical), 0.0));
        }
        let figures = *run.interval();
        info.thrust = run.thrust().to_vec();
        info.min_friction_margin = figures.min_friction_margin;
        info.min_stance_normal = figures.min_stance_normal;
        info.stance_force = [figures.stance_force.tangential, figures.stance_force.normal];
        info.hip_work = figures.hip_work;
        let state = run.state().clone();
        if !run.finished() {
            self.ss_run = Some(run);
            return Ok((state, None, figures.duration));
        }
        let outcome = run.outcome();
        info.step_completed = outcome.impact.is_some() && outcome.termination.is_none();
        Ok((state, outcome.termination, figures.duration))
    }

    /// The push of the coming single support, if one is drawn (three draws whenever pushes are on,
    /// so the generator advances the same way).
    fn draw_push(&mut self) -> Option<Push> {
        let cfg = &self.spec.config;
        if cfg.push_probability == 0.0 {
            return None;
        }
        let u: [f64; 3] = [self.rng.random_range(0.0..1.0), self.rng.random_range(0.0..=1.0), self.rng.random_range(-1.0..=1.0)];
        (u[0] < cfg.push_probability).then(|| Push {
            theta: PUSH_PHASE_START + PUSH_PHASE_SPAN * u[1],
            impulse: nalgebra::Vector2::new(cfg.push_impulse * u[2], 0.0),
        })
    }

    /// The physical input of a residual action (entries already clipped to [-1, 1]): the
    /// reference's normalised input (in the window the default thrust law's thrust and the built-in
    /// torques, or the NMPC's thrust and torques, by `residual_window`; in single support the
    /// thrusters off or the stance guard's thrust, by `residual_single_support`) plus
    /// `a_i * residual_thrust_scale` per thruster and `a * residual_torque_scale` on the torques,
    /// decoded like an absolute action; then the shield (`residual_shield`).
    fn residual_input(&mut self, sys: &Biped, action: &[f64]) -> Result<ResidualInput, BipedError> {
        let spec = Arc::clone(&self.spec);
        let cfg = &spec.config;
        let model = sys.model();
        let n = model.thrusters.len();
        // The reference laws work from the nominal model, like any controller on the robot (under
        // domain randomisation the episode's plant differs). One that meets singular dynamics leaves
        // the thrusters off: the interval itself then reports the failure.
        // In single support (`thrust_phases="gait"`) the default law, a window law, has no
        // thrust: the reference is the thrusters off or the stance guard (`residual_single_support`).
        let seen = nominal_view(&spec, &self.state);
        let law = SingleSupportThrust::from(cfg.residual_single_support);
        let in_window = self.state.phase != Phase::SingleSupport;
        // The reference as an absolute normalised action (the NMPC's as it decides it, the others'
        // thrust normalised on the plant's ranges, so that the plant applies their newtons).
        let mut reference = vec![0.0; spec.act_dim()];
        let nmpc_window = in_window && cfg.residual_window == WindowLaw::Nmpc;
        if nmpc_window {
            let nmpc = match &mut self.nmpc {
                Some((nmpc, _)) => nmpc,
                none => {
                    let params = NmpcParams::for_system(&spec.sys, cfg.action_mode);
                    &mut none.insert((Box::new(Nmpc::new(&spec.sys, params)?), NmpcModel::Nominal)).0
                }
            };
            reference = nmpc.decide(&spec.sys, &seen)?.action;
        } else {
            let mut thrust = vec![0.0; n];
            if in_window {
                if numerical(self.default_law.window_thrust(&spec.sys, &seen, &mut thrust))?.is_none() {
                    thrust.fill(0.0);
                }
            } else {
                (thrust, _) = single_support_thrust(&spec.sys, &seen, &law)?;
            }
            for (i, f) in thrust.iter().enumerate() {
                reference[i] = normalise_thrust(model, i, *f);
            }
        }
        let per_unit: Vec<f64> = model
            .thrusters
            .iter()
            .map(|t| if t.max_thrust > t.min_thrust() { 2.0 * cfg.residual_thrust_scale / (t.max_thrust - t.min_thrust()) } else { 0.0 })
            .chain([cfg.residual_torque_scale / model.torque_limit; 2])
            .collect();
        let corrected: Vec<f64> = reference.iter().zip(action).zip(&per_unit).map(|((r, a), u)| r + a * u).collect();
        let absolute = |normalised: &[f64]| -> Result<(Vec<f64>, HipTorque), BipedError> {
            let d = decode_action(model, cfg.action_mode, normalised)?;
            let hip_torque = match (cfg.action_mode, nmpc_window) {
                (ActionMode::Full, false) => {
                    HipTorque::BuiltinPlus(nalgebra::Vector2::new(action[n], action[n + 1]) * cfg.residual_torque_scale)
                }
                _ => d.hip_torque,
            };
            Ok((d.thrust, hip_torque))
        };
        let (mut thrust, mut hip_torque) = absolute(&corrected)?;
        let mut shielded = false;
        let (reference_thrust, mut reference_torque) = absolute(&reference)?;
        let backoff = cfg.residual_shield_friction_backoff;
        if cfg.residual_shield && backoff > 0.0 && in_window && !nmpc_window && cfg.action_mode == ActionMode::Full {
            // The default law's own input has the built-in torques alone: the shield checks the
            // torque corrections too, and an overridden step applies neither.
            reference_torque = HipTorque::BuiltinPlus(nalgebra::Vector2::zeros());
        }
        if cfg.residual_shield && (thrust != reference_thrust || hip_torque != reference_torque) {
            // The correction stands where it keeps what the reference keeps; elsewhere the
            // reference is in charge. Its input is taken as a zero action applies it (through the
            // action's normalisation), so that a zero action is never overridden; dynamics
            // singular at either input count as a breach.
            let keeps = match (in_window, &law) {
                (true, _) if nmpc_window => {
                    // The reference NMPC's force constraints, on the nominal model.
                    let mut params = self.nmpc.as_ref().expect("decided above").0.params.clone();
                    params.friction_backoff = params.friction_backoff.max(backoff);
                    let input = DsAction { thrust: &thrust, hip_torque };
                    numerical(interval_margin(&params, &spec.sys, &seen, &input))?.flatten().is_some_and(|m| m >= 0.0)
                }
                (true, _) if backoff > 0.0 => {
                    // The default law keeps no margins of its own: the correction must not lower
                    // the worst of the NMPC's force margins of the interval below the law's own
                    // input's (or below 0 where that keeps them), on the backed-off cone.
                    let mut params = NmpcParams::for_system(&spec.sys, cfg.action_mode);
                    params.friction_backoff = backoff;
                    let at = |thrust: &[f64], hip_torque| {
                        numerical(interval_margin(&params, &spec.sys, &seen, &DsAction { thrust, hip_torque })).map(Option::flatten)
                    };
                    match (at(&thrust, hip_torque)?, at(&reference_thrust, reference_torque)?) {
                        (Some(m), Some(m_law)) => m >= m_law.min(0.0),
                        (Some(_), None) => true,
                        (None, _) => false,
                    }
                }
                (false, SingleSupportThrust::Guard(params)) => {
                    // Where no thrust keeps every margin, the guard's worst one must not drop.
                    let params = StanceGuardParams { friction_backoff: backoff, ..*params };
                    let at = |f: &[f64]| numerical(stance_guard::worst_margin(&spec.sys, &seen, &params, f));
                    match (at(&thrust)?, at(&reference_thrust)?) {
                        (Some(m), Some(m_guard)) => m >= m_guard.min(0.0),
                        _ => false,
                    }
                }
                // Without a backoff the default law's corrections are not checked.
                _ => true,
            };
            if !keeps {
                (thrust, hip_torque) = (reference_thrust, reference_torque);
                shielded = true;
            }
        }
        Ok(ResidualInput { thrust, hip_torque, shielded })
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
        let mut thrust = vec![0.0; self.sys.model().thrusters.len()];
        // On the nominal model, as the residual reference (see `residual_input`); a window law, so
        // the thrusters are off in single support.
        if self.state.phase != Phase::SingleSupport {
            let seen = nominal_view(&self.spec, &self.state);
            self.default_law.window_thrust(&self.spec.sys, &seen, &mut thrust)?;
        }
        Ok(thrust.iter().enumerate().map(|(i, &f)| normalise_thrust(self.sys.model(), i, f)).collect())
    }

    /// The NMPC baseline's decision for the current state (its plan persists over the episode and
    /// advances once per env step: asking again before the env steps, with the same arguments,
    /// returns the same decision), by
    /// the NMPC `variant`: [`NmpcVariant::WindowOnly`] with the system's parameters
    /// ([`NmpcParams::for_system`]), or [`NmpcVariant::AcrossImpact`] with
    /// [`NmpcParams::across_impact`] (keeping the system's speed adaptation). Asking for the other
    /// variant than the bound one builds it anew (its plan starts over). `model`: the system it plans
    /// on, the nominal one or the episode's plant (they differ under domain randomisation only).
    /// In single support (`thrust_phases="gait"`) it uses the stance guard with its default
    /// parameters ([`SingleSupportThrust::default`]; see [`Env::nmpc_decision_with`]).
    pub fn nmpc_decision(&mut self, variant: NmpcVariant, model: NmpcModel) -> Result<NmpcDecision, BipedError> {
        self.nmpc_decision_with(variant, model, &SingleSupportThrust::default())
    }

    /// [`Env::nmpc_decision`] with the thrust of single support chosen by `single_support`: the
    /// stance guard ([`stance_guard_thrust`], on the same model the NMPC plans on) or the
    /// thrusters off (the paper's NMPC is a window controller).
    pub fn nmpc_decision_with(
        &mut self,
        variant: NmpcVariant,
        model: NmpcModel,
        single_support: &SingleSupportThrust,
    ) -> Result<NmpcDecision, BipedError> {
        self.check_nmpc_request(single_support)?;
        let request = (variant, model, *single_support);
        if let Some(memo) = self.nmpc_memo.as_ref().filter(|m| m.request == request) {
            return Ok(memo.decision.clone());
        }
        let decision = self.nmpc_decision_at_step(variant, model, single_support)?;
        self.nmpc_memo = Some(NmpcMemo { request, decision: decision.clone() });
        Ok(decision)
    }

    /// The NMPC parameters [`Env::nmpc_decision_with`] plans with, on the system `model` names.
    fn nmpc_params(&self, variant: NmpcVariant, model: NmpcModel, single_support: &SingleSupportThrust) -> NmpcParams {
        let planned: &Biped = match model {
            NmpcModel::Nominal => &self.spec.sys,
            NmpcModel::True => &self.sys,
        };
        let mode = self.spec.config.action_mode;
        let system = NmpcParams::for_system(planned, mode);
        let mut params = match variant {
            NmpcVariant::WindowOnly => system,
            NmpcVariant::AcrossImpact => {
                NmpcParams { speed_adaptation_gain: system.speed_adaptation_gain, ..NmpcParams::across_impact(mode) }
            }
        };
        params.friction_backoff = single_support.window_friction_backoff(params.friction_backoff);
        params
    }

    /// The checks shared by the NMPC's decision and its label.
    fn check_nmpc_request(&self, single_support: &SingleSupportThrust) -> Result<(), BipedError> {
        if let SingleSupportThrust::Guard(params) = single_support {
            params.validate()?;
        }
        if self.done {
            return Err(needs_reset_error());
        }
        if self.spec.config.residual_actions {
            return Err(BipedError::InvalidParameter {
                name: "residual_actions",
                reason: "the NMPC decides absolute inputs: bind it to an env with residual_actions=False".into(),
            });
        }
        Ok(())
    }

    /// The single-support decision of the NMPC baseline (`thrust_phases="gait"`), a function of
    /// the state: the stance guard's thrust or none.
    fn nmpc_single_support_decision(
        &self,
        planned: &Biped,
        seen: &BipedState,
        single_support: &SingleSupportThrust,
    ) -> Result<NmpcDecision, BipedError> {
        // The torque entries are the single-support controller's anyway.
        let started = std::time::Instant::now();
        let (thrust, status) = single_support_thrust(planned, seen, single_support)?;
        let mut action: Vec<f64> = thrust.iter().enumerate().map(|(i, &f)| normalise_thrust(self.sys.model(), i, f)).collect();
        action.resize(self.spec.act_dim(), 0.0);
        let mut decision = NmpcDecision::idle(action, &status);
        decision.solve_time = started.elapsed().as_secs_f64();
        Ok(decision)
    }

    /// A new decision of the running NMPC for the current env step (one real-time iteration).
    fn nmpc_decision_at_step(
        &mut self,
        variant: NmpcVariant,
        model: NmpcModel,
        single_support: &SingleSupportThrust,
    ) -> Result<NmpcDecision, BipedError> {
        let planned: &Biped = match model {
            NmpcModel::Nominal => &self.spec.sys,
            NmpcModel::True => &self.sys,
        };
        let params = self.nmpc_params(variant, model, single_support);
        let bound = self.nmpc.as_ref().map(|(n, m)| (n.params.variant, n.params.friction_backoff, *m));
        if bound != Some((variant, params.friction_backoff, model)) {
            self.nmpc = Some((Box::new(Nmpc::new(planned, params)?), model));
        }
        let seen = match model {
            NmpcModel::Nominal => nominal_view(&self.spec, &self.state),
            NmpcModel::True => Cow::Borrowed(&self.state),
        };
        if self.state.phase == Phase::SingleSupport {
            return self.nmpc_single_support_decision(planned, &seen, single_support);
        }
        let (nmpc, _) = self.nmpc.as_mut().expect("built above");
        nmpc.decide(planned, &seen)
    }

    /// The NMPC's history-independent label of the current state: the NMPC problem posed at this
    /// state alone (a fresh NMPC: its reference anchored at this state, no adapted speed offset,
    /// the increment cost about the env's last applied action, which the observation carries),
    /// solved from a cold start by repeating its QP step at this state until the plan moves by at
    /// most `tolerance` (normalised units, largest entry) or `max_iterations` steps were taken
    /// (see [`NmpcLabel::converged`]). In single support, the same stance-guard thrust as
    /// [`Env::nmpc_decision_with`]. The running NMPC is not touched.
    pub fn nmpc_label(
        &self,
        variant: NmpcVariant,
        model: NmpcModel,
        single_support: &SingleSupportThrust,
        convergence: &LabelConvergence,
    ) -> Result<NmpcLabel, BipedError> {
        self.check_nmpc_request(single_support)?;
        convergence.validate()?;
        let planned: &Biped = match model {
            NmpcModel::Nominal => &self.spec.sys,
            NmpcModel::True => &self.sys,
        };
        let seen = match model {
            NmpcModel::Nominal => nominal_view(&self.spec, &self.state),
            NmpcModel::True => Cow::Borrowed(&self.state),
        };
        if self.state.phase == Phase::SingleSupport {
            let decision = self.nmpc_single_support_decision(planned, &seen, single_support)?;
            return Ok(NmpcLabel { action: decision.action, iterations: 0, converged: true, last_change: 0.0 });
        }
        let params = self.nmpc_params(variant, model, single_support);
        // A cold NMPC of the running one's parameters: its across-impact model is built the same
        // way (deterministically), so a bound NMPC of the same parameters is cloned and reset.
        let mut cold = match self.nmpc.as_ref() {
            Some((n, m)) if *m == model && n.params == params => n.as_ref().clone(),
            _ => Nmpc::new(planned, params)?,
        };
        cold.reset();
        cold.converged_label(planned, &seen, &self.last_action, convergence)
    }

    /// Computes the observation of the current state (drawing its sensor noise, if any).
    fn write_observation(&mut self) {
        let spec = Arc::clone(&self.spec);
        let noise = spec.config.observation_noise_scale;
        let entries = if noise > 0.0 {
            let measured = observation::measured_state(&self.state, noise, &mut self.rng);
            observation::physical_entries(&self.sys, &spec.obs_low, &spec.obs_high, &measured)
        } else {
            observation::physical_entries(&self.sys, &spec.obs_low, &spec.obs_high, &self.state)
        };
        observation::write_observation(&entries, &self.last_action, &spec.obs_low, &spec.obs_high, &mut self.observation);
    }

    /// Writes the observation of the current state (the same on every call until the next step
    /// or reset, noise included).
    pub fn observe(&self, obs: &mut [f32]) {
        obs.copy_from_slice(&self.observation);
    }
}

/// The system of an episode with the domain-randomisation draws `u` (each in [-1, 1]): masses
/// `u[0..4]`, lengths `u[4]`, friction `u[5]`, thrust limit `u[6]`, each scaled by its keyword.
fn episode_system(spec: &EnvSpec, u: &[f64; 7]) -> Result<Biped, BipedError> {
    let cfg = &spec.config;
    let (rm, rl) = (cfg.randomize_masses, cfg.randomize_lengths);
    let masses = [1.0 + rm * u[0], 1.0 + rm * u[1], 1.0 + rm * u[2], 1.0 + rm * u[3]];
    cfg.apply_model(
        &spec.sys,
        1.0 + rl * u[4],
        1.0 + rl * u[4],
        masses,
        1.0 + cfg.randomize_friction * u[5],
        1.0 + cfg.randomize_thrust_limit * u[6],
    )
}

/// Mean hip speed of the nominal gait of `sys` [m/s]: the hip's advance over one step on the
/// nominal orbit, `L (sin q1_end - sin q1_start)` (the hip sits at the end of the stance leg),
/// over the orbit's step period (docs/MODEL.md §15). A property of the gait and the zero dynamics,
/// so that every model the env accepts has one, whether or not its window can hold the orbit.
pub fn nominal_speed(sys: &Biped) -> Result<f64, BipedError> {
    let advance = sys.model().leg_length * (sys.gait().q1_end.sin() - sys.gait().q1_start.sin());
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
    let model = &spec.sys.model();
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
            other => Err(BipedError::InvalidParameter {
                name: "model",
                reason: format!("unknown NMPC model {other:?}; valid: \"nominal\", \"true\""),
            }),
        }
    }
}

/// The NMPC baseline's thrust in single support (`thrust_phases="gait"`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SingleSupportThrust {
    /// The stance guard ([`stance_guard_thrust`]) with these parameters: the least thrust that
    /// keeps the stance foot's friction and normal-force margins now and after a design push (the
    /// default, with [`StanceGuardParams::default`]).
    Guard(StanceGuardParams),
    /// The thrusters off: the paper's NMPC acts in the DS window only.
    Off,
}

impl Default for SingleSupportThrust {
    fn default() -> Self {
        Self::Guard(StanceGuardParams::default())
    }
}

impl From<SingleSupportLaw> for SingleSupportThrust {
    /// The law by name, the guard with its default parameters.
    fn from(law: SingleSupportLaw) -> Self {
        match law {
            SingleSupportLaw::Off => Self::Off,
            SingleSupportLaw::Guard => Self::default(),
        }
    }
}

impl SingleSupportThrust {
    /// Parses `"guard"` (the stance guard with its default parameters) or `"off"`.
    pub fn parse(name: &str) -> Result<Self, BipedError> {
        Ok(SingleSupportLaw::parse_for("single_support", name)?.into())
    }

    /// [`SingleSupportThrust::parse`], the guard with `design_push` [N s] and `friction_backoff`
    /// [-] when given (the keywords of the Python API); either for `"off"` is refused.
    pub fn named(name: &str, design_push: Option<f64>, friction_backoff: Option<f64>) -> Result<Self, BipedError> {
        match Self::parse(name)? {
            Self::Guard(params) => {
                let params = StanceGuardParams {
                    design_push: design_push.unwrap_or(params.design_push),
                    friction_backoff: friction_backoff.unwrap_or(params.friction_backoff),
                    ..params
                };
                params.validate()?;
                Ok(Self::Guard(params))
            }
            Self::Off => match (design_push, friction_backoff) {
                (None, None) => Ok(Self::Off),
                (given, _) => Err(BipedError::InvalidParameter {
                    name: if given.is_some() { "design_push" } else { "friction_backoff" },
                    reason: "is the stance guard's: it needs single_support=\"guard\"".into(),
                }),
            },
        }
    }

    /// The backoff of the friction coefficient the NMPC's window plans on with this law, at
    /// least the guard's: a controller that keeps a reserve for a more slippery ground in single
    /// support keeps it in the window too.
    fn window_friction_backoff(&self, own: f64) -> f64 {
        match self {
            Self::Guard(params) => own.max(params.friction_backoff),
            Self::Off => own,
        }
    }
}

/// The input of a residual action ([`Env::residual_input`]).
struct ResidualInput {
    thrust: Vec<f64>,
    hip_torque: HipTorque,
    /// The shield (`residual_shield`) replaced the corrected input by the reference's.
    shielded: bool,
}

/// The thrust of the single-support law `law` at `seen` on the system `planned` (the model the
/// controller works from), and its status; the thrusters off where the dynamics are singular.
/// The NMPC baseline's single support and the guard reference of residual actions both use it.
fn single_support_thrust(planned: &Biped, seen: &BipedState, law: &SingleSupportThrust) -> Result<(Vec<f64>, String), BipedError> {
    let off = || vec![0.0; planned.model().thrusters.len()];
    Ok(match law {
        SingleSupportThrust::Off => (off(), "single support: thrusters off".to_string()),
        SingleSupportThrust::Guard(params) => match numerical(stance_guard_thrust(planned, seen, params))? {
            Some(d) => (d.thrust, format!("single support: stance guard, {}", d.status)),
            None => (off(), "single support: stance guard, singular dynamics".to_string()),
        },
    })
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

    fn core(config: EnvConfig, seed: u64) -> Env {
        Env::new(config, seed).unwrap()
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

    /// The pair robot with thrust through the gait, residual actions around the stance guard
    /// (corrections of up to 5 N), shielded, under a push of up to `push_impulse` [N s] in every
    /// single support.
    fn shielded_around_the_guard(push_impulse: f64) -> EnvConfig {
        EnvConfig {
            thrusters: ThrusterSet::Preset(crate::model::params::ThrusterPreset::Pair),
            thrust_phases: ThrustPhases::Gait,
            residual_actions: true,
            residual_single_support: SingleSupportLaw::Guard,
            residual_shield: true,
            residual_thrust_scale: 5.0,
            push_probability: 1.0,
            push_impulse,
            ..EnvConfig::default()
        }
    }

    /// The residual shield: under pushes, with corrections that take thrust away, a step the
    /// shield overrides applies the guard's thrust (what a zero action applies, from the same
    /// snapshot), and every correction it lets through keeps the guard's worst margin (at least
    /// 0, or the guard's own); a zero action is never overridden.
    #[test]
    fn the_shield_keeps_the_guards_margins() {
        let mut env = core(shielded_around_the_guard(0.08), 5);
        let mut o = vec![0.0f32; env.spec().obs_dim()];
        env.reset(Some(5), &mut o).unwrap();
        let params = StanceGuardParams::default();
        let (mut overridden, mut passed) = (0, 0);
        for k in 0..600 {
            let action = if k % 3 == 0 { [-1.0, -1.0] } else { [0.6, -0.8] };
            let saved = env.snapshot();
            let before = env.state().clone();
            let zero = env.step(&[0.0, 0.0], &mut o).unwrap();
            assert!(!zero.shielded, "a zero action is the guard's thrust");
            env.restore(&saved).unwrap();
            let info = env.step(&action, &mut o).unwrap();
            if before.phase == Phase::SingleSupport {
                let sys = &env.spec().sys;
                if info.shielded {
                    assert_eq!(info.thrust, zero.thrust);
                    overridden += 1;
                } else {
                    let kept = stance_guard::worst_margin(sys, &before, &params, &info.thrust).unwrap();
                    let guard_kept = stance_guard::worst_margin(sys, &before, &params, &zero.thrust).unwrap();
                    assert!(kept >= guard_kept.min(0.0), "step {k}: {kept} against {guard_kept}");
                    passed += 1;
                }
            } else {
                assert!(!info.shielded, "the shield acts in single support only");
            }
            if info.terminated || info.truncated {
                env.reset(None, &mut o).unwrap();
            }
        }
        assert!(overridden > 10 && passed > 10, "both branches exercised: {overridden} overridden, {passed} passed");
    }

    /// The shield on a backed-off cone (`residual_shield_friction_backoff`), around the guard and
    /// the default window law: every correction it lets through keeps the reference's margins on
    /// the cone `(1 - b) mu` (at least 0, or the reference input's own where that is below 0), in
    /// single support the guard's, in the window the NMPC's interval margins of the corrected
    /// input against the law's own; every step it overrides applies the reference's input (the
    /// state a zero action reaches from the same snapshot); a zero action is never overridden.
    #[test]
    fn the_backed_off_shield_keeps_the_margins_of_a_lower_friction() {
        let backoff = 0.2;
        let config =
            EnvConfig { action_mode: ActionMode::Full, residual_shield_friction_backoff: backoff, ..shielded_around_the_guard(0.04) };
        let mut env = core(config, 7);
        let mut o = vec![0.0f32; env.spec().obs_dim()];
        env.reset(Some(7), &mut o).unwrap();
        let sys = env.spec().sys.clone();
        let guard = StanceGuardParams { friction_backoff: backoff, ..StanceGuardParams::default() };
        let mut window = NmpcParams::for_system(&sys, ActionMode::Full);
        window.friction_backoff = backoff;
        let (mut overridden, mut passed) = ([0, 0], [0, 0]);
        for k in 0..900 {
            let action = match k % 3 {
                0 => [-1.0, 1.0, 1.0, -1.0],
                1 => [0.5, 0.8, -0.6, 0.9],
                _ => [0.2, -0.3, 0.1, 0.1],
            };
            let saved = env.snapshot();
            let before = env.state().clone();
            let zero = env.step(&[0.0; 4], &mut o).unwrap();
            let zero_state = env.state().clone();
            assert!(!zero.shielded, "a zero action is the reference");
            env.restore(&saved).unwrap();
            let info = env.step(&action, &mut o).unwrap();
            let in_window = usize::from(before.phase != Phase::SingleSupport);
            let seen = nominal_view(env.spec(), &before);
            if info.shielded {
                assert!(info.thrust == zero.thrust && env.state().qe == zero_state.qe && env.state().qde == zero_state.qde, "step {k}");
                overridden[in_window] += 1;
            } else if in_window == 0 {
                let kept = stance_guard::worst_margin(&sys, &seen, &guard, &info.thrust).unwrap();
                let guard_kept = stance_guard::worst_margin(&sys, &seen, &guard, &zero.thrust).unwrap();
                assert!(kept >= guard_kept.min(0.0), "step {k}: {kept} against {guard_kept}");
                passed[0] += 1;
            } else {
                let torque = HipTorque::BuiltinPlus(nalgebra::Vector2::new(action[2], action[3]));
                let kept = interval_margin(&window, &sys, &seen, &DsAction { thrust: &info.thrust, hip_torque: torque }).unwrap();
                let law = HipTorque::BuiltinPlus(nalgebra::Vector2::zeros());
                let law_kept = interval_margin(&window, &sys, &seen, &DsAction { thrust: &zero.thrust, hip_torque: law }).unwrap();
                match (kept, law_kept) {
                    (Some(m), Some(m_law)) => assert!(m >= m_law.min(0.0), "step {k}: {m} against {m_law}"),
                    (kept, law_kept) => assert!(kept.is_some() && law_kept.is_none(), "step {k}: {kept:?} against {law_kept:?}"),
                }
                passed[1] += 1;
            }
            if info.terminated || info.truncated {
                env.reset(None, &mut o).unwrap();
            }
        }
        // Both phases, both branches.
        assert!(overridden.iter().chain(&passed).all(|&n| n > 5), "overridden {overridden:?}, passed {passed:?}");
    }

    /// Under `action_delay = 1` an action's hip-torque entries chosen in single support (where they
    /// are ignored) never reach the hips: the walk is bit for bit the one with them at 0. Those
    /// chosen in the window do act one interval late.
    #[test]
    fn a_delayed_single_support_action_commands_no_hip_torque() {
        let config = EnvConfig {
            action_mode: ActionMode::Full,
            thrusters: ThrusterSet::Preset(crate::model::params::ThrusterPreset::Pair),
            thrust_phases: ThrustPhases::Gait,
            residual_actions: true,
            action_delay: 1,
            ..EnvConfig::default()
        };
        // The thrust entries leave the reference thrust as it is.
        let walk = |torque: &dyn Fn(usize, Phase) -> [f64; 2]| {
            let mut env = core(config.clone(), 3);
            let mut o = vec![0.0f32; env.spec().obs_dim()];
            env.reset(Some(3), &mut o).unwrap();
            let mut states = Vec::new();
            for k in 0..400 {
                let [a, b] = torque(k, env.state().phase);
                let info = env.step(&[0.0, 0.0, a, b], &mut o).unwrap();
                assert!(!info.terminated, "step {k}: {:?}", info.termination);
                states.push(env.state().clone());
            }
            states
        };
        let zero = walk(&|_, _| [0.0, 0.0]);
        let junk_in_single_support = walk(&|k, phase| if phase == Phase::SingleSupport { [1.0, -((k % 3) as f64)] } else { [0.0, 0.0] });
        let junk_in_window = walk(&|_, phase| if phase == Phase::SingleSupport { [0.0, 0.0] } else { [0.3, -0.3] });
        assert!(zero.last().unwrap().gait_steps >= 2, "the walk crosses impacts and windows");
        assert!(zero.iter().zip(&junk_in_single_support).all(|(a, b)| a.qe == b.qe && a.time == b.time));
        assert!(zero.iter().zip(&junk_in_window).any(|(a, b)| a.qe != b.qe), "window torques act");
    }

    /// The pair robot with thrust through the gait, residual actions around the NMPC baseline:
    /// the guard in single support, the NMPC in the window.
    fn around_the_baseline(shield: bool) -> EnvConfig {
        EnvConfig {
            action_mode: ActionMode::Full,
            thrusters: ThrusterSet::Preset(crate::model::params::ThrusterPreset::Pair),
            thrust_phases: ThrustPhases::Gait,
            residual_actions: true,
            residual_single_support: SingleSupportLaw::Guard,
            residual_window: WindowLaw::Nmpc,
            residual_shield: shield,
            residual_thrust_scale: 5.0,
            randomize_masses: 0.2,
            push_probability: 1.0,
            push_impulse: 0.04,
            ..EnvConfig::default()
        }
    }

    /// A zero residual action around the baseline walks bit for bit as the baseline itself (the
    /// guarded window-only NMPC on the nominal model, in an env of absolute actions), with the
    /// shield on or off, on a randomised plant under pushes.
    #[test]
    fn a_zero_residual_around_the_nmpc_is_the_nmpc() {
        let absolute = EnvConfig {
            residual_actions: false,
            residual_single_support: SingleSupportLaw::Off,
            residual_window: WindowLaw::Default,
            residual_shield: false,
            ..around_the_baseline(false)
        };
        let mut baseline = core(absolute, 4);
        let mut o = vec![0.0f32; baseline.spec().obs_dim()];
        baseline.reset(Some(4), &mut o).unwrap();
        let baseline_states: Vec<BipedState> = (0..300)
            .map(|_| {
                let d = baseline.nmpc_decision(NmpcVariant::WindowOnly, NmpcModel::Nominal).unwrap();
                assert!(!baseline.step(&d.action, &mut o).unwrap().terminated);
                baseline.state().clone()
            })
            .collect();
        assert!(baseline.state().gait_steps >= 2, "windows and single supports");
        for shield in [false, true] {
            let mut residual = core(around_the_baseline(shield), 4);
            residual.reset(Some(4), &mut o).unwrap();
            for (k, expected) in baseline_states.iter().enumerate() {
                let info = residual.step(&[0.0; 4], &mut o).unwrap();
                assert!(!info.shielded);
                assert!(residual.state().qe == expected.qe && residual.state().qde == expected.qde, "step {k}");
            }
        }
    }

    /// The shield in the window: a correction it lets through keeps the NMPC's force margins at
    /// the interval's start and end (checked with an NMPC of its own, which plans afresh as the
    /// env's does after a restore), one it overrides applies the NMPC's inputs (the state a zero
    /// action reaches from the same snapshot).
    #[test]
    fn the_window_shield_keeps_the_nmpcs_margins() {
        // On a ground of low friction, where the margins bind.
        let mut env = core(EnvConfig { friction: 0.22, ..around_the_baseline(true) }, 6);
        let mut o = vec![0.0f32; env.spec().obs_dim()];
        env.reset(Some(6), &mut o).unwrap();
        let sys = env.spec().sys.clone();
        let params = NmpcParams::for_system(&sys, ActionMode::Full);
        let per_unit = [2.0 * 5.0 / 60.0, 2.0 * 5.0 / 60.0, 1.0 / sys.model().torque_limit, 1.0 / sys.model().torque_limit];
        let (mut overridden, mut passed) = (0, 0);
        for k in 0..900 {
            let action = if k % 2 == 0 { [-1.0, 1.0, 1.0, -1.0] } else { [0.3, -0.2, 0.1, 0.2] };
            let saved = env.snapshot();
            let before = env.state().clone();
            env.restore(&saved).unwrap();
            let zero = env.step(&[0.0; 4], &mut o).unwrap();
            let zero_state = env.state().clone();
            env.restore(&saved).unwrap();
            let info = env.step(&action, &mut o).unwrap();
            if before.phase != Phase::SingleSupport {
                assert!(!zero.shielded, "a zero action is the NMPC's");
                if info.shielded {
                    assert!(info.thrust == zero.thrust && env.state().qe == zero_state.qe && env.state().qde == zero_state.qde);
                    overridden += 1;
                } else {
                    let seen = nominal_view(env.spec(), &before);
                    let mut own = Nmpc::new(&sys, params.clone()).unwrap();
                    let reference = own.decide(&sys, &seen).unwrap().action;
                    let corrected: Vec<f64> = reference.iter().zip(&action).zip(&per_unit).map(|((r, a), u)| r + a * u).collect();
                    let d = decode_action(sys.model(), ActionMode::Full, &corrected).unwrap();
                    let input = DsAction { thrust: &d.thrust, hip_torque: d.hip_torque };
                    let margin = interval_margin(&params, &sys, &seen, &input).unwrap();
                    assert!(margin.is_some_and(|m| m >= 0.0), "step {k}: {margin:?}");
                    passed += 1;
                }
            }
            if info.terminated || info.truncated {
                env.reset(None, &mut o).unwrap();
            }
        }
        assert!(overridden > 5 && passed > 5, "both branches exercised: {overridden} overridden, {passed} passed");
    }

    /// The guard's friction backoff is a guard option ("off" takes neither of its options), and
    /// the window NMPC bound with such a guard plans on at least that backoff; changing it
    /// rebuilds the NMPC.
    #[test]
    fn the_guards_friction_backoff_reaches_the_window_nmpc() {
        assert!(SingleSupportThrust::named("off", None, Some(0.2)).is_err());
        assert!(SingleSupportThrust::named("off", Some(0.04), None).is_err());
        assert!(SingleSupportThrust::named("guard", None, Some(1.0)).is_err());
        assert!(SingleSupportThrust::named("guard", None, Some(f64::NAN)).is_err());
        let backed_off = SingleSupportThrust::named("guard", None, Some(0.2)).unwrap();
        let SingleSupportThrust::Guard(params) = backed_off else { panic!("a guard") };
        assert_eq!((params.friction_backoff, params.design_push), (0.2, StanceGuardParams::default().design_push));
        let mut a = core(EnvConfig::default(), 2);
        let mut o = vec![0.0f32; a.spec().obs_dim()];
        a.reset(Some(2), &mut o).unwrap();
        let own = NmpcParams::for_system(&a.spec.sys, ActionMode::Thrust).friction_backoff;
        assert!(own < 0.2);
        let small = SingleSupportThrust::named("guard", None, Some(own / 2.0)).unwrap();
        for (law, expected) in [(SingleSupportThrust::default(), own), (backed_off, 0.2), (SingleSupportThrust::Off, own), (small, own)] {
            a.nmpc_decision_with(NmpcVariant::WindowOnly, NmpcModel::Nominal, &law).unwrap();
            assert_eq!(a.nmpc.as_ref().expect("bound").0.params.friction_backoff, expected);
        }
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
        let thrust = [decode_action(sys.model(), ActionMode::Thrust, &[-0.1]).unwrap().thrust[0]];
        let mut reference = Trajectory::default();
        let mut s = start;
        while s.gait_steps < 2 {
            s = match s.phase {
                Phase::Window { .. } => {
                    ds_interval(sys, &s, &DsAction { thrust: &thrust, hip_torque: HipTorque::Builtin }, Some(&mut reference)).unwrap().state
                }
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
