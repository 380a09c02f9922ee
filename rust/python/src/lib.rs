//! Python bindings of the thruster-assisted biped, imported as `thruster_biped._core`.
//!
//! Thin by design: the environment semantics live in the core (`thruster_biped_core::env`); this
//! crate converts arguments and results, releases the GIL around every simulation call, keeps Rust
//! panics from reaching Python (they become `thruster_biped.InternalError`) and maps the core's
//! [`BipedError`] to the Python exception hierarchy in one place, [`to_pyerr`].

mod model_api;
mod policy_api;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Arc;

use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyBool, PyBytes, PyDict, PyList, PyString, PyTuple, PyType};
use thruster_biped_core::env::vec_env::MAX_NUM_ENVS;
use thruster_biped_core::env::{ConfigKind, ConfigValue, InfoValue, OBS_NAMES};
use thruster_biped_core::{
    ActionMode, Biped, BipedError, Env, EnvConfig, EnvSpec, EventKind, LabelConvergence, NmpcDecision, NmpcLabel, NmpcOptions, Phase,
    ResidualConfig, StepInfo, Trajectory, VecEnv,
};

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

/// The NMPC's options from a method's argument: `None` for the defaults, or a dict of
/// `NmpcOptions`' keys (the Python `NmpcOptions` as a dict; a key at `None` takes its default);
/// a wrong key, type or value is an `InvalidParameterError`, as a keyword's is.
fn nmpc_options(py: Python<'_>, options: Option<&Bound<'_, PyAny>>) -> PyResult<NmpcOptions> {
    let entries = match options.filter(|o| !o.is_none()) {
        None => Vec::new(),
        Some(o) => match option_value(o) {
            Some(ConfigValue::Map(entries)) => entries,
            _ => return Err(invalid(py, format!("NMPC options must be a dict of option names to values, got {o}"))),
        },
    };
    NmpcOptions::from_entries(entries).map_err(|e| to_pyerr(py, e.into()))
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

/// A configuration value as a Python object (a map as a dict, a list of thrusters as a list of
/// dicts).
fn py_value<'py>(py: Python<'py>, value: ConfigValue) -> PyResult<Bound<'py, PyAny>> {
    let map = |entries: Vec<(String, ConfigValue)>| -> PyResult<Bound<'py, PyAny>> {
        let d = PyDict::new(py);
        for (k, v) in entries {
            d.set_item(k, py_value(py, v)?)?;
        }
        Ok(d.into_any())
    };
    Ok(match value {
        ConfigValue::Integer(v) => v.into_pyobject(py)?.into_any(),
        ConfigValue::Real(v) => v.into_pyobject(py)?.into_any(),
        ConfigValue::Flag(v) => PyBool::new(py, v).to_owned().into_any(),
        ConfigValue::Name(v) => PyString::new(py, &v).into_any(),
        ConfigValue::None => py.None().into_bound(py),
        ConfigValue::Map(entries) => map(entries)?,
        ConfigValue::Thrusters(list) => PyList::new(py, list.into_iter().map(map).collect::<PyResult<Vec<_>>>()?)?.into_any(),
    })
}

/// The configuration as a dict, key by key in [`EnvConfig::KEYS`] order.
fn config_dict<'py>(py: Python<'py>, c: &EnvConfig) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (key, _) in EnvConfig::KEYS {
        d.set_item(key, py_value(py, c.get(key).expect("a listed key"))?)?;
    }
    Ok(d)
}

/// A nested option's value as a [`ConfigValue`]: a dict with string keys as a map (its values
/// likewise), `None`, a bool, an integer, a real number or a string; None for anything else.
fn option_value(value: &Bound<'_, PyAny>) -> Option<ConfigValue> {
    if value.is_none() {
        return Some(ConfigValue::None);
    }
    if value.is_instance_of::<PyBool>() {
        return value.extract().ok().map(ConfigValue::Flag);
    }
    if value.is_instance_of::<PyString>() {
        return value.extract().ok().map(ConfigValue::Name);
    }
    if let Ok(dict) = value.cast::<PyDict>() {
        let mut entries = Vec::new();
        for (k, v) in dict.iter() {
            entries.push((k.extract::<String>().ok()?, option_value(&v)?));
        }
        return Some(ConfigValue::Map(entries));
    }
    if let Ok(v) = value.extract::<u64>() {
        return Some(ConfigValue::Integer(v));
    }
    value.extract::<f64>().ok().map(ConfigValue::Real)
}

