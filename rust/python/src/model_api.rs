//! The model itself for researchers (`thruster_biped.model()`): equations of motion, contact
//! Jacobians and forces, the impact map, the gait and whole simulated walks as numpy arrays. All
//! on the default system (`Biped::default()`: the paper's parameters, the shipped gait, the ERG on).

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use thruster_biped_core::physics::contact::{constrained_dynamics, Anchors};
use thruster_biped_core::physics::dynamics::{floating_dynamics, pinned_dynamics};
use thruster_biped_core::physics::impact::{relabel, swing_foot_impact};
use thruster_biped_core::physics::kinematics::{foot_jacobian, foot_position, Foot};
use thruster_biped_core::{
    gait_step, perturbed_start, seeded_rng, ActionMode, Biped, BipedModel, ConstantThrust, ContactState, ControlParams, Event, EventKind,
    GroundForce, ImpactKind, Nmpc, NmpcParams, NmpcThrustLaw, PhaseTag, Sample, ThrustLaw, Trajectory, Vector5, VelocityRecoveryThrust,
    ZeroThrust,
};

use thruster_biped_core::env::ConfigKind;
use thruster_biped_core::EnvConfig;

use crate::{detached, invalid, shielded, to_pyerr};

/// Largest magnitude of an entry of a state, velocity or force given to the model functions [SI
/// units]: the dynamics square velocities, so unbounded finite inputs (>= 1e155) overflow to
/// infinity or NaN; well beyond any state the walker reaches.
pub const MODEL_INPUT_BOUND: f64 = 1e6;

/// Most gait steps of one `simulate_walk` without recording (about two minutes of simulation).
pub const MAX_WALK_STEPS: u32 = 1_000_000;

/// Most gait steps of a recorded `simulate_walk`: about 160 samples and 60 kB (Rust and numpy
/// copies) per gait step, so at most 0.6 GB instead of an allocation failure that aborts.
pub const MAX_RECORDED_WALK_STEPS: u32 = 10_000;

/// The entries of `a` when it holds `N` finite numbers of magnitude <= [`MODEL_INPUT_BOUND`].
fn bounded<const N: usize>(py: Python<'_>, name: &str, a: &PyReadonlyArray1<'_, f64>, layout: &str) -> PyResult<[f64; N]> {
    let v = a.as_slice().map_err(|_| invalid(py, format!("`{name}` must be a contiguous float array")))?;
    if v.len() != N || v.iter().any(|x| !x.is_finite() || x.abs() > MODEL_INPUT_BOUND) {
        return Err(invalid(
            py,
            format!("`{name}` must hold {N} finite numbers ({layout}) of magnitude <= {MODEL_INPUT_BOUND:e}, got {v:?}"),
        ));
    }
    Ok(std::array::from_fn(|i| v[i]))
}

fn vec5(py: Python<'_>, name: &str, a: &PyReadonlyArray1<'_, f64>) -> PyResult<Vector5> {
    Ok(Vector5::from(bounded::<5>(py, name, a, "q1, q2, q3, x_hip, y_hip")?))
}

fn vec3(py: Python<'_>, name: &str, a: &PyReadonlyArray1<'_, f64>) -> PyResult<nalgebra::Vector3<f64>> {
    Ok(nalgebra::Vector3::from(bounded::<3>(py, name, a, "q1, q2, q3")?))
}

fn matrix<'py, const R: usize, const C: usize>(py: Python<'py>, m: &nalgebra::SMatrix<f64, R, C>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((R, C), |(i, j)| m[(i, j)]).into_pyarray(py)
}

fn foot_of(py: Python<'_>, name: &str) -> PyResult<Foot> {
    match name {
        "stance" => Ok(Foot::Stance),
        "swing" => Ok(Foot::Swing),
        other => Err(invalid(py, format!("foot must be \"stance\" or \"swing\", got {other:?}"))),
    }
}

fn force<'py>(py: Python<'py>, f: Option<GroundForce>) -> Option<Bound<'py, PyArray1<f64>>> {
    f.map(|f| vec![f.tangential, f.normal].into_pyarray(py))
}

/// Floating-model mass matrix `D_e(q_e)` (5x5), `q_e = (q1, q2, q3, x_hip, y_hip)`.
#[pyfunction]
pub fn mass_matrix<'py>(py: Python<'py>, qe: PyReadonlyArray1<'py, f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let qe = vec5(py, "qe", &qe)?;
    Ok(matrix(py, &floating_dynamics(Biped::default().model(), &qe, &Vector5::zeros()).mass))
}

