//! Python bindings of the thruster-assisted biped, imported as `thruster_biped._core`.
//!
//! Thin by design: the environment semantics live in [`envcore`] (plain Rust); this file converts
//! arguments and results, releases the GIL around every simulation call, keeps Rust panics from
//! reaching Python (they become `thruster_biped.InternalError`) and maps the core's
//! [`BipedError`] to the Python exception hierarchy in one place, [`to_pyerr`].

mod envcore;
mod model_api;
mod policy_api;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Arc;

use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyList, PyTuple, PyType};
use rayon::prelude::*;
use thruster_biped_core::simulation::EventKind;
use thruster_biped_core::{ActionMode, Biped, BipedError, NmpcDecision, NmpcVariant};

use envcore::{EnvConfig, EnvCore, EnvSpec, NmpcModel, StepInfo, OBS_NAMES};

// ---------------------------------------------------------------------------------------------
// Exceptions

/// The Python exception classes, created once at import (they need multiple inheritance, e.g.
/// `InvalidParameterError(ThrusterBipedError, ValueError)`, which `create_exception!` cannot do).
struct ErrorTypes {
    base: Py<PyType>,
    invalid: Py<PyType>,
    numerical: Py<PyType>,
    state: Py<PyType>,
    internal: Py<PyType>,
}

static ERROR_TYPES: PyOnceLock<ErrorTypes> = PyOnceLock::new();

fn error_types(py: Python<'_>) -> PyResult<&ErrorTypes> {
    ERROR_TYPES.get_or_try_init(py, || {
        let builtins = py.import("builtins")?;
        let type_ = builtins.getattr("type")?;
        let make = |name: &str, bases: Vec<Bound<'_, PyAny>>, doc: &str| -> PyResult<Py<PyType>> {
            let dict = PyDict::new(py);
            dict.set_item("__module__", "thruster_biped")?;
            dict.set_item("__doc__", doc)?;
            let bases = PyTuple::new(py, bases)?;
            Ok(type_.call1((name, bases, dict))?.cast_into::<PyType>()?.unbind())
        };
        let exception = builtins.getattr("Exception")?;
        let base = make("ThrusterBipedError", vec![exception], "Base class of every error raised by thruster_biped.")?;
        let b = || base.bind(py).clone().into_any();
        let invalid = make(
            "InvalidParameterError",
            vec![b(), builtins.getattr("ValueError")?],
            "A parameter, keyword argument, action or state is out of its domain (wrong shape, NaN, ...).",
        )?;
        let numerical = make(
            "NumericalError",
            vec![b(), builtins.getattr("ArithmeticError")?],
            "The dynamics could not be solved (singular mass matrix or contact system).",
        )?;
        let state = make(
            "SimulationStateError",
            vec![b(), builtins.getattr("RuntimeError")?],
            "The call does not fit the simulator's state (e.g. step() before reset() or after the episode ended).",
        )?;
        let internal = make(
            "InternalError",
            vec![b(), builtins.getattr("RuntimeError")?],
            "A bug in the Rust core (a panic); the simulator state is unchanged. Please report it.",
        )?;
        Ok(ErrorTypes { base, invalid, numerical, state, internal })
    })
}

/// Why a guarded call failed.
pub(crate) enum Failure {
    Core(BipedError),
    Panic(String),
    /// Already a Python exception (raised by the binding's own checks or conversions).
    Python(PyErr),
}

impl From<BipedError> for Failure {
    fn from(e: BipedError) -> Self {
        Failure::Core(e)
    }
}

impl From<PyErr> for Failure {
    fn from(e: PyErr) -> Self {
        Failure::Python(e)
    }
}

/// THE mapping from core errors to Python exceptions.
pub(crate) fn to_pyerr(py: Python<'_>, failure: Failure) -> PyErr {
    let types = match error_types(py) {
        Ok(t) => t,
        Err(e) => return e,
    };
    let (ty, message) = match failure {
        Failure::Python(e) => return e,
        Failure::Panic(msg) => (&types.internal, format!("internal error in the Rust core (panic): {msg}")),
        Failure::Core(e) => {
            let ty = match &e {
                BipedError::InvalidParameter { .. }
                | BipedError::NonFinite { .. }
                | BipedError::WrongLength { .. }
                | BipedError::GaitFormat(_) => &types.invalid,
                BipedError::Singular { .. } => &types.numerical,
                BipedError::WrongPhase(_) => &types.state,
                #[allow(unreachable_patterns)]
                _ => &types.base,
            };
            (ty, e.to_string())
        }
    };
    PyErr::from_type(ty.bind(py).clone(), message)
}

pub(crate) fn invalid(py: Python<'_>, message: String) -> PyErr {
    match error_types(py) {
        Ok(t) => PyErr::from_type(t.invalid.bind(py).clone(), message),
        Err(e) => e,
    }
}

/// Runs `f`, turning a panic into [`Failure::Panic`].
pub(crate) fn guarded<T>(f: impl FnOnce() -> Result<T, BipedError>) -> Result<T, Failure> {
    catch_panic(f)
}