/// A list of thruster dicts as a [`ConfigValue::Thrusters`] (None when `value` is not a list of
/// dicts with string keys and bool or real values).
fn thruster_list(value: &Bound<'_, PyAny>) -> Option<ConfigValue> {
    if value.is_instance_of::<PyString>() {
        return None;
    }
    let mut list = Vec::new();
    for item in value.try_iter().ok()? {
        let item = item.ok()?;
        let dict = item.cast::<PyDict>().ok()?;
        let mut entries = Vec::new();
        for (k, v) in dict.iter() {
            let v = if v.is_instance_of::<PyBool>() { ConfigValue::Flag(v.extract().ok()?) } else { ConfigValue::Real(v.extract().ok()?) };
            entries.push((k.extract::<String>().ok()?, v));
        }
        list.push(entries);
    }
    Some(ConfigValue::Thrusters(list))
}

/// A Python keyword value as the [`ConfigValue`] of a key of kind `kind` (bools are not numbers).
pub(crate) fn config_value(py: Python<'_>, key: &str, kind: ConfigKind, value: &Bound<'_, PyAny>) -> PyResult<ConfigValue> {
    let is_bool = value.is_instance_of::<PyBool>();
    let converted = match kind {
        ConfigKind::Integer if !is_bool => value.extract::<u64>().ok().map(ConfigValue::Integer),
        ConfigKind::Real | ConfigKind::RealOrNone if !is_bool => {
            if kind == ConfigKind::RealOrNone && value.is_none() {
                Some(ConfigValue::None)
            } else {
                value.extract::<f64>().ok().map(ConfigValue::Real)
            }
        }
        ConfigKind::Flag if is_bool => Some(ConfigValue::Flag(value.extract::<bool>()?)),
        ConfigKind::Name => value.extract::<String>().ok().map(ConfigValue::Name),
        ConfigKind::Thrusters => value.extract::<String>().ok().map(ConfigValue::Name).or_else(|| thruster_list(value)),
        ConfigKind::Options => option_value(value).filter(|v| matches!(v, ConfigValue::None | ConfigValue::Map(_))),
        _ => None,
    };
    converted.ok_or_else(|| {
        let expected = match kind {
            ConfigKind::Integer => "a non-negative integer",
            ConfigKind::Real => "a real number",
            ConfigKind::RealOrNone => "a real number or None",
            ConfigKind::Flag => "a bool",
            ConfigKind::Name => "a string",
            ConfigKind::Thrusters => "a preset name or a list of dicts (thruster keys to numbers or bools)",
            ConfigKind::Options => "None or a dict of option names to values",
        };
        invalid(py, format!("`{key}` must be {expected}, got {value}"))
    })
}