/// Floating-model bias forces `H_e(q_e, q_e')` (Coriolis, centrifugal, gravity) [N, N m].
#[pyfunction]
pub fn bias_forces<'py>(
    py: Python<'py>,
    qe: PyReadonlyArray1<'py, f64>,
    qde: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (qe, qde) = (vec5(py, "qe", &qe)?, vec5(py, "qde", &qde)?);
    Ok(floating_dynamics(Biped::default().model(), &qe, &qde).bias.as_slice().to_vec().into_pyarray(py))
}

/// A matrix and a vector, as numpy arrays.
type MatrixAndVector<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>);

/// Pinned single-support model `(D_s(q), H_s(q, q'))`, stance foot fixed.
#[pyfunction]
pub fn pinned_model<'py>(py: Python<'py>, q: PyReadonlyArray1<'py, f64>, qd: PyReadonlyArray1<'py, f64>) -> PyResult<MatrixAndVector<'py>> {
    let (q, qd) = (vec3(py, "q", &q)?, vec3(py, "qd", &qd)?);
    let p = pinned_dynamics(Biped::default().model(), &q, &qd);
    Ok((matrix(py, &p.mass), p.bias.as_slice().to_vec().into_pyarray(py)))
}

/// Contact Jacobian `d p_foot / d q_e` (2x5) of `"stance"` or `"swing"`.
#[pyfunction]
pub fn contact_jacobian<'py>(py: Python<'py>, qe: PyReadonlyArray1<'py, f64>, foot: &str) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let qe = vec5(py, "qe", &qe)?;
    Ok(matrix(py, &foot_jacobian(Biped::default().model(), &qe, foot_of(py, foot)?)))
}

/// Constrained dynamics with the given feet held where they are: `{"qdd", "stance", "swing"}`
/// (ground forces `[tangential, normal]` [N], None for a foot not held) under the generalized force
/// `generalized` (5 entries: `B u + Q_thrust`).
#[pyfunction]
#[pyo3(signature = (qe, qde, generalized, stance = true, swing = false))]
pub fn ground_forces<'py>(
    py: Python<'py>,
    qe: PyReadonlyArray1<'py, f64>,
    qde: PyReadonlyArray1<'py, f64>,
    generalized: PyReadonlyArray1<'py, f64>,
    stance: bool,
    swing: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let (qe, qde, q) = (vec5(py, "qe", &qe)?, vec5(py, "qde", &qde)?, vec5(py, "generalized", &generalized)?);
    let sys = Biped::default();
    let anchors =
        Anchors { stance: foot_position(sys.model(), &qe, Foot::Stance)[0], swing: foot_position(sys.model(), &qe, Foot::Swing)[0] };
    let motion = detached(py, || {
        constrained_dynamics(sys.model(), &qe, &qde, &q, ContactState { stance, swing }, &anchors, sys.settings().contact_time_constant)
    })?;
    let d = PyDict::new(py);
    d.set_item("qdd", motion.qdd.as_slice().to_vec().into_pyarray(py))?;
    d.set_item("stance", force(py, motion.forces.stance))?;
    d.set_item("swing", force(py, motion.forces.swing))?;
    Ok(d)
}

/// The swing-foot impact and relabelling at `(q_e, q_e'-)`: kind (`"two_point"`,
/// `"single_contact"` or `"sliding"`), each foot's mode (`"stick"`, `"slide_forward"`,
/// `"slide_backward"`, `"separate"`), post-impact velocities (pre-impact labels), impulses [N s], flags, and the
/// relabelled post-impact `qe`, `qde`.
#[pyfunction]
pub fn impact_map<'py>(py: Python<'py>, qe: PyReadonlyArray1<'py, f64>, qde: PyReadonlyArray1<'py, f64>) -> PyResult<Bound<'py, PyDict>> {
    let (qe, qde) = (vec5(py, "qe", &qe)?, vec5(py, "qde", &qde)?);
    let model = BipedModel::default();
    let out = detached(py, || swing_foot_impact(&model, &qe, &qde))?;
    let d = PyDict::new(py);
    let kind = match out.kind {
        ImpactKind::TwoPoint => "two_point",
        ImpactKind::SingleContact => "single_contact",
        ImpactKind::Sliding => "sliding",
    };
    d.set_item("kind", kind)?;
    d.set_item("landing_mode", out.landing_mode.as_str())?;
    d.set_item("other_mode", out.other_mode.as_str())?;
    d.set_item("qde_post", out.qde_post.as_slice().to_vec().into_pyarray(py))?;
    d.set_item("landing_impulse", vec![out.landing_impulse.tangential, out.landing_impulse.normal].into_pyarray(py))?;
    d.set_item("other_impulse", vec![out.other_impulse.tangential, out.other_impulse.normal].into_pyarray(py))?;
    d.set_item("rejected_pull", out.rejected_pull)?;
    d.set_item("in_friction_cone", out.in_friction_cone)?;
    d.set_item("consistent", out.consistent)?;
    d.set_item("qe_relabelled", relabel(&qe).as_slice().to_vec().into_pyarray(py))?;
    d.set_item("qde_relabelled", relabel(&out.qde_post).as_slice().to_vec().into_pyarray(py))?;
    Ok(d)
}