/// THE place where Rust panics are caught (for [`guarded`] and [`shielded`]), so none reaches
/// Python as pyo3's `PanicException` (a `BaseException`).
fn catch_panic<T, E: Into<Failure>>(f: impl FnOnce() -> Result<T, E>) -> Result<T, Failure> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r.map_err(Into::into),
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic payload".into());
            Err(Failure::Panic(msg))
        }
    }
}

/// [`guarded`] for a whole Python entry point (a method body that holds the GIL): a panic in the
/// binding's own code becomes `InternalError` too.
pub(crate) fn shielded<T>(py: Python<'_>, f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    catch_panic(f).map_err(|e| to_pyerr(py, e))
}

/// [`guarded`] with the GIL released.
pub(crate) fn detached<T: Send>(py: Python<'_>, f: impl FnOnce() -> Result<T, BipedError> + Send) -> PyResult<T> {
    py.detach(|| guarded(f)).map_err(|e| to_pyerr(py, e))
}

// ---------------------------------------------------------------------------------------------
// Configuration

const CONFIG_KEYS: [&str; 25] = [
    "max_gait_steps",
    "reset_noise_scale",
    "action_mode",
    "invariance_weight",
    "friction_weight",
    "friction_margin_threshold",
    "thrust_weight",
    "step_bonus",
    "termination_penalty",
    "speed_weight",
    "residual_actions",
    "residual_thrust_scale",
    "residual_torque_scale",
    "observation_noise_scale",
    "action_delay",
    "friction",
    "max_thrust",
    "torque_limit",
    "single_support_torque_limit",
    "randomize_masses",
    "randomize_lengths",
    "randomize_friction",
    "randomize_thrust_limit",
    "push_probability",
    "push_impulse",
];

fn config_dict<'py>(py: Python<'py>, c: &EnvConfig) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("max_gait_steps", c.max_gait_steps)?;
    d.set_item("reset_noise_scale", c.reset_noise_scale)?;
    d.set_item("action_mode", c.action_mode.as_str())?;
    d.set_item("invariance_weight", c.invariance_weight)?;
    d.set_item("friction_weight", c.friction_weight)?;
    d.set_item("friction_margin_threshold", c.friction_margin_threshold)?;
    d.set_item("thrust_weight", c.thrust_weight)?;
    d.set_item("step_bonus", c.step_bonus)?;
    d.set_item("termination_penalty", c.termination_penalty)?;
    d.set_item("speed_weight", c.speed_weight)?;
    d.set_item("residual_actions", c.residual_actions)?;
    d.set_item("residual_thrust_scale", c.residual_thrust_scale)?;
    d.set_item("residual_torque_scale", c.residual_torque_scale)?;
    d.set_item("observation_noise_scale", c.observation_noise_scale)?;
    d.set_item("action_delay", c.action_delay)?;
    d.set_item("friction", c.friction)?;
    d.set_item("max_thrust", c.max_thrust)?;
    d.set_item("torque_limit", c.torque_limit)?;
    d.set_item("single_support_torque_limit", c.single_support_torque_limit)?;
    d.set_item("randomize_masses", c.randomize_masses)?;
    d.set_item("randomize_lengths", c.randomize_lengths)?;
    d.set_item("randomize_friction", c.randomize_friction)?;
    d.set_item("randomize_thrust_limit", c.randomize_thrust_limit)?;
    d.set_item("push_probability", c.push_probability)?;
    d.set_item("push_impulse", c.push_impulse)?;
    Ok(d)
}