/// Reads the keyword parameters; unknown keys are a `TypeError` listing the valid ones, values
/// of the wrong type or out of range an `InvalidParameterError` (a `ValueError`).
fn parse_config(py: Python<'_>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<EnvConfig> {
    let mut c = EnvConfig::default();
    let Some(kwargs) = kwargs else { return Ok(c) };
    for (key, value) in kwargs.iter() {
        let key: String = key.extract()?;
        let Some(&(_, kind)) = EnvConfig::KEYS.iter().find(|(k, _)| *k == key) else {
            return Err(PyTypeError::new_err(format!(
                "unknown keyword argument `{key}`; valid ones are: {}",
                EnvConfig::key_names().join(", ")
            )));
        };
        let v = config_value(py, &key, kind, &value)?;
        c.set(&key, v).map_err(|e| to_pyerr(py, Failure::Core(e)))?;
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

/// A system's physical parameters, the keys of `Simulator.plant` (SI units).
pub(crate) fn plant_summary<'py>(py: Python<'py>, sys: &Biped) -> PyResult<Bound<'py, PyDict>> {
    let m = sys.model();
    let d = PyDict::new(py);
    for (key, value) in [
        ("torso_mass", m.torso_mass),
        ("hip_mass", m.hip_mass),
        ("leg_mass", m.leg_mass),
        ("leg_length", m.leg_length),
        ("leg_com", m.leg_com),
        ("torso_com", m.torso_com),
        ("friction", m.friction),
        ("torque_limit", m.torque_limit),
        ("single_support_torque_limit", sys.single_support_torque_limit()),
    ] {
        d.set_item(key, value)?;
    }
    d.set_item("max_thrust", m.thrusters.iter().map(|t| t.max_thrust).collect::<Vec<_>>().into_pyarray(py))?;
    d.set_item("thruster_mount", m.thrusters.iter().map(|t| t.mount_axial).collect::<Vec<_>>().into_pyarray(py))?;
    d.set_item("thruster_mount_normal", m.thrusters.iter().map(|t| t.mount_normal).collect::<Vec<_>>().into_pyarray(py))?;
    d.set_item("thruster_direction", m.thrusters.iter().map(|t| t.direction).collect::<Vec<_>>().into_pyarray(py))?;
    Ok(d)
}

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
    d.set_item("ds_interval", spec.sys.settings().ds_interval)?;
    d.set_item("window_intervals", spec.sys.settings().window_intervals)?;
    d.set_item("friction", spec.sys.model().friction)?;
    d.set_item("leg_length", spec.sys.model().leg_length)?;
    d.set_item("torso_com", spec.sys.model().torso_com)?;
    d.set_item("thruster_direction", spec.sys.model().thrusters.iter().map(|t| t.direction).collect::<Vec<_>>().into_pyarray(py))?;
    d.set_item("thruster_mount", spec.sys.model().thrusters.iter().map(|t| t.mount_axial).collect::<Vec<_>>().into_pyarray(py))?;
    d.set_item("thruster_mount_normal", spec.sys.model().thrusters.iter().map(|t| t.mount_normal).collect::<Vec<_>>().into_pyarray(py))?;
    d.set_item("total_mass", spec.sys.model().total_mass())?;
    d.set_item("nominal_speed", spec.nominal_speed)?;
    d.set_item("gravity", spec.sys.model().gravity)?;
    d.set_item("config", config_dict(py, &spec.config)?)?;
    d.set_item("info_keys", PyList::new(py, StepInfo::keys())?)?;
    Ok(d)
}

/// One step's info as a dict: every [`StepInfo::entries`] key, plus `termination_reason` in a
/// step that terminated.
fn info_dict<'py>(py: Python<'py>, i: &StepInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (key, value) in i.entries() {
        match value {
            InfoValue::Real(v) => d.set_item(key, v)?,
            InfoValue::Flag(v) => d.set_item(key, v)?,
            InfoValue::Count(v) => d.set_item(key, v)?,
            InfoValue::Force(v) => d.set_item(key, v.to_vec().into_pyarray(py))?,
            InfoValue::PerThruster(v) => d.set_item(key, v.to_vec().into_pyarray(py))?,
        }
    }
    if let Some(reason) = i.termination {
        d.set_item("termination_reason", reason.as_str())?;
    }
    Ok(d)
}

/// The infos of a vector step as one array per [`StepInfo::entries`] key (a sub-environment that
/// was reset contributes the default, zeros), `termination_reason` as a list of strings (`''`
/// where none) and `reset_mask`.
fn vec_info_dict<'py>(py: Python<'py>, steps: &[thruster_biped_core::VecStep], thrusters: usize) -> PyResult<Bound<'py, PyDict>> {
    let n = steps.len();
    let d = PyDict::new(py);
    let rows: Vec<_> = steps.iter().map(|s| s.info.entries()).collect();
    for (k, key) in StepInfo::keys().iter().enumerate() {
        let column = rows.iter().map(|r| r[k].1);
        match rows.first().map(|r| r[k].1) {
            Some(InfoValue::Real(_)) => {
                d.set_item(key, column.map(|v| if let InfoValue::Real(x) = v { x } else { 0.0 }).collect::<Vec<f64>>().into_pyarray(py))?
            }
            Some(InfoValue::Flag(_)) => {
                d.set_item(key, column.map(|v| matches!(v, InfoValue::Flag(true))).collect::<Vec<bool>>().into_pyarray(py))?
            }
            Some(InfoValue::Count(_)) => d.set_item(
                key,
                column.map(|v| if let InfoValue::Count(x) = v { i64::from(x) } else { 0 }).collect::<Vec<i64>>().into_pyarray(py),
            )?,
            Some(InfoValue::Force(_)) => {
                let flat: Vec<f64> = column.flat_map(|v| if let InfoValue::Force(f) = v { f } else { [0.0; 2] }).collect();
                d.set_item(key, Array2::from_shape_vec((n, 2), flat).expect("shape matches").into_pyarray(py))?
            }
            Some(InfoValue::PerThruster(_)) => {
                // A reset sub-environment's default info has no thrust entries: zeros.
                let flat: Vec<f64> = column
                    .flat_map(|v| match v {
                        InfoValue::PerThruster(t) if t.len() == thrusters => t.to_vec(),
                        _ => vec![0.0; thrusters],
                    })
                    .collect();
                d.set_item(key, Array2::from_shape_vec((n, thrusters), flat).expect("shape matches").into_pyarray(py))?
            }
            None => {}
        }
    }
    let reasons: Vec<&str> = steps.iter().map(|s| s.info.termination.map_or("", |r| r.as_str())).collect();
    d.set_item("termination_reason", PyList::new(py, reasons)?)?;
    d.set_item("reset_mask", steps.iter().map(|s| s.was_reset).collect::<Vec<bool>>().into_pyarray(py))?;
    Ok(d)
}