/// The gait: its JSON fields, plus `h_d(theta)`, `h_d'`, `h_d''` (shape `(len(theta), 2)`) and the
/// nominal orbit's stance velocity at the given phases.
#[pyfunction]
#[pyo3(signature = (theta = None))]
pub fn gait<'py>(py: Python<'py>, theta: Option<PyReadonlyArray1<'py, f64>>) -> PyResult<Bound<'py, PyDict>> {
    let sys = Biped::default();
    let g = &sys.gait();
    let d = PyDict::new(py);
    d.set_item("q1_start", g.q1_start)?;
    d.set_item("q1_end", g.q1_end)?;
    d.set_item("q2_coefficients", g.q2_coefficients().to_vec().into_pyarray(py))?;
    d.set_item("q3_coefficients", g.q3_coefficients().to_vec().into_pyarray(py))?;
    d.set_item("nominal_stance_velocity", g.nominal_stance_velocity)?;
    d.set_item("nominal_step_period", sys.orbit().step_period)?;
    if let Some(theta) = theta {
        let t = theta.as_array().to_vec();
        if let Some(bad) = t.iter().find(|x| !(0.0..=1.0).contains(*x)) {
            return Err(invalid(py, format!("the gait phase `theta` must be in [0, 1] (no NaN), got {bad}")));
        }
        let n = t.len();
        let evals: Vec<_> = t.iter().map(|&x| g.constraints(x)).collect();
        let col = |f: &dyn Fn(usize) -> [f64; 2]| Array2::from_shape_fn((n, 2), |(i, j)| f(i)[j]).into_pyarray(py);
        d.set_item("theta", t.clone().into_pyarray(py))?;
        d.set_item("h", col(&|i| evals[i].value))?;
        d.set_item("dh", col(&|i| evals[i].d1))?;
        d.set_item("ddh", col(&|i| evals[i].d2))?;
        d.set_item("nominal_q1_dot", t.iter().map(|&x| sys.orbit().stance_velocity(x)).collect::<Vec<f64>>().into_pyarray(py))?;
    }
    Ok(d)
}

/// The keys of `simulate_walk`'s `robot` dict: the robot's overrides, each optional.
const ROBOT_KEYS: [&str; 3] = ["torque_limit", "single_support_torque_limit", "thrusters"];

/// The entry `key` of `robot` (`None` when absent or None).
fn robot_entry<'py>(robot: Option<&Bound<'py, PyDict>>, key: &str) -> PyResult<Option<Bound<'py, PyAny>>> {
    Ok(match robot {
        Some(d) => d.get_item(key)?.filter(|v| !v.is_none()),
        None => None,
    })
}

/// The real number at `key` of `robot`, if any; a value of another type is a `TypeError` naming
/// the key, as for an argument.
fn robot_real(robot: Option<&Bound<'_, PyDict>>, key: &str) -> PyResult<Option<f64>> {
    robot_entry(robot, key)?
        .map(|v| v.extract::<f64>().map_err(|e| pyo3::exceptions::PyTypeError::new_err(format!("argument '{key}': {}", e.value(v.py())))))
        .transpose()
}