/// Reads the keyword parameters; unknown keys are a `TypeError` listing the valid ones, values
/// of the wrong type or out of range an `InvalidParameterError` (a `ValueError`).
fn parse_config(py: Python<'_>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<EnvConfig> {
    let mut c = EnvConfig::default();
    let Some(kwargs) = kwargs else { return Ok(c) };
    for (key, value) in kwargs.iter() {
        let key: String = key.extract()?;
        let real = |v: &Bound<'_, PyAny>| -> PyResult<f64> {
            if v.is_instance_of::<pyo3::types::PyBool>() {
                return Err(invalid(py, format!("`{key}` must be a real number, got a bool")));
            }
            v.extract::<f64>().map_err(|_| invalid(py, format!("`{key}` must be a real number, got {v}")))
        };
        match key.as_str() {
            "max_gait_steps" => {
                let bad = || invalid(py, format!("`max_gait_steps` must be an integer >= 1, got {value}"));
                if value.is_instance_of::<pyo3::types::PyBool>() {
                    return Err(bad());
                }
                c.max_gait_steps = value.extract::<u32>().map_err(|_| bad())?;
            }
            "reset_noise_scale" => c.reset_noise_scale = real(&value)?,
            "invariance_weight" => c.invariance_weight = real(&value)?,
            "action_mode" => {
                let name: String =
                    value.extract().map_err(|_| invalid(py, format!("`action_mode` must be a string, got {value}")))?;
                c.action_mode = ActionMode::parse(&name).map_err(|e| to_pyerr(py, Failure::Core(e)))?;
            }
            "friction_weight" => c.friction_weight = real(&value)?,
            "friction_margin_threshold" => c.friction_margin_threshold = real(&value)?,
            "thrust_weight" => c.thrust_weight = real(&value)?,
            "step_bonus" => c.step_bonus = real(&value)?,
            "termination_penalty" => c.termination_penalty = real(&value)?,
            "speed_weight" => c.speed_weight = real(&value)?,
            "residual_actions" => {
                if !value.is_instance_of::<pyo3::types::PyBool>() {
                    return Err(invalid(py, format!("`residual_actions` must be a bool, got {value}")));
                }
                c.residual_actions = value.extract::<bool>()?;
            }
            "residual_thrust_scale" => c.residual_thrust_scale = real(&value)?,
            "residual_torque_scale" => c.residual_torque_scale = real(&value)?,
            "observation_noise_scale" => c.observation_noise_scale = real(&value)?,
            "action_delay" => {
                let bad = || invalid(py, format!("`action_delay` must be the integer 0 or 1, got {value}"));
                if value.is_instance_of::<pyo3::types::PyBool>() {
                    return Err(bad());
                }
                c.action_delay = value.extract::<u32>().map_err(|_| bad())?;
            }
            "friction" => c.friction = real(&value)?,
            "max_thrust" => c.max_thrust = real(&value)?,
            "torque_limit" => c.torque_limit = real(&value)?,
            "single_support_torque_limit" => {
                c.single_support_torque_limit = if value.is_none() { f64::INFINITY } else { real(&value)? }
            }
            "randomize_masses" => c.randomize_masses = real(&value)?,
            "randomize_lengths" => c.randomize_lengths = real(&value)?,
            "randomize_friction" => c.randomize_friction = real(&value)?,
            "randomize_thrust_limit" => c.randomize_thrust_limit = real(&value)?,
            "push_probability" => c.push_probability = real(&value)?,
            "push_impulse" => c.push_impulse = real(&value)?,
            other => {
                return Err(PyTypeError::new_err(format!(
                    "unknown keyword argument `{other}`; valid ones are: {}",
                    CONFIG_KEYS.join(", ")
                )))
            }
        }
    }
    c.validate().map_err(|e| to_pyerr(py, Failure::Core(e)))?;
    Ok(c)
}

fn make_spec(py: Python<'_>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Arc<EnvSpec>> {
    let config = parse_config(py, kwargs)?;
    let spec = detached(py, move || EnvSpec::new(Biped::default(), config))?;
    Ok(Arc::new(spec))
}

fn seed_value(py: Python<'_>, seed: &Bound<'_, PyAny>) -> PyResult<u64> {
    let bad = || invalid(py, format!("seed must be an integer in [0, 2**64), got {seed}"));
    if seed.is_instance_of::<pyo3::types::PyBool>() {
        return Err(bad());
    }
    seed.extract::<u64>().map_err(|_| bad())
}

/// Most sub-environments of one vector env (about 6.5 kB of state each, so 0.4 GB at the limit):
/// a larger `num_envs` is an `InvalidParameterError`, not an allocation that aborts the process.
pub const MAX_NUM_ENVS: usize = 1 << 16;

fn num_envs_value(py: Python<'_>, num_envs: &Bound<'_, PyAny>) -> PyResult<usize> {
    let bad = || invalid(py, format!("num_envs must be an integer in [1, {MAX_NUM_ENVS}], got {num_envs}"));
    if num_envs.is_instance_of::<pyo3::types::PyBool>() {
        return Err(bad());
    }
    match num_envs.extract::<u64>() {
        Ok(n) if (1..=MAX_NUM_ENVS as u64).contains(&n) => Ok(n as usize),
        _ => Err(bad()),
    }
}

// ---------------------------------------------------------------------------------------------
// Shared read-only properties

fn spec_summary<'py>(py: Python<'py>, spec: &EnvSpec) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let mut names: Vec<String> = OBS_NAMES.iter().map(|s| s.to_string()).collect();
    names.extend((0..spec.act_dim()).map(|i| format!("last_action_{i}")));
    d.set_item("obs_names", PyList::new(py, names)?)?;
    d.set_item("obs_low", spec.obs_low.clone().into_pyarray(py))?;
    d.set_item("obs_high", spec.obs_high.clone().into_pyarray(py))?;
    d.set_item("thrust_low", spec.thrust_range.iter().map(|r| r.0).collect::<Vec<_>>().into_pyarray(py))?;
    d.set_item("thrust_high", spec.thrust_range.iter().map(|r| r.1).collect::<Vec<_>>().into_pyarray(py))?;
    d.set_item("act_dim", spec.act_dim())?;
    d.set_item("ds_interval", spec.sys.settings.ds_interval)?;
    d.set_item("window_intervals", spec.sys.settings.window_intervals)?;
    d.set_item("friction", spec.sys.model.friction)?;
    d.set_item("leg_length", spec.sys.model.leg_length)?;
    d.set_item("torso_com", spec.sys.model.torso_com)?;
    d.set_item("thruster_direction", spec.sys.model.thrusters.iter().map(|t| t.direction).collect::<Vec<_>>().into_pyarray(py))?;
    d.set_item("thruster_mount", spec.sys.model.thrusters.iter().map(|t| t.mount_axial).collect::<Vec<_>>().into_pyarray(py))?;
    d.set_item("total_mass", spec.sys.model.total_mass())?;
    d.set_item("nominal_speed", spec.nominal_speed)?;
    d.set_item("gravity", spec.sys.model.gravity)?;
    d.set_item("config", config_dict(py, &spec.config)?)?;
    Ok(d)
}

