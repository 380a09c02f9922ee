//! The nominal orbit: the zero dynamics of the gait's virtual constraints (the robot held exactly
//! on them, no thrust) through the gait's nominal start, and the phase-velocity error against it.

use nalgebra::Vector3;

use crate::model::gait::Gait;
use crate::model::params::BipedModel;
use crate::physics::dynamics::pinned_dynamics;

/// The nominal orbit in single support: the zero dynamics (the robot held exactly on the
/// virtual constraints, no thrust) through `(theta = 0, q1' = nominal_stance_velocity)`, tabulated
/// on a uniform grid in `theta`. `d(theta'^2 / 2) / d theta` follows from the unactuated row of the
/// pinned dynamics; see docs/MODEL.md, "Nominal orbit".
#[derive(Clone, Debug, PartialEq)]
pub struct NominalOrbit {
    theta_min: f64,
    step: f64,
    /// `q1'` at each grid point [rad/s]; NaN where the zero dynamics would have stopped.
    stance_velocity: Vec<f64>,
    /// Time from `theta = 0` to `theta = 1` along the orbit \[s\] (`inf` if it stalls).
    pub step_period: f64,
}

impl NominalOrbit {
    const THETA_MIN: f64 = -0.25;
    const THETA_MAX: f64 = 1.25;
    const CELLS: usize = 600;

    /// Integrates the zero dynamics of `gait` on `model`.
    pub fn new(model: &BipedModel, gait: &Gait) -> Self {
        let step = (Self::THETA_MAX - Self::THETA_MIN) / Self::CELLS as f64;
        let zero_index = (-Self::THETA_MIN / step).round() as usize;
        let mut z = vec![f64::NAN; Self::CELLS + 1];
        let theta_dot0 = gait.nominal_stance_velocity / gait.phase_span();
        z[zero_index] = 0.5 * theta_dot0 * theta_dot0;
        let theta_at = |i: usize| Self::THETA_MIN + i as f64 * step;
        for i in zero_index..Self::CELLS {
            z[i + 1] = rk4_scalar(|t, z| zero_dynamics_slope(model, gait, t, z), theta_at(i), z[i], step);
            if !(z[i + 1] > 0.0) {
                z[i + 1] = f64::NAN;
                break;
            }
        }
        for i in (1..=zero_index).rev() {
            z[i - 1] = rk4_scalar(|t, z| zero_dynamics_slope(model, gait, t, z), theta_at(i), z[i], -step);
            if !(z[i - 1] > 0.0) {
                z[i - 1] = f64::NAN;
                break;
            }
        }
        let span = gait.phase_span();
        let stance_velocity: Vec<f64> = z.iter().map(|&z| span * (2.0 * z).sqrt()).collect();
        // Step period: integral of d theta / theta' over [0, 1] by the trapezoid rule.
        let end_index = ((1.0 - Self::THETA_MIN) / step).round() as usize;
        let mut period = 0.0;
        for i in zero_index..end_index {
            let a = span / stance_velocity[i];
            let b = span / stance_velocity[i + 1];
            period += 0.5 * (a + b) * step;
        }
        Self { theta_min: Self::THETA_MIN, step, stance_velocity, step_period: if period.is_finite() { period } else { f64::INFINITY } }
    }

    /// `q1'` of the nominal orbit at phase `theta` [rad/s] (linear interpolation; NaN outside the
    /// table or where the orbit stalls).
    pub fn stance_velocity(&self, theta: f64) -> f64 {
        let x = (theta - self.theta_min) / self.step;
        if !(x >= 0.0) || x > (self.stance_velocity.len() - 1) as f64 {
            return f64::NAN;
        }
        let i = (x.floor() as usize).min(self.stance_velocity.len() - 2);
        let f = x - i as f64;
        (1.0 - f) * self.stance_velocity[i] + f * self.stance_velocity[i + 1]
    }

    /// The phase-velocity error `q1' - q1'_nominal(theta)` [rad/s] of a state at phase `theta` with
    /// stance velocity `q1_dot`: the one definition the invariance error, the NMPC's cost and the
    /// env's observation and info share. NaN where the orbit is undefined (see
    /// [`NominalOrbit::stance_velocity`]); each user says how it bounds that case.
    pub fn phase_velocity_error(&self, theta: f64, q1_dot: f64) -> f64 {
        q1_dot - self.stance_velocity(theta)
    }

    /// Whether the orbit reaches `theta = 1` with positive phase velocity.
    pub fn reaches_impact(&self) -> bool {
        self.stance_velocity(1.0).is_finite() && self.step_period.is_finite()
    }
}

/// `dz/d theta` with `z = theta'^2 / 2` on the zero-dynamics manifold.
fn zero_dynamics_slope(model: &BipedModel, gait: &Gait, theta: f64, z: f64) -> f64 {
    let h = gait.constraints(theta);
    let q = gait.configuration(theta);
    let v = Vector3::new(gait.phase_span(), h.d1[0], h.d1[1]); // q' = v theta'
    let dv = Vector3::new(0.0, h.d2[0], h.d2[1]); // q'' = v theta'' + dv theta'^2
    let at_rest = pinned_dynamics(model, &q, &Vector3::zeros());
    let moving = pinned_dynamics(model, &q, &v);
    let gravity = at_rest.bias[0];
    let coriolis = moving.bias[0] - gravity; // quadratic in theta'
    let d0 = at_rest.mass.row(0);
    let inertia = (d0 * v)[0];
    let quadratic = (d0 * dv)[0] + coriolis;
    -(quadratic * 2.0 * z + gravity) / inertia
}

fn rk4_scalar(f: impl Fn(f64, f64) -> f64, t: f64, y: f64, h: f64) -> f64 {
    let k1 = f(t, y);
    let k2 = f(t + 0.5 * h, y + 0.5 * h * k1);
    let k3 = f(t + 0.5 * h, y + 0.5 * h * k2);
    let k4 = f(t + h, y + h * k3);
    y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
}