/// `thruster_biped.model.simulate_walk` (its documentation is there) with the robot's overrides
/// gathered in `robot`, a dict with the optional keys [`ROBOT_KEYS`]: `torque_limit` [N m],
/// `single_support_torque_limit` [N m] and `thrusters` (the env's keyword). `steps` is at most
/// [`MAX_RECORDED_WALK_STEPS`] recorded, [`MAX_WALK_STEPS`] without; Ctrl-C interrupts the walk
/// between gait steps.
#[pyfunction]
#[pyo3(signature = (steps, thrust_law = None, seed = None, noise = 0.0, record = true, robot = None))]
pub fn simulate_walk<'py>(
    py: Python<'py>,
    steps: &Bound<'py, PyAny>,
    thrust_law: Option<&Bound<'py, PyAny>>,
    seed: Option<&Bound<'py, PyAny>>,
    noise: f64,
    record: bool,
    robot: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    if let Some(d) = robot {
        for key in d.keys() {
            let name: String = key.extract()?;
            if !ROBOT_KEYS.contains(&name.as_str()) {
                return Err(invalid(py, format!("unknown robot override {name:?}; valid: {ROBOT_KEYS:?}")));
            }
        }
    }
    let torque_limit = robot_real(robot, "torque_limit")?;
    let single_support_torque_limit = robot_real(robot, "single_support_torque_limit")?;
    let thrusters = robot_entry(robot, "thrusters")?;
    shielded(py, || {
        let limit = if record { MAX_RECORDED_WALK_STEPS } else { MAX_WALK_STEPS };
        let bad_steps = || {
            let hint = if record { format!(" (record=False allows up to {MAX_WALK_STEPS})") } else { String::new() };
            invalid(py, format!("steps must be an integer in [0, {limit}]{hint}, got {steps}"))
        };
        if steps.is_instance_of::<pyo3::types::PyBool>() {
            return Err(bad_steps());
        }
        let steps = match steps.extract::<u64>() {
            Ok(n) if n <= u64::from(limit) => n as u32,
            _ => return Err(bad_steps()),
        };
        let seed = seed.map(|s| crate::seed_value(py, s)).transpose()?.unwrap_or(0);
        let mut sys = Biped::default();
        if let Some(t) = &thrusters {
            // The env's `thrusters` keyword, read and validated the same way.
            let mut config = EnvConfig::default();
            let value = crate::config_value(py, "thrusters", ConfigKind::Thrusters, t)?;
            config.set("thrusters", value).map_err(|e| to_pyerr(py, e.into()))?;
            sys = detached(py, || config.apply_model(&sys, 1.0, 1.0, [1.0; 4], 1.0, 1.0))?;
        }
        if let Some(u) = torque_limit {
            let model = BipedModel { torque_limit: u, ..sys.model().clone() };
            sys = detached(py, || sys.with_model(model))?;
        }
        if let Some(u) = single_support_torque_limit {
            let control = ControlParams { single_support_torque_limit: u, ..*sys.control() };
            sys = detached(py, || sys.with_control(control))?;
        }
        let mut law: Box<dyn ThrustLaw + Send> = match thrust_law {
            None => Box::new(VelocityRecoveryThrust::default()),
            Some(v) => {
                if let Ok(name) = v.extract::<String>() {
                    match name.as_str() {
                        "recovery" => Box::new(VelocityRecoveryThrust::default()),
                        "zero" => Box::new(ZeroThrust),
                        "nmpc" => Box::new(detached(py, || {
                            NmpcThrustLaw::new(Nmpc::new(&sys, NmpcParams::for_system(&sys, ActionMode::Thrust))?)
                        })?),
                        other => {
                            return Err(invalid(
                                py,
                                format!("thrust_law must be \"recovery\", \"nmpc\", \"zero\" or a number [N], got {other:?}"),
                            ))
                        }
                    }
                } else {
                    let f: f64 = v
                        .extract()
                        .map_err(|_| invalid(py, format!("thrust_law must be \"recovery\", \"zero\" or a number [N], got {v}")))?;
                    if !f.is_finite() {
                        return Err(invalid(py, "a constant thrust must be finite".into()));
                    }
                    Box::new(ConstantThrust(vec![f; sys.model().thrusters.len()]))
                }
            }
        };
        let mut state = detached(py, || perturbed_start(&sys, &mut seeded_rng(seed), noise))?;
        let mut trajectory = record.then(Trajectory::default);
        let (mut completed, mut termination) = (0usize, None);
        // One gait step per GIL release (about 0.1 ms each), so Ctrl-C is seen between them.
        for _ in 0..steps {
            let (step_record, next, term) = detached(py, || gait_step(&sys, &state, law.as_mut(), trajectory.as_mut()))?;
            completed += usize::from(step_record.single_support.as_ref().is_some_and(|ss| ss.impact.is_some()));
            state = next;
            py.check_signals()?;
            if term.is_some() {
                termination = term;
                break;
            }
        }
        let termination = termination.map(|r| r.as_str());
        let d = match &trajectory {
            Some(t) => trajectory_dict(py, &t.samples, &t.events, completed, termination, &sys)?,
            None => {
                let d = PyDict::new(py);
                d.set_item("completed_steps", completed)?;
                d.set_item("termination_reason", termination)?;
                d
            }
        };
        d.set_item("final_time", state.time)?;
        d.set_item("final_qe", state.qe.as_slice().to_vec().into_pyarray(py))?;
        d.set_item("final_qde", state.qde.as_slice().to_vec().into_pyarray(py))?;
        Ok(d)
    })
}