fn info_dict<'py>(py: Python<'py>, i: &StepInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("reward_invariance", i.reward_invariance)?;
    d.set_item("reward_friction", i.reward_friction)?;
    d.set_item("reward_thrust", i.reward_thrust)?;
    d.set_item("reward_step", i.reward_step)?;
    d.set_item("reward_speed", i.reward_speed)?;
    d.set_item("reward_termination", i.reward_termination)?;
    d.set_item("stance_force", i.stance_force.to_vec().into_pyarray(py))?;
    d.set_item("rear_force", i.rear_force.to_vec().into_pyarray(py))?;
    d.set_item("rear_contact", i.rear_contact)?;
    d.set_item("min_friction_margin", i.min_friction_margin)?;
    d.set_item("min_stance_normal", i.min_stance_normal)?;
    d.set_item("push", i.push)?;
    d.set_item("window_end", i.window_end)?;
    d.set_item("invariance_error", i.invariance_error)?;
    d.set_item("invariance_output_error", i.invariance_output_error)?;
    d.set_item("phase_velocity_error", i.phase_velocity_error)?;
    d.set_item("gait_step_speed", i.gait_step_speed)?;
    d.set_item("hip_advance", i.hip_advance)?;
    d.set_item("hip_work", i.hip_work)?;
    d.set_item("thrust_energy", i.thrust_energy)?;
    d.set_item("gait_steps", i.gait_steps)?;
    d.set_item("step_completed", i.step_completed)?;
    d.set_item("time", i.time)?;
    d.set_item("thrust", i.thrust.clone().into_pyarray(py))?;
    if let Some(reason) = i.termination {
        d.set_item("termination_reason", reason.as_str())?;
    }
    Ok(d)
}

// ---------------------------------------------------------------------------------------------
// Single environment

/// `(obs, reward, terminated, truncated, info)` of one env step.
type SingleStep<'py> = (Bound<'py, PyArray1<f32>>, f64, bool, bool, Bound<'py, PyDict>);

/// One environment: `reset` and `step` with the semantics documented in
/// `thruster_biped.ThrusterBipedEnv`.
#[pyclass(module = "thruster_biped._core")]
struct Simulator {
    core: EnvCore,
}

#[pymethods]
impl Simulator {
    #[new]
    #[pyo3(signature = (seed = None, **kwargs))]
    fn new(py: Python<'_>, seed: Option<&Bound<'_, PyAny>>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        shielded(py, || {
            let seed = seed.map(|s| seed_value(py, s)).transpose()?.unwrap_or(0);
            let spec = make_spec(py, kwargs)?;
            Ok(Self { core: EnvCore::new(spec, seed) })
        })
    }