// ---------------------------------------------------------------------------------------------
// Single environment

/// What `__reduce__` returns for pickling: the function that rebuilds the object, and its arguments.
type Reduced<'py> = (Bound<'py, PyAny>, Bound<'py, PyTuple>);

/// A vector env's state: each sub-environment's snapshot and the pending autoresets.
type VecState<'py> = (Vec<Bound<'py, PyBytes>>, Bound<'py, PyArray1<bool>>);

/// `(obs, reward, terminated, truncated, info)` of one env step.
type SingleStep<'py> = (Bound<'py, PyArray1<f32>>, f64, bool, bool, Bound<'py, PyDict>);

/// One environment: `reset` and `step` with the semantics documented in
/// `thruster_biped.ThrusterBipedEnv`.
#[pyclass(module = "thruster_biped._core")]
struct Simulator {
    core: Env,
}

#[pymethods]
impl Simulator {
    #[new]
    #[pyo3(signature = (seed = None, **kwargs))]
    fn new(py: Python<'_>, seed: Option<&Bound<'_, PyAny>>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        shielded(py, || {
            let seed = seed.map(|s| seed_value(py, s)).transpose()?.unwrap_or(0);
            let spec = make_spec(py, kwargs)?;
            Ok(Self { core: Env::with_spec(spec, seed) })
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
    fn step<'py>(&mut self, py: Python<'py>, action: PyReadonlyArray1<'py, f64>) -> PyResult<SingleStep<'py>> {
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
    /// `options`: `None` (the defaults) or a dict of the NMPC's options (`NmpcOptions::from_entries`:
    /// `horizon`, `model`, `single_support`, `design_push`, `friction_backoff`, the Python
    /// `NmpcOptions`); a wrong key, type or value raises `InvalidParameterError`.
    #[pyo3(signature = (options = None))]
    fn nmpc_action<'py>(
        &mut self,
        py: Python<'py>,
        options: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyDict>)> {
        let options = nmpc_options(py, options)?;
        let core = &mut self.core;
        let d = detached(py, || core.nmpc_decision(&options))?;
        let info = PyDict::new(py);
        info.set_item("nmpc_fallback", d.fallback)?;
        info.set_item("nmpc_status", d.status.clone())?;
        info.set_item("nmpc_solve_time", d.solve_time)?;
        info.set_item("nmpc_qp_variables", d.qp_variables)?;
        info.set_item("nmpc_qp_constraints", d.qp_constraints)?;
        Ok((d.action.into_pyarray(py), info))
    }

    /// The NMPC's history-independent label of the current state (`Env::nmpc_label`: the NMPC's
    /// problem posed at this state alone, solved from a cold start to `tolerance`, at most
    /// `max_iterations` QP steps), `(action, info)`: `info` has `nmpc_label_converged`,
    /// `nmpc_label_iterations` and `nmpc_label_last_change`. `options` as in `nmpc_action`. The
    /// running NMPC is not touched.
    fn nmpc_label<'py>(
        &self,
        py: Python<'py>,
        options: Option<&Bound<'py, PyAny>>,
        tolerance: f64,
        max_iterations: u32,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyDict>)> {
        let options = nmpc_options(py, options)?;
        let convergence = LabelConvergence { tolerance, max_iterations };
        let core = &self.core;
        let label = detached(py, || core.nmpc_label(&options, &convergence))?;
        let info = PyDict::new(py);
        info.set_item("nmpc_label_converged", label.converged)?;
        info.set_item("nmpc_label_iterations", label.iterations)?;
        info.set_item("nmpc_label_last_change", label.last_change)?;
        Ok((label.action.into_pyarray(py), info))
    }

    /// The current observation (as the last `reset` or `step` returned it).
    fn observation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        let mut obs = vec![0.0f32; self.core.spec().obs_dim()];
        self.core.observe(&mut obs);
        obs.into_pyarray(py)
    }

    /// Records every integration step from now on (restarting at each reset), or stops recording.
    fn set_recording(&mut self, on: bool) {
        self.core.set_recording(on);
    }

    /// The env's mutable state as bytes (the core's `Env::snapshot`): `set_state` on this or an
    /// env of the same keywords continues bit for bit.
    fn get_state<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.core.snapshot())
    }

    /// Restores `get_state`'s bytes; others raise `InvalidParameterError` and change nothing.
    fn set_state(&mut self, py: Python<'_>, state: &[u8]) -> PyResult<()> {
        let core = &mut self.core;
        detached(py, || core.restore(state))
    }

    /// Pickling: the keywords, the recording flag and the state.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Reduced<'py>> {
        let restore = py.import("thruster_biped._core")?.getattr("_restore_simulator")?;
        let args = (config_dict(py, &self.core.spec().config)?, self.core.trajectory().is_some(), self.get_state(py));
        Ok((restore, args.into_pyobject(py)?))
    }

    /// The episode recorded so far as numpy arrays, in the layout of `model.simulate_walk`
    /// (`completed_steps` and `termination_reason` included), or None while recording is off;
    /// `start`: only the samples from that index on (a viewer fetching what is new).
    #[pyo3(signature = (start = 0))]
    fn trajectory<'py>(&self, py: Python<'py>, start: usize) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(t) = self.core.trajectory() else { return Ok(None) };
        let termination = termination_of(t);
        let from = start.min(t.samples.len());
        let completed = self.core.state().gait_steps as usize;
        model_api::trajectory_dict(py, &t.samples[from..], &t.events, completed, termination, self.core.plant()).map(Some)
    }

    /// The episode's plant (the domain-randomised system drawn at the last reset, else the
    /// nominal one): `torso_mass`, `hip_mass`, `leg_mass` [kg], `leg_length`, `leg_com`,
    /// `torso_com` [m], `friction` [-], `torque_limit`, `single_support_torque_limit` [N m],
    /// and one entry per thruster of `max_thrust` [N], `thruster_mount` and
    /// `thruster_mount_normal` [m] (its mount point along the torso from the hip and along the
    /// torso's forward normal) and `thruster_direction` [rad] (of positive thrust, from the torso
    /// axis, clockwise).
    fn plant<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        plant_summary(py, self.core.plant())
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
            Phase::Window { interval } => format!("window:{interval}"),
            Phase::SingleSupport => "single_support".to_string(),
        };
        d.set_item("phase", phase)?;
        d.set_item("time", s.time)?;
        d.set_item("gait_steps", s.gait_steps)?;
        Ok(d)
    }
}