/// Recorded samples of a rollout as numpy arrays (`time`, `in_window`, `gait_step`, `qe`,
/// `qde`, `torque`, `thrust_force` (net, all thrusters), `thrusts` (each thruster's thrust, 0
/// while the thrusters are off), `stance_force`, `rear_force` (NaN off contact), `stance_anchor`,
/// `thrust` (the net thrust force's magnitude)), its `events` as `(time, gait_step, name)`,
/// `pushes` (`(k, 3)`: time, horizontal and vertical impulse [N s]), `window_ends` (`(k, 2)`:
/// time and the state's invariance error [rad], whose square is the env's
/// `info["invariance_error"]`), the `plant` it ran on (`Simulator.plant`'s keys) and the given
/// `completed_steps` and `termination_reason`.
pub(crate) fn trajectory_dict<'py>(
    py: Python<'py>,
    s: &[Sample],
    events: &[Event],
    completed: usize,
    termination: Option<&str>,
    sys: &Biped,
) -> PyResult<Bound<'py, PyDict>> {
    let n = s.len();
    let d = PyDict::new(py);
    let rows = |f: &dyn Fn(usize) -> Vec<f64>, w: usize| -> Bound<'py, PyArray2<f64>> {
        Array2::from_shape_fn((n, w), |(i, j)| f(i)[j]).into_pyarray(py)
    };
    let nan2 = |f: Option<GroundForce>| f.map_or(vec![f64::NAN, f64::NAN], |f| vec![f.tangential, f.normal]);
    d.set_item("time", s.iter().map(|x| x.time).collect::<Vec<_>>().into_pyarray(py))?;
    d.set_item("in_window", s.iter().map(|x| x.phase == PhaseTag::Window).collect::<Vec<_>>().into_pyarray(py))?;
    d.set_item("gait_step", s.iter().map(|x| x.gait_step as i64).collect::<Vec<_>>().into_pyarray(py))?;
    d.set_item("qe", rows(&|i| s[i].qe.as_slice().to_vec(), 5))?;
    d.set_item("qde", rows(&|i| s[i].qde.as_slice().to_vec(), 5))?;
    d.set_item("torque", rows(&|i| s[i].torque.as_slice().to_vec(), 2))?;
    d.set_item("thrust_force", rows(&|i| s[i].thrust_force.as_slice().to_vec(), 2))?;
    d.set_item("stance_force", rows(&|i| nan2(s[i].forces.stance), 2))?;
    d.set_item("rear_force", rows(&|i| nan2(s[i].forces.swing), 2))?;
    d.set_item("stance_anchor", s.iter().map(|x| x.stance_anchor).collect::<Vec<_>>().into_pyarray(py))?;
    d.set_item("thrust", s.iter().map(|x| x.thrust_force.norm()).collect::<Vec<_>>().into_pyarray(py))?;
    let k = sys.model().thrusters.len();
    d.set_item("thrusts", rows(&|i| (0..k).map(|j| s[i].thrusts.get(j).copied().unwrap_or(0.0)).collect(), k))?;
    let (mut pushes, mut window_ends) = (Vec::new(), Vec::new());
    for e in events {
        match &e.kind {
            EventKind::Push(impulse) => pushes.extend([e.time, impulse[0], impulse[1]]),
            EventKind::WindowEnd(error) => window_ends.extend([e.time, error.total]),
            _ => {}
        }
    }
    d.set_item("pushes", Array2::from_shape_vec((pushes.len() / 3, 3), pushes).expect("rows of 3").into_pyarray(py))?;
    d.set_item("window_ends", Array2::from_shape_vec((window_ends.len() / 2, 2), window_ends).expect("rows of 2").into_pyarray(py))?;
    d.set_item("plant", crate::plant_summary(py, sys)?)?;
    let listed = PyList::empty(py);
    for e in events {
        let name = match &e.kind {
            EventKind::SwingTouchdown(_) => "swing_touchdown".to_string(),
            EventKind::RearLiftoff => "rear_liftoff".to_string(),
            EventKind::RearTouchdown(_) => "rear_touchdown".to_string(),
            EventKind::WindowEnd(_) => "window_end".to_string(),
            EventKind::Push(_) => "push".to_string(),
            EventKind::Termination(r) => format!("termination:{}", r.as_str()),
        };
        listed.append((e.time, e.gait_step, name))?;
    }
    d.set_item("events", listed)?;
    d.set_item("completed_steps", completed)?;
    d.set_item("termination_reason", termination)?;
    Ok(d)
}