    /// Starts an episode; reseeds the generator when `seed` is given. Returns the observation.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<&Bound<'py, PyAny>>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        shielded(py, || {
            let seed = seed.map(|s| seed_value(py, s)).transpose()?;
            let mut obs = vec![0.0f32; self.core.spec().obs_dim()];
            let core = &mut self.core;
            detached(py, || core.reset(seed, &mut obs))?;
            Ok(obs.into_pyarray(py))
        })
    }

    /// One env step. Returns `(obs, reward, terminated, truncated, info)`.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<SingleStep<'py>> {
        shielded(py, || {
            let action = action.as_array().to_vec();
            let mut obs = vec![0.0f32; self.core.spec().obs_dim()];
            let core = &mut self.core;
            let info = detached(py, || core.step(&action, &mut obs))?;
            let d = info_dict(py, &info)?;
            Ok((obs.into_pyarray(py), info.reward, info.terminated, info.truncated, d))
        })
    }

    /// Sizes, bounds, names and the validated configuration.
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        spec_summary(py, self.core.spec())
    }

    /// The default thrust law's action for the current state (thrust-only mode).
    fn default_law_action<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let core = &mut self.core;
        Ok(detached(py, || core.default_law_action())?.into_pyarray(py))
    }

    /// The reference NMPC's action for the current state, `(action, info)`: `info` has
    /// `nmpc_fallback`, `nmpc_status`, `nmpc_solve_time` [s], `nmpc_qp_variables`, `nmpc_qp_constraints`.
    /// `variant`: `"window"` (default, the paper's window-only NMPC) or `"impact"` (plans across the
    /// impact: the step-to-step value as a terminal cost); another name raises `InvalidParameterError`.
    /// `model`: `"nominal"` (default: the env's nominal model) or `"true"` (the episode's plant).
    #[pyo3(signature = (variant = "window", model = "nominal"))]
    fn nmpc_action<'py>(&mut self, py: Python<'py>, variant: &str, model: &str) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyDict>)> {
        let variant = NmpcVariant::parse(variant).map_err(|e| to_pyerr(py, e.into()))?;
        let model = NmpcModel::parse(model).map_err(|e| to_pyerr(py, e.into()))?;
        let core = &mut self.core;
        let d = detached(py, || core.nmpc_decision(variant, model))?;
        let info = PyDict::new(py);
        info.set_item("nmpc_fallback", d.fallback)?;
        info.set_item("nmpc_status", d.status.clone())?;
        info.set_item("nmpc_solve_time", d.solve_time)?;
        info.set_item("nmpc_qp_variables", d.qp_variables)?;
        info.set_item("nmpc_qp_constraints", d.qp_constraints)?;
        Ok((d.action.into_pyarray(py), info))
    }

    /// Records every integration step from now on (restarting at each reset), or stops recording.
    fn set_recording(&mut self, on: bool) {
        self.core.set_recording(on);
    }

    /// The episode recorded so far as numpy arrays, in the layout of `model.simulate_walk`
    /// (`completed_steps` and `termination_reason` included), or None while recording is off;
    /// `start`: only the samples from that index on (a viewer fetching what is new).
    #[pyo3(signature = (start = 0))]
    fn trajectory<'py>(&self, py: Python<'py>, start: usize) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(t) = self.core.trajectory() else { return Ok(None) };
        let termination = t.events.iter().rev().find_map(|e| match e.kind {
            EventKind::Termination(r) => Some(r.as_str()),
            _ => None,
        });
        let from = start.min(t.samples.len());
        model_api::trajectory_dict(py, &t.samples[from..], &t.events, self.core.state().gait_steps as usize, termination).map(Some)
    }

    /// The simulator state: floating coordinates `qe`, velocities `qde`, anchors, phase, time,
    /// gait-step count.
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.core.state();
        let d = PyDict::new(py);
        d.set_item("qe", s.qe.as_slice().to_vec().into_pyarray(py))?;
        d.set_item("qde", s.qde.as_slice().to_vec().into_pyarray(py))?;
        d.set_item("stance_anchor", s.stance_anchor)?;
        d.set_item("rear_anchor", s.rear_anchor)?;
        let phase = match s.phase {
            thruster_biped_core::Phase::Window { interval } => format!("window:{interval}"),
            thruster_biped_core::Phase::SingleSupport => "single_support".to_string(),
        };
        d.set_item("phase", phase)?;
        d.set_item("time", s.time)?;
        d.set_item("gait_steps", s.gait_steps)?;
        Ok(d)
    }
}

// ---------------------------------------------------------------------------------------------
// Vector environment

/// `num_envs` environments stepped in parallel (rayon, GIL released) with autoreset NEXT_STEP:
/// the step after a sub-environment terminated or truncated resets it (without reseeding) and
/// ignores its action. Sub-environment `i` of a vector reset with seed `s` is seeded `s + i`.
#[pyclass(module = "thruster_biped._core")]
struct VecSimulator {
    envs: Vec<EnvCore>,
    /// Sub-environments to reset at their next step.
    pending_reset: Vec<bool>,
}

struct VecInfo {
    info: StepInfo,
    was_reset: bool,
}

