//! The reference the NMPC tracks, in the output coordinates of the zero-dynamics manifold,
//! `e(x) = (y, q1' - q1'_nominal(theta), y')` (zero exactly on the nominal orbit): the paper's
//! linear interpolation `r_j = (1 - j/W) e(x_window)` from the window's post-impact state to the
//! nominal single-support start, optionally with an adapted phase-velocity offset at its end.

use nalgebra::Vector3;

use crate::control::hzd::output_error;
use crate::sim::system::Biped;

use super::prediction::{Matrix6, Vector6};

/// Output coordinates `e(x) = (0, y2, y3, q1' - q1'_nominal(theta), y2', y3')` of a reduced state.
fn output_coordinates(sys: &Biped, x: &Vector6) -> Vector6 {
    let q = Vector3::new(x[0], x[1], x[2]);
    let qd = Vector3::new(x[3], x[4], x[5]);
    let out = output_error(sys.gait(), &q, &qd);
    // Undefined off the orbit's table: no pull either way.
    let dq1 = sys.orbit().phase_velocity_error(out.theta, x[3]);
    Vector6::new(0.0, out.y[0], out.y[1], if dq1.is_finite() { dq1 } else { 0.0 }, out.y_dot[0], out.y_dot[1])
}

/// The reference of one window: where it starts and the offset it ends at.
#[derive(Clone, Copy, Debug)]
pub(super) struct Reference {
    /// Reduced post-impact state the window started at `(q, q')` [rad, rad/s].
    pub window_start: Vector6,
    /// Window-end phase-velocity offset `Delta` [rad/s] (0 unless adapted, see
    /// `NmpcParams::speed_adaptation_gain`).
    pub speed_offset: f64,
}

impl Reference {
    /// Deviation `e(x) - r` from the reference `r = (1 - fraction) e(x_window) + fraction Delta`
    /// (`Delta` on the phase-velocity entry only) and its Jacobian in `x` (central differences);
    /// `fraction` [1] is the share of the window elapsed at `x`.
    pub fn error(&self, sys: &Biped, x: &Vector6, fraction: f64) -> (Vector6, Matrix6) {
        let e = output_coordinates(sys, x);
        let mut r = (1.0 - fraction) * output_coordinates(sys, &self.window_start);
        r[3] += fraction * self.speed_offset;
        let h = 1e-6;
        let mut jac = Matrix6::zeros();
        for i in 0..6 {
            let mut d = Vector6::zeros();
            d[i] = h;
            jac.set_column(i, &((output_coordinates(sys, &(x + d)) - output_coordinates(sys, &(x - d))) / (2.0 * h)));
        }
        (e - r, jac)
    }
}
