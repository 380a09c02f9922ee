//! `thruster_biped._core.MlpPolicy`: a learned DS policy (weights exported from Stable-Baselines3
//! by `thruster_biped.policies.ExportedPolicy`) evaluated by the core's [`MlpPolicy`].

use nalgebra::{DMatrix, DVector};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use thruster_biped_core::policies::mlp::PARALLEL_BATCH;
use thruster_biped_core::{Activation, BipedError, DenseLayer, MlpPolicy, ObservationNormalizer, OutputMap};

use crate::{guarded, invalid, shielded, to_pyerr};

/// Observation and action sizes up to which a single observation is served from stack buffers.
const SMALL: usize = 64;

/// A deterministic MLP policy: `act(obs)` for one observation `(obs_dim,)` or a batch
/// `(n, obs_dim)`, float64 in and out.
#[pyclass(name = "MlpPolicy", module = "thruster_biped._core", frozen)]
pub struct PyMlpPolicy {
    policy: MlpPolicy,
}

#[pymethods]
impl PyMlpPolicy {
    /// `layers`: `(weight (out, in), bias (out,), activation)` with activation `"identity"`,
    /// `"tanh"` or `"relu"`; `output`: `"clip"` (clip to `[low, high]`) or `"tanh"` (squash and
    /// rescale to it); `normalizer`: the observation normalisation (VecNormalize's) as
    /// `(mean, var, epsilon, clip)`, or None.
    #[new]
    #[pyo3(signature = (layers, output, low, high, normalizer = None))]
    fn new(
        py: Python<'_>,
        layers: Vec<(PyReadonlyArray2<'_, f64>, PyReadonlyArray1<'_, f64>, String)>,
        output: &str,
        low: Vec<f64>,
        high: Vec<f64>,
        normalizer: Option<(Vec<f64>, Vec<f64>, f64, f64)>,
    ) -> PyResult<Self> {
        shielded(py, || {
            let output = match output {
                "clip" => OutputMap::Clip,
                "tanh" => OutputMap::TanhScale,
                other => return Err(invalid(py, format!("output must be \"clip\" or \"tanh\", got {other:?}"))),
            };
            let mut dense = Vec::with_capacity(layers.len());
            for (weight, bias, activation) in &layers {
                let w = weight.as_array();
                let (rows, cols) = (w.shape()[0], w.shape()[1]);
                dense.push(DenseLayer {
                    weight: DMatrix::from_fn(rows, cols, |i, j| w[(i, j)]),
                    bias: DVector::from_iterator(bias.len(), bias.as_array().iter().copied()),
                    activation: Activation::parse(activation).map_err(|e| to_pyerr(py, e.into()))?,
                });
            }
            let normalizer = match normalizer {
                Some((mean, var, epsilon, clip)) => {
                    Some(ObservationNormalizer::new(mean, var, epsilon, clip).map_err(|e| to_pyerr(py, e.into()))?)
                }
                None => None,
            };
            let policy = MlpPolicy::new(normalizer, dense, output, low, high).map_err(|e| to_pyerr(py, e.into()))?;
            Ok(Self { policy })
        })
    }

    /// Entries of an observation.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.policy.obs_dim()
    }

    /// Entries of an action.
    #[getter]
    fn act_dim(&self) -> usize {
        self.policy.act_dim()
    }

    /// Stable-Baselines3's `predict(observation, state=None, episode_start=None,
    /// deterministic=True) -> (actions, None)`; only deterministic actions exist.
    #[pyo3(signature = (observation, state = None, episode_start = None, deterministic = true))]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        observation: &Bound<'py, PyAny>,
        state: Option<&Bound<'py, PyAny>>,
        episode_start: Option<&Bound<'py, PyAny>>,
        deterministic: bool,
    ) -> PyResult<(Bound<'py, PyAny>, Option<Py<PyAny>>)> {
        let _ = (state, episode_start); // no recurrent state
        if !deterministic {
            return Err(invalid(py, "an exported policy is deterministic (its mean action); pass deterministic=True".into()));
        }
        Ok((self.act(py, observation)?, None))
    }

    /// The action for one observation (a 1-D array) or the actions for a batch (2-D, one row each),
    /// float32 (as SB3's `predict`); observations may be float32 or float64.
    fn act<'py>(&self, py: Python<'py>, obs: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let policy = &self.policy;
        let (act, dim) = (policy.act_dim(), policy.obs_dim());
        // One float32 observation of a usual size (the single-env call): stack buffers and one
        // numpy allocation instead of four heap ones; the batch path below is the general one.
        if let Ok(a) = obs.cast::<PyArray1<f32>>() {
            if a.len() == dim && dim <= SMALL && act <= SMALL {
                if let Ok(v) = a.to_vec() {
                    let mut x = [0.0f64; SMALL];
                    x[..dim].iter_mut().zip(&v).for_each(|(xi, &vi)| *xi = f64::from(vi));
                    let mut out = [0.0f64; SMALL];
                    guarded(|| policy.act(&x[..dim], &mut out[..act])).map_err(|e| to_pyerr(py, e))?;
                    let out32: [f32; SMALL] = out.map(|v| v as f32);
                    return Ok(PyArray1::from_slice(py, &out32[..act]).into_any());
                }
            }
        }
        let (flat, width, batch) = observations(py, obs)?;
        if width != dim {
            return Err(to_pyerr(py, BipedError::WrongLength { what: "observation", expected: dim, got: width }.into()));
        }
        let rows = flat.len() / dim;
        let mut out = vec![0.0; rows * act];
        let run = || policy.act_batch(&flat, &mut out);
        if rows >= PARALLEL_BATCH { py.detach(|| guarded(run)) } else { guarded(run) }.map_err(|e| to_pyerr(py, e))?;
        let out: Vec<f32> = out.into_iter().map(|v| v as f32).collect();
        if batch {
            Ok(Array2::from_shape_vec((rows, act), out).expect("shape matches").into_pyarray(py).into_any())
        } else {
            Ok(out.into_pyarray(py).into_any())
        }
    }
}

/// The entries of a float32 or float64 array of shape `(obs_dim,)` or `(n, obs_dim)`, row by row,
/// the length of a row, and whether it was a batch.
fn observations(py: Python<'_>, obs: &Bound<'_, PyAny>) -> PyResult<(Vec<f64>, usize, bool)> {
    let bad = || invalid(py, format!("observations must be a float32 or float64 array of shape (obs_dim,) or (n, obs_dim), got {obs}"));
    // `to_vec` copies under the GIL without numpy's borrow tracking (a noticeable share of a
    // microsecond-long call); non-contiguous arrays take the element-wise path.
    if let Ok(a) = obs.cast::<PyArray1<f32>>() {
        let v = a.to_vec().unwrap_or_else(|_| a.readonly().as_array().to_vec());
        return Ok((v.into_iter().map(f64::from).collect(), a.len(), false));
    }
    if let Ok(a) = obs.cast::<PyArray1<f64>>() {
        let v = a.to_vec().unwrap_or_else(|_| a.readonly().as_array().to_vec());
        return Ok((v, a.len(), false));
    }
    if let Ok(a) = obs.cast::<PyArray2<f32>>() {
        return Ok((a.readonly().as_array().iter().map(|&v| v as f64).collect(), a.shape()[1], true));
    }
    if let Ok(a) = obs.cast::<PyArray2<f64>>() {
        return Ok((a.readonly().as_array().iter().copied().collect(), a.shape()[1], true));
    }
    Err(bad())
}