/// The termination reason of a recorded episode, if it ended in one.
fn termination_of(t: &Trajectory) -> Option<&'static str> {
    t.events.iter().rev().find_map(|e| match e.kind {
        EventKind::Termination(r) => Some(r.as_str()),
        _ => None,
    })
}

// ---------------------------------------------------------------------------------------------
// Vector environment

/// The core's [`VecEnv`] (autoreset NEXT_STEP, sub-environment `i` of a reset with seed `s`
/// seeded `s + i`), its calls made with the GIL released.
#[pyclass(module = "thruster_biped._core")]
struct VecSimulator {
    envs: VecEnv,
}

/// A `(num_envs, width)` array from its rows.
fn rows<'py, T: numpy::Element>(py: Python<'py>, n: usize, width: usize, flat: Vec<T>) -> Bound<'py, PyArray2<T>> {
    Array2::from_shape_vec((n, width), flat).expect("shape matches").into_pyarray(py)
}

#[pymethods]
impl VecSimulator {
    #[new]
    #[pyo3(signature = (num_envs, seed = None, **kwargs))]
    fn new(
        py: Python<'_>,
        num_envs: &Bound<'_, PyAny>,
        seed: Option<&Bound<'_, PyAny>>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        shielded(py, || {
            let num_envs = num_envs_value(py, num_envs)?;
            let seed = seed.map(|s| seed_value(py, s)).transpose()?.unwrap_or(0);
            let spec = make_spec(py, kwargs)?;
            Ok(Self { envs: detached(py, || VecEnv::with_spec(spec, num_envs, seed))? })
        })
    }

    /// Number of sub-environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.num_envs()
    }

    /// Resets every sub-environment. `seed`: None (generators continue), an int `s` (sub-env `i`
    /// seeded `s + i`) or a sequence of `num_envs` ints (or None entries). Returns `(num_envs, obs_dim)`.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<&Bound<'py, PyAny>>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = self.envs.num_envs();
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
        let dim = self.envs.spec().obs_dim();
        let mut obs = vec![0.0f32; n * dim];
        let envs = &mut self.envs;
        detached(py, || envs.reset(&seeds, &mut obs))?;
        Ok(rows(py, n, dim, obs))
    }

    /// Resets the sub-environments where `mask` is True right away (their generators continue, no
    /// reseeding) and clears their pending autoreset; returns every sub-environment's current
    /// observation `(num_envs, obs_dim)`. This is what same-step autoreset (SB3) is built on.
    fn reset_where<'py>(&mut self, py: Python<'py>, mask: PyReadonlyArray1<'py, bool>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let (n, dim) = (self.envs.num_envs(), self.envs.spec().obs_dim());
        let mask = mask.as_array().to_vec();
        let mut obs = vec![0.0f32; n * dim];
        let envs = &mut self.envs;
        detached(py, || envs.reset_where(&mask, &mut obs))?;
        Ok(rows(py, n, dim, obs))
    }

    /// Ends the episodes of the sub-environments where `mask` is True (a time limit kept by the
    /// caller): their next `step` resets them and ignores their action, as after a truncation.
    fn end_episodes(&mut self, py: Python<'_>, mask: PyReadonlyArray1<'_, bool>) -> PyResult<()> {
        let mask = mask.as_array().to_vec();
        self.envs.end_episodes(&mask).map_err(|e| to_pyerr(py, e.into()))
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
        let spec = Arc::clone(self.envs.spec());
        let (n, dim, act) = (self.envs.num_envs(), spec.obs_dim(), spec.act_dim());
        let view = actions.as_array();
        if view.shape() != [n, act] {
            return Err(invalid(py, format!("actions have shape {:?}, expected ({n}, {act})", view.shape())));
        }
        let flat: Vec<f64> = view.iter().copied().collect();
        let mut obs = vec![0.0f32; n * dim];
        let envs = &mut self.envs;
        let steps = detached(py, || envs.step(&flat, &mut obs))?;
        let rewards: Vec<f64> = steps.iter().map(|s| s.info.reward).collect();
        let terminated: Vec<bool> = steps.iter().map(|s| s.info.terminated).collect();
        let truncated: Vec<bool> = steps.iter().map(|s| s.info.truncated).collect();
        let info = vec_info_dict(py, &steps, spec.thrust_range.len())?;
        Ok((rows(py, n, dim, obs), Array1::from(rewards).into_pyarray(py), terminated.into_pyarray(py), truncated.into_pyarray(py), info))
    }

    /// Sizes, bounds, names and the validated configuration.
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        spec_summary(py, self.envs.spec())
    }

    /// Every sub-environment's plant (`Simulator.plant`), one dict each.
    fn plants<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let plants = self.envs.envs().iter().map(|env| plant_summary(py, env.plant())).collect::<PyResult<Vec<_>>>()?;
        PyList::new(py, plants)
    }

    /// Records every integration step of every sub-environment from now on (each recording
    /// restarting at its sub-environment's reset), or stops recording.
    fn set_recording(&mut self, on: bool) {
        self.envs.set_recording(on);
    }

    /// Sub-environment `index`'s episode recorded so far (`Simulator.trajectory`'s layout), or None
    /// while recording is off. A sub-env's recording restarts when it is reset: the episode that
    /// ended in a step is there until the next step (autoreset NEXT_STEP) or reset.
    fn trajectory<'py>(&self, py: Python<'py>, index: &Bound<'py, PyAny>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let n = self.envs.num_envs();
        let i = match index.extract::<usize>() {
            Ok(i) if i < n && !index.is_instance_of::<PyBool>() => i,
            _ => return Err(invalid(py, format!("index must be an integer in [0, {n}), got {index}"))),
        };
        let env = &self.envs.envs()[i];
        let Some(t) = env.trajectory() else { return Ok(None) };
        model_api::trajectory_dict(py, &t.samples, &t.events, env.state().gait_steps as usize, termination_of(t), env.plant()).map(Some)
    }

    /// Every sub-environment's state (`Simulator.get_state`) and the pending autoresets.
    fn get_state<'py>(&self, py: Python<'py>) -> PyResult<VecState<'py>> {
        let (snapshots, pending) = self.envs.snapshot();
        Ok((snapshots.iter().map(|b| PyBytes::new(py, b)).collect(), pending.into_pyarray(py)))
    }

    /// Restores `get_state`'s result; anything else raises `InvalidParameterError` and changes
    /// nothing.
    fn set_state(&mut self, py: Python<'_>, snapshots: Vec<Vec<u8>>, pending_reset: Vec<bool>) -> PyResult<()> {
        let envs = &mut self.envs;
        detached(py, || envs.restore(&snapshots, &pending_reset))
    }

    /// Pickling: the size, the keywords, the state and the recording flag.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Reduced<'py>> {
        let restore = py.import("thruster_biped._core")?.getattr("_restore_vec_simulator")?;
        let (snapshots, pending) = self.get_state(py)?;
        let recording = self.envs.envs()[0].trajectory().is_some();
        let args = (self.envs.num_envs(), config_dict(py, &self.envs.spec().config)?, snapshots, pending, recording);
        Ok((restore, args.into_pyobject(py)?))
    }

    /// The default thrust law's actions for every sub-environment (in parallel, GIL released);
    /// zeros for a sub-environment waiting for its autoreset.
    fn default_law_actions<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (n, act) = (self.envs.num_envs(), self.envs.spec().act_dim());
        let envs = &mut self.envs;
        let actions = detached(py, || envs.default_law_actions())?;
        Ok(rows(py, n, act, actions))
    }

    /// The reference NMPC's actions for every sub-environment, computed in parallel with the GIL
    /// released: `(actions (num_envs, act_dim), info)` with per-env arrays `nmpc_fallback`,
    /// `nmpc_solve_time` [s] and the list `nmpc_status`. A sub-environment waiting for its autoreset
    /// gets zeros (its action is ignored by the next step). `options` as in `Simulator.nmpc_action`.
    #[pyo3(signature = (options = None))]
    fn nmpc_actions<'py>(
        &mut self,
        py: Python<'py>,
        options: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyDict>)> {
        let options = nmpc_options(py, options)?;
        let (n, act) = (self.envs.num_envs(), self.envs.spec().act_dim());
        let envs = &mut self.envs;
        let decisions: Vec<Option<NmpcDecision>> = detached(py, || envs.nmpc_decisions(&options))?;
        let mut actions = Vec::with_capacity(n * act);
        let (mut fallback, mut times, mut status) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
        for d in decisions {
            match d {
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
        Ok((rows(py, n, act, actions), info))
    }

    /// Every sub-environment's history-independent NMPC label (`Simulator.nmpc_label`), computed
    /// in parallel with the GIL released: `(actions (num_envs, act_dim), info)` with per-env arrays
    /// `nmpc_label_converged`, `nmpc_label_iterations` and `nmpc_label_last_change`; a sub-env
    /// waiting for its autoreset gets zeros (converged, no iteration).
    fn nmpc_labels<'py>(
        &self,
        py: Python<'py>,
        options: Option<&Bound<'py, PyAny>>,
        tolerance: f64,
        max_iterations: u32,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyDict>)> {
        let options = nmpc_options(py, options)?;
        let convergence = LabelConvergence { tolerance, max_iterations };
        let (n, act) = (self.envs.num_envs(), self.envs.spec().act_dim());
        let envs = &self.envs;
        let labels = detached(py, || envs.nmpc_labels(&options, &convergence))?;
        let mut actions = Vec::with_capacity(n * act);
        let (mut converged, mut iterations, mut changes) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
        for label in labels {
            let label = label.unwrap_or(NmpcLabel { action: vec![0.0; act], iterations: 0, converged: true, last_change: 0.0 });
            actions.extend_from_slice(&label.action);
            converged.push(label.converged);
            iterations.push(label.iterations);
            changes.push(label.last_change);
        }
        let info = PyDict::new(py);
        info.set_item("nmpc_label_converged", converged.into_pyarray(py))?;
        info.set_item("nmpc_label_iterations", iterations.into_pyarray(py))?;
        info.set_item("nmpc_label_last_change", changes.into_pyarray(py))?;
        Ok((rows(py, n, act, actions), info))
    }

    /// Every sub-environment's current observation, `(num_envs, obs_dim)` (as the last step or
    /// reset returned them).
    fn observations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        let (n, dim) = (self.envs.num_envs(), self.envs.spec().obs_dim());
        let mut obs = vec![0.0f32; n * dim];
        self.envs.observe(&mut obs);
        rows(py, n, dim, obs)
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

/// Unpickles a `Simulator` (see `Simulator.__reduce__`).
#[pyfunction]
fn _restore_simulator(py: Python<'_>, kwargs: &Bound<'_, PyDict>, recording: bool, state: &[u8]) -> PyResult<Simulator> {
    let mut sim = Simulator { core: Env::with_spec(make_spec(py, Some(kwargs))?, 0) };
    sim.core.set_recording(recording);
    sim.set_state(py, state)?;
    Ok(sim)
}

/// Unpickles a `VecSimulator` (see `VecSimulator.__reduce__`).
#[pyfunction]
#[pyo3(signature = (num_envs, kwargs, snapshots, pending_reset, recording = false))]
fn _restore_vec_simulator(
    py: Python<'_>,
    num_envs: usize,
    kwargs: &Bound<'_, PyDict>,
    snapshots: Vec<Vec<u8>>,
    pending_reset: Vec<bool>,
    recording: bool,
) -> PyResult<VecSimulator> {
    let spec = make_spec(py, Some(kwargs))?;
    let mut sim = VecSimulator { envs: detached(py, || VecEnv::with_spec(spec, num_envs, 0))? };
    sim.envs.set_recording(recording);
    sim.set_state(py, snapshots, pending_reset)?;
    Ok(sim)
}

/// Valid keyword parameters and their defaults.
#[pyfunction]
fn default_config(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    config_dict(py, &EnvConfig::default())
}

/// The `residual` keyword's value checked and completed: `None`, or the dict of every key of the
/// option (missing ones at their defaults, the shield's likewise); a wrong key, type or value
/// raises `InvalidParameterError` (what the Python `Residual` checks itself with).
#[pyfunction]
fn residual_option<'py>(py: Python<'py>, value: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let mut c = EnvConfig::default();
    let v = config_value(py, "residual", ConfigKind::Options, value)?;
    c.set("residual", v).map_err(|e| to_pyerr(py, e.into()))?;
    c.residual.as_ref().map(ResidualConfig::validate).transpose().map_err(|e| to_pyerr(py, e.into()))?;
    py_value(py, c.get("residual").expect("a key"))
}

