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
pub mod laws;
pub mod nmpc_baseline;
pub mod observation;
pub mod reference;
pub mod residual;
pub mod reward;
pub mod snapshot;
pub mod value;
pub mod vec_env;

use std::borrow::Cow;
use std::sync::Arc;

use rand::RngExt;

pub use config::{ConfigKind, ConfigValue, EnvConfig, ListedThruster, ThrustPhases, ThrusterSet};
pub use laws::{SingleSupportLaw, WindowLaw};
pub use nmpc_baseline::{NmpcModel, NmpcOptions};
pub use observation::{OBS_BASE, OBS_NAMES};
pub use residual::{ResidualConfig, ShieldConfig};
pub use reward::{InfoValue, StepInfo};
pub use vec_env::{VecEnv, VecStep};

use crate::error::BipedError;
use crate::model::{BipedState, Phase};
use crate::physics::kinematics::{foot_position, pinned_to_floating, Foot};
use crate::policies::action::{decode_action, normalise_thrust, ActionMode};
use crate::policies::baseline::VelocityRecoveryThrust;
use crate::policies::nmpc::{Nmpc, NmpcParams};
use crate::sim::hybrid::ThrustLaw;
use crate::sim::push::{Push, PUSH_PHASE_SPAN, PUSH_PHASE_START};
use crate::sim::record::{TerminationReason, Trajectory};
use crate::sim::single_support::{single_support_with_push, SsRun};
use crate::sim::start::{perturbed_start, seeded_rng, SeededRng};
use crate::sim::system::Biped;
use crate::sim::window::{ds_interval, DsAction, HipTorque};
use reference::{numerical, DefaultWindowLaw, NmpcWindow, PhysicalInput, ReferenceInput};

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
    /// Thrust range of each thruster `(min, max)` \[N\].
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

    /// Robot weight `M g` \[N\], the scale of the friction penalty.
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
    nmpc_memo: Option<nmpc_baseline::NmpcMemo>,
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
        let (thrust, hip_torque, shielded) = if let Some(residual) = &cfg.residual {
            let (input, shielded) = self.residual_input(sys, residual, applied)?;
            (input.thrust, input.hip_torque, shielded)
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

    /// The physical input of a residual action (entries already clipped to [-1, 1]) around the
    /// reference of the current phase ([`reference::residual_input`]): in the window the default
    /// thrust law and the built-in torques or the NMPC (`residual.window`), in single support the
    /// single-support law (`residual.single_support`), all on the nominal model.
    fn residual_input(&mut self, sys: &Biped, residual: &ResidualConfig, action: &[f64]) -> Result<(PhysicalInput, bool), BipedError> {
        let spec = Arc::clone(&self.spec);
        let mode = spec.config.action_mode;
        // The reference laws work from the nominal model, like any controller on the robot (under
        // domain randomisation the episode's plant differs).
        let seen = nominal_view(&spec, &self.state);
        let mut single_support = residual.single_support;
        let reference: &mut dyn ReferenceInput = if self.state.phase == Phase::SingleSupport {
            &mut single_support
        } else if residual.window == WindowLaw::Nmpc {
            let nmpc = match &mut self.nmpc {
                Some((nmpc, _)) => nmpc,
                none => &mut none.insert((Box::new(Nmpc::new(&spec.sys, NmpcParams::for_system(&spec.sys, mode))?), NmpcModel::Nominal)).0,
            };
            &mut NmpcWindow { nmpc }
        } else {
            &mut DefaultWindowLaw { law: &mut self.default_law, action_mode: mode }
        };
        reference::residual_input(reference, residual, mode, &spec.sys, &seen, sys, action)
    }

    /// The default thrust law's action (thrust-only mode) for the current state: the level that
    /// returns the nominal stance velocity at the window's end (docs/MODEL.md §10), normalised.
    pub fn default_law_action(&mut self) -> Result<Vec<f64>, BipedError> {
        if self.done {
            return Err(needs_reset_error());
        }
        if self.spec.config.residual.is_some() {
            // The reference of a residual action is the default law (and the built-in torques).
            return Ok(vec![0.0; self.spec.act_dim()]);
        }
        if self.spec.config.action_mode != ActionMode::Thrust {
            return Err(BipedError::InvalidParameter {
                name: "action_mode",
                reason: "the default thrust law drives the thrusters only (action_mode=\"thrust\", or a residual option)".into(),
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

#[cfg(test)]
mod tests;