#[pymethods]
impl VecSimulator {
    #[new]
    #[pyo3(signature = (num_envs, seed = None, **kwargs))]
    fn new(py: Python<'_>, num_envs: &Bound<'_, PyAny>, seed: Option<&Bound<'_, PyAny>>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        shielded(py, || {
            let num_envs = num_envs_value(py, num_envs)?;
            let seed = seed.map(|s| seed_value(py, s)).transpose()?.unwrap_or(0);
            let spec = make_spec(py, kwargs)?;
            let envs = (0..num_envs).map(|i| EnvCore::new(Arc::clone(&spec), seed.wrapping_add(i as u64))).collect();
            Ok(Self { envs, pending_reset: vec![false; num_envs] })
        })
    }

    /// Number of sub-environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// Resets every sub-environment. `seed`: None (generators continue), an int `s` (sub-env `i`
    /// seeded `s + i`) or a sequence of `num_envs` ints (or None entries). Returns `(num_envs, obs_dim)`.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<&Bound<'py, PyAny>>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = self.envs.len();
        let seeds: Vec<Option<u64>> = match seed {
            None => vec![None; n],
            Some(s) if s.is_none() => vec![None; n],
            Some(s) => {
                if let Ok(base) = s.extract::<u64>() {
                    (0..n).map(|i| Some(base.wrapping_add(i as u64))).collect()
                } else if let Ok(list) = s.extract::<Vec<Option<u64>>>() {
                    if list.len() != n {
                        return Err(invalid(py, format!("seed list has {} entries, expected num_envs = {n}", list.len())));
                    }
                    list
                } else {
                    return Err(invalid(py, format!("seed must be None, an integer >= 0 or a list of {n} of them, got {s}")));
                }
            }
        };
        let dim = self.envs[0].spec().obs_dim();
        let mut obs = vec![0.0f32; n * dim];
        let envs = &mut self.envs;
        detached(py, || {
            let results: Vec<Result<(), Failure>> = envs
                .par_iter_mut()
                .zip(obs.par_chunks_mut(dim))
                .zip(seeds.par_iter())
                .map(|((env, o), seed)| guarded(|| env.reset(*seed, o)))
                .collect();
            Ok(results)
        })?
        .into_iter()
        .collect::<Result<Vec<()>, Failure>>()
        .map_err(|e| to_pyerr(py, e))?;
        self.pending_reset.fill(false);
        Ok(Array2::from_shape_vec((n, dim), obs).expect("shape matches").into_pyarray(py))
    }

    /// Resets the sub-environments where `mask` is True right away (their generators continue, no
    /// reseeding) and clears their pending autoreset; returns every sub-environment's current
    /// observation `(num_envs, obs_dim)`. This is what same-step autoreset (SB3) is built on.
    fn reset_where<'py>(&mut self, py: Python<'py>, mask: PyReadonlyArray1<'py, bool>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = self.envs.len();
        let mask = mask.as_array().to_vec();
        if mask.len() != n {
            return Err(invalid(py, format!("mask has {} entries, expected num_envs = {n}", mask.len())));
        }
        let dim = self.envs[0].spec().obs_dim();
        let mut obs = vec![0.0f32; n * dim];
        let envs = &mut self.envs;
        let results: Vec<Result<(), Failure>> = py.detach(|| {
            envs.par_iter_mut()
                .zip(obs.par_chunks_mut(dim))
                .zip(mask.par_iter())
                .map(|((env, o), &reset)| {
                    guarded(|| {
                        if reset {
                            env.reset(None, o)
                        } else {
                            env.observe(o);
                            Ok(())
                        }
                    })
                })
                .collect()
        });
        results.into_iter().collect::<Result<Vec<()>, Failure>>().map_err(|e| to_pyerr(py, e))?;
        for (p, &m) in self.pending_reset.iter_mut().zip(&mask) {
            if m {
                *p = false;
            }
        }
        Ok(Array2::from_shape_vec((n, dim), obs).expect("shape matches").into_pyarray(py))
    }

    /// Ends the episodes of the sub-environments where `mask` is True (a time limit kept by the
    /// caller): their next `step` resets them and ignores their action, as after a truncation.
    fn end_episodes(&mut self, py: Python<'_>, mask: PyReadonlyArray1<'_, bool>) -> PyResult<()> {
        let mask = mask.as_array();
        if mask.len() != self.envs.len() {
            return Err(invalid(py, format!("mask has {} entries, expected num_envs = {}", mask.len(), self.envs.len())));
        }
        for (pending, &end) in self.pending_reset.iter_mut().zip(mask.iter()) {
            *pending |= end;
        }
        Ok(())
    }

    /// Steps every sub-environment with its row of `actions` `(num_envs, act_dim)`. Returns
    /// `(obs, rewards, terminated, truncated, info)`; `info` holds one array per key, plus
    /// `"reset_mask"`, True for the sub-environments that were reset by this call.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyDict>,
    )> {
        let n = self.envs.len();
        let spec = Arc::clone(self.envs[0].spec());
        let (dim, act) = (spec.obs_dim(), spec.act_dim());
        let view = actions.as_array();
        if view.shape() != [n, act] {
            return Err(invalid(py, format!("actions have shape {:?}, expected ({n}, {act})", view.shape())));
        }
        let flat: Vec<f64> = view.iter().copied().collect();
        // Refuse the whole call before any sub-environment moves (only rows that will be used count).
        for (i, row) in flat.chunks(act).enumerate() {
            if !self.pending_reset[i] && row.iter().any(|v| !v.is_finite()) {
                return Err(invalid(py, format!("non-finite action in row {i}: {row:?}")));
            }
        }
        let mut obs = vec![0.0f32; n * dim];
        let envs = &mut self.envs;
        let pending = &self.pending_reset;
        let results: Vec<Result<VecInfo, Failure>> = py.detach(|| {
            envs.par_iter_mut()
                .zip(obs.par_chunks_mut(dim))
                .zip(flat.par_chunks(act))
                .zip(pending.par_iter())
                .map(|(((env, o), a), &reset)| {
                    guarded(|| {
                        if reset {
                            env.reset(None, o)?;
                            Ok(VecInfo { info: StepInfo::default(), was_reset: true })
                        } else {
                            Ok(VecInfo { info: env.step(a, o)?, was_reset: false })
                        }
                    })
                })
                .collect()
        });
        let mut infos = Vec::with_capacity(n);
        for (i, r) in results.into_iter().enumerate() {
            match r {
                Ok(v) => {
                    self.pending_reset[i] = !v.was_reset && (v.info.terminated || v.info.truncated);
                    infos.push(v);
                }
                Err(e) => return Err(to_pyerr(py, e)),
            }
        }
        let rewards: Vec<f64> = infos.iter().map(|v| v.info.reward).collect();
        let terminated: Vec<bool> = infos.iter().map(|v| v.info.terminated).collect();
        let truncated: Vec<bool> = infos.iter().map(|v| v.info.truncated).collect();
        let d = PyDict::new(py);
        let col = |f: &dyn Fn(&StepInfo) -> f64| infos.iter().map(|v| f(&v.info)).collect::<Vec<f64>>().into_pyarray(py);
        let flag = |f: &dyn Fn(&StepInfo) -> bool| infos.iter().map(|v| f(&v.info)).collect::<Vec<bool>>().into_pyarray(py);
        let pair = |f: &dyn Fn(&StepInfo) -> [f64; 2]| {
            let flat: Vec<f64> = infos.iter().flat_map(|v| f(&v.info)).collect();
            Array2::from_shape_vec((n, 2), flat).expect("shape matches").into_pyarray(py)
        };
        d.set_item("reward_invariance", col(&|i| i.reward_invariance))?;
        d.set_item("reward_friction", col(&|i| i.reward_friction))?;
        d.set_item("reward_thrust", col(&|i| i.reward_thrust))?;
        d.set_item("reward_step", col(&|i| i.reward_step))?;
        d.set_item("reward_speed", col(&|i| i.reward_speed))?;
        d.set_item("reward_termination", col(&|i| i.reward_termination))?;
        d.set_item("stance_force", pair(&|i| i.stance_force))?;
        d.set_item("rear_force", pair(&|i| i.rear_force))?;
        d.set_item("rear_contact", flag(&|i| i.rear_contact))?;
        d.set_item("min_friction_margin", col(&|i| i.min_friction_margin))?;
        d.set_item("min_stance_normal", col(&|i| i.min_stance_normal))?;
        d.set_item("push", col(&|i| i.push))?;
        d.set_item("window_end", flag(&|i| i.window_end))?;
        d.set_item("invariance_error", col(&|i| i.invariance_error))?;
        d.set_item("invariance_output_error", col(&|i| i.invariance_output_error))?;
        d.set_item("phase_velocity_error", col(&|i| i.phase_velocity_error))?;
        d.set_item("gait_step_speed", col(&|i| i.gait_step_speed))?;
        d.set_item("hip_advance", col(&|i| i.hip_advance))?;
        d.set_item("hip_work", col(&|i| i.hip_work))?;
        d.set_item("thrust_energy", col(&|i| i.thrust_energy))?;
        d.set_item("gait_steps", infos.iter().map(|v| v.info.gait_steps as i64).collect::<Vec<i64>>().into_pyarray(py))?;
        d.set_item("step_completed", flag(&|i| i.step_completed))?;
        d.set_item("time", col(&|i| i.time))?;
        let thrusters = spec.thrust_range.len();
        let thrust: Vec<f64> =
            infos.iter().flat_map(|v| if v.was_reset { vec![0.0; thrusters] } else { v.info.thrust.clone() }).collect();
        d.set_item("thrust", Array2::from_shape_vec((n, thrusters), thrust).expect("shape matches").into_pyarray(py))?;
        let reasons: Vec<&str> = infos.iter().map(|v| v.info.termination.map_or("", |r| r.as_str())).collect();
        d.set_item("termination_reason", PyList::new(py, reasons)?)?;
        d.set_item("reset_mask", infos.iter().map(|v| v.was_reset).collect::<Vec<bool>>().into_pyarray(py))?;
        Ok((
            Array2::from_shape_vec((n, dim), obs).expect("shape matches").into_pyarray(py),
            Array1::from(rewards).into_pyarray(py),
            terminated.into_pyarray(py),
            truncated.into_pyarray(py),
            d,
        ))
    }

    /// Sizes, bounds, names and the validated configuration.
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        spec_summary(py, self.envs[0].spec())
    }

    /// The default thrust law's actions for every sub-environment (in parallel, GIL released);
    /// zeros for a sub-environment waiting for its autoreset.
    fn default_law_actions<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.envs.len();
        let act = self.envs[0].spec().act_dim();
        let envs = &mut self.envs;
        let pending = &self.pending_reset;
        let results: Vec<Result<Vec<f64>, Failure>> = py.detach(|| {
            envs.par_iter_mut()
                .zip(pending.par_iter())
                .map(|(env, &reset)| guarded(|| if reset { Ok(vec![0.0; act]) } else { env.default_law_action() }))
                .collect()
        });
        let mut actions = Vec::with_capacity(n * act);
        for r in results {
            actions.extend(r.map_err(|e| to_pyerr(py, e))?);
        }
        Ok(Array2::from_shape_vec((n, act), actions).expect("shape matches").into_pyarray(py))
    }

    /// The reference NMPC's actions for every sub-environment, computed in parallel with the GIL
    /// released: `(actions (num_envs, act_dim), info)` with per-env arrays `nmpc_fallback`,
    /// `nmpc_solve_time` [s] and the list `nmpc_status`. A sub-environment waiting for its autoreset
    /// gets zeros (its action is ignored by the next step). `variant` as in `Simulator.nmpc_action`.
    #[pyo3(signature = (variant = "window", model = "nominal"))]
    fn nmpc_actions<'py>(&mut self, py: Python<'py>, variant: &str, model: &str) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyDict>)> {
        let variant = NmpcVariant::parse(variant).map_err(|e| to_pyerr(py, e.into()))?;
        let model = NmpcModel::parse(model).map_err(|e| to_pyerr(py, e.into()))?;
        let n = self.envs.len();
        let act = self.envs[0].spec().act_dim();
        let envs = &mut self.envs;
        let pending = &self.pending_reset;
        let results: Vec<Result<Option<NmpcDecision>, Failure>> = py.detach(|| {
            envs.par_iter_mut()
                .zip(pending.par_iter())
                .map(|(env, &reset)| guarded(|| if reset { Ok(None) } else { env.nmpc_decision(variant, model).map(Some) }))
                .collect()
        });
        let mut actions = Vec::with_capacity(n * act);
        let (mut fallback, mut times, mut status) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
        for r in results {
            match r.map_err(|e| to_pyerr(py, e))? {
                Some(d) => {
                    actions.extend_from_slice(&d.action);
                    fallback.push(d.fallback);
                    times.push(d.solve_time);
                    status.push(d.status);
                }
                None => {
                    actions.extend(std::iter::repeat_n(0.0, act));
                    fallback.push(false);
                    times.push(0.0);
                    status.push("pending_reset".to_string());
                }
            }
        }
        let info = PyDict::new(py);
        info.set_item("nmpc_fallback", fallback.into_pyarray(py))?;
        info.set_item("nmpc_solve_time", times.into_pyarray(py))?;
        info.set_item("nmpc_status", PyList::new(py, status)?)?;
        Ok((Array2::from_shape_vec((n, act), actions).expect("shape matches").into_pyarray(py), info))
    }
}