/// The NMPC's options checked and completed as a dict (`Simulator.nmpc_action`'s `options`,
/// every key given; the guard's parameters `None` with `single_support="off"`); what the Python
/// `NmpcOptions` checks itself with.
#[pyfunction]
#[pyo3(name = "nmpc_options")]
fn checked_nmpc_options<'py>(py: Python<'py>, options: Option<&Bound<'py, PyAny>>) -> PyResult<Bound<'py, PyAny>> {
    py_value(py, ConfigValue::Map(nmpc_options(py, options)?.entries()))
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
    m.add_function(wrap_pyfunction!(residual_option, m)?)?;
    m.add_function(wrap_pyfunction!(checked_nmpc_options, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_for_tests, m)?)?;
    m.add_function(wrap_pyfunction!(_restore_simulator, m)?)?;
    m.add_function(wrap_pyfunction!(_restore_vec_simulator, m)?)?;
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
    m.add("ACTION_MODES", ActionMode::ALL.map(|m| m.as_str()).to_vec())?;
    m.add("MAX_WALK_STEPS", model_api::MAX_WALK_STEPS)?;
    m.add("MAX_RECORDED_WALK_STEPS", model_api::MAX_RECORDED_WALK_STEPS)?;
    m.add("MODEL_INPUT_BOUND", model_api::MODEL_INPUT_BOUND)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
