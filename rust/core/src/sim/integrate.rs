//! Fixed-step classical Runge-Kutta and event location.

use nalgebra::SVector;

use crate::error::BipedError;

/// One classical fourth-order Runge-Kutta step of `x' = f(x)` (autonomous: time-varying inputs are
/// held over the step by the callers).
pub fn rk4_step<const N: usize>(
    x: &SVector<f64, N>,
    h: f64,
    mut f: impl FnMut(&SVector<f64, N>) -> Result<SVector<f64, N>, BipedError>,
) -> Result<SVector<f64, N>, BipedError> {
    let k1 = f(x)?;
    rk4_step_with_slope(x, &k1, h, f)
}

/// [`rk4_step`] with the slope at `x` already known (the simulator has it from the guard
/// evaluation at the end of the previous step), saving one of the four evaluations.
pub fn rk4_step_with_slope<const N: usize>(
    x: &SVector<f64, N>,
    k1: &SVector<f64, N>,
    h: f64,
    mut f: impl FnMut(&SVector<f64, N>) -> Result<SVector<f64, N>, BipedError>,
) -> Result<SVector<f64, N>, BipedError> {
    let k1 = *k1;
    let k2 = f(&(x + 0.5 * h * k1))?;
    let k3 = f(&(x + 0.5 * h * k2))?;
    let k4 = f(&(x + h * k3))?;
    Ok(x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
}

/// Locates the zero of a guard `g(tau)` bracketed by `g(0) > 0 >= g(h)` with the Illinois variant
/// of regula falsi. Returns a `tau` on the far side of the zero (`g(tau) <= 0`), within `tolerance`
/// of it, so the event has happened at the returned time.
pub fn locate_event(
    h: f64,
    g0: f64,
    gh: f64,
    tolerance: f64,
    mut g: impl FnMut(f64) -> Result<f64, BipedError>,
) -> Result<f64, BipedError> {
    if !(g0 > 0.0) {
        return Ok(0.0);
    }
    let (mut a, mut ga, mut b, mut gb) = (0.0, g0, h, gh);
    let mut side = 0i8;
    for _ in 0..100 {
        if b - a <= tolerance {
            break;
        }
        let mut t = (a * gb - b * ga) / (gb - ga);
        if !(t > a && t < b) {
            t = 0.5 * (a + b);
        }
        let gt = g(t)?;
        if !gt.is_finite() {
            return Err(BipedError::NonFinite { what: "event guard" });
        }
        if gt > 0.0 {
            a = t;
            ga = gt;
            if side == 1 {
                gb *= 0.5;
            }
            side = 1;
        } else {
            b = t;
            gb = gt;
            if side == -1 {
                ga *= 0.5;
            }
            side = -1;
        }
    }
    Ok(b)
}