// ---------------------------------------------------------------------------------------------
// Module

/// Test hook: panics inside the guarded, GIL-released path, or with `in_binding` in the binding's
/// own code holding the GIL (checks that a Rust panic becomes `InternalError` either way instead
/// of taking the interpreter down or raising pyo3's `PanicException`).
#[pyfunction]
#[pyo3(signature = (in_binding = false))]
fn _panic_for_tests(py: Python<'_>, in_binding: bool) -> PyResult<()> {
    if in_binding {
        return shielded(py, || -> PyResult<()> { panic!("deliberate panic in the binding for the tests") });
    }
    detached(py, || -> Result<(), BipedError> { panic!("deliberate panic for the tests") })
}

/// Valid keyword parameters and their defaults.
#[pyfunction]
fn default_config(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    config_dict(py, &EnvConfig::default())
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let t = error_types(py)?;
    m.add("ThrusterBipedError", t.base.bind(py))?;
    m.add("InvalidParameterError", t.invalid.bind(py))?;
    m.add("NumericalError", t.numerical.bind(py))?;
    m.add("SimulationStateError", t.state.bind(py))?;
    m.add("InternalError", t.internal.bind(py))?;
    m.add_class::<Simulator>()?;
    m.add_class::<VecSimulator>()?;
    m.add_class::<policy_api::PyMlpPolicy>()?;
    m.add_function(wrap_pyfunction!(default_config, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_for_tests, m)?)?;
    for f in [
        wrap_pyfunction!(model_api::mass_matrix, m)?,
        wrap_pyfunction!(model_api::bias_forces, m)?,
        wrap_pyfunction!(model_api::pinned_model, m)?,
        wrap_pyfunction!(model_api::contact_jacobian, m)?,
        wrap_pyfunction!(model_api::ground_forces, m)?,
        wrap_pyfunction!(model_api::impact_map, m)?,
        wrap_pyfunction!(model_api::gait, m)?,
        wrap_pyfunction!(model_api::simulate_walk, m)?,
    ] {
        m.add_function(f)?;
    }
    m.add("MAX_NUM_ENVS", MAX_NUM_ENVS)?;
    m.add("MAX_WALK_STEPS", model_api::MAX_WALK_STEPS)?;
    m.add("MAX_RECORDED_WALK_STEPS", model_api::MAX_RECORDED_WALK_STEPS)?;
    m.add("MODEL_INPUT_BOUND", model_api::MODEL_INPUT_BOUND)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
