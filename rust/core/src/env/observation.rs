//! The env's observation: names, bounds, the entries computed from a state, and the sensor noise.

use rand::RngExt;

use crate::control::hzd::output_error;
use crate::model::{BipedState, Phase};
use crate::physics::kinematics::{foot_position, Foot};
use crate::sim::start::SeededRng;
use crate::sim::system::Biped;

/// Bound of the joint angles and of the outputs `y` in the observation \[rad\].
pub const ANGLE_BOUND: f64 = std::f64::consts::PI;
/// Bound of every angular velocity in the observation [rad/s].
pub const VELOCITY_BOUND: f64 = 50.0;

/// Entries of the observation before the last action.
pub const OBS_BASE: usize = 15;

/// Names of the observation entries, in order (the last action adds `last_action_<i>`).
pub const OBS_NAMES: [&str; OBS_BASE] = [
    "q1",
    "q2",
    "q3",
    "qd1",
    "qd2",
    "qd3",
    "window_time_left",
    "stance_contact",
    "rear_contact",
    "rear_foot_height",
    "y1",
    "y2",
    "yd1",
    "yd2",
    "phase_velocity_error",
];

/// The observation's `(low, high)` bounds for `sys` with `act_dim` action entries (the last
/// action's, in `[-1, 1]`).
pub fn observation_bounds(sys: &Biped, act_dim: usize) -> (Vec<f32>, Vec<f32>) {
    let window = sys.settings().window_duration();
    let foot = 2.0 * sys.model().leg_length;
    let (a, v) = (ANGLE_BOUND, VELOCITY_BOUND);
    let mut high = vec![a, a, a, v, v, v, window, 1.0, 1.0, foot, a, a, v, v, v];
    let mut low = vec![-a, -a, -a, -v, -v, -v, 0.0, 0.0, 0.0, -foot, -a, -a, -v, -v, -v];
    high.extend(std::iter::repeat_n(1.0, act_dim));
    low.extend(std::iter::repeat_n(-1.0, act_dim));
    (low.iter().map(|&x| x as f32).collect(), high.iter().map(|&x| x as f32).collect())
}

/// The phase-velocity error as the observation and the info report it [rad/s]: clamped to
/// +-[`VELOCITY_BOUND`], and `+VELOCITY_BOUND` where the nominal orbit is undefined.
pub fn bounded_phase_velocity_error(error: f64) -> f64 {
    if error.is_nan() {
        VELOCITY_BOUND
    } else {
        error.clamp(-VELOCITY_BOUND, VELOCITY_BOUND)
    }
}

/// The first [`OBS_BASE`] observation entries of `state` on `sys`, clipped to the bounds
/// `low`/`high`, NaN replaced by 0.
pub fn physical_entries(sys: &Biped, low: &[f32], high: &[f32], state: &BipedState) -> [f64; OBS_BASE] {
    let settings = sys.settings();
    let q = state.q();
    let qd = state.qd();
    let (time_left, rear) = match state.phase {
        Phase::Window { interval } => {
            (settings.ds_interval * settings.window_intervals.saturating_sub(interval) as f64, state.rear_anchor.is_some())
        }
        Phase::SingleSupport => (0.0, false),
    };
    let rear_height = foot_position(sys.model(), &state.qe, Foot::Swing)[1];
    let out = output_error(sys.gait(), &q, &qd);
    let phase_error = bounded_phase_velocity_error(sys.orbit().phase_velocity_error(out.theta, qd[0]));
    let raw = [
        q[0],
        q[1],
        q[2],
        qd[0],
        qd[1],
        qd[2],
        time_left,
        1.0,
        if rear { 1.0 } else { 0.0 },
        rear_height,
        out.y[0],
        out.y[1],
        out.y_dot[0],
        out.y_dot[1],
        phase_error,
    ];
    let mut v = [0.0; OBS_BASE];
    for i in 0..OBS_BASE {
        let (lo, hi) = (low[i] as f64, high[i] as f64);
        v[i] = if raw[i].is_nan() { 0.0 } else { raw[i].clamp(lo, hi) };
    }
    v
}

/// `state` as the sensors report it: Gaussian noise of standard deviation `noise` on the joint
/// angles \[rad\] and ten times it on the joint velocities [rad/s] (six draws per call).
pub fn measured_state(state: &BipedState, noise: f64, rng: &mut SeededRng) -> BipedState {
    let mut measured = state.clone();
    for i in 0..3 {
        measured.qe[i] += noise * standard_normal(rng);
        measured.qde[i] += 10.0 * noise * standard_normal(rng);
    }
    measured
}

/// Writes the observation: the physical entries of `state` (as float32, clipped to the bounds)
/// and the last action (clipped to [-1, 1]).
pub fn write_observation(entries: &[f64; OBS_BASE], last_action: &[f64], low: &[f32], high: &[f32], out: &mut [f32]) {
    let (physical, actions) = out.split_at_mut(OBS_BASE);
    for (i, (o, x)) in physical.iter_mut().zip(entries).enumerate() {
        *o = (*x as f32).clamp(low[i], high[i]);
    }
    for (o, a) in actions.iter_mut().zip(last_action) {
        *o = (*a as f32).clamp(-1.0, 1.0);
    }
}

/// A standard normal draw (Box-Muller on two uniforms of the env's generator).
fn standard_normal(rng: &mut SeededRng) -> f64 {
    let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}
