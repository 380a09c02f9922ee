//! Thrust laws for the DS window: what a policy does, as a Rust trait, plus the simple baselines.

use crate::error::BipedError;
use crate::model::state::{BipedState, Phase};
use crate::sim::hybrid::ThrustLaw;
use crate::sim::system::Biped;
use crate::sim::window::HipTorque;
use crate::sim::window::{ds_interval, DsAction};

/// Thrusters off: the robot must fail within a few steps (this is a thruster-assisted gait).
#[derive(Clone, Copy, Debug, Default)]
pub struct ZeroThrust;

impl ThrustLaw for ZeroThrust {
    fn window_thrust(&mut self, _: &Biped, _: &BipedState, out: &mut [f64]) -> Result<(), BipedError> {
        out.fill(0.0);
        Ok(())
    }
}

/// The same thrust in every interval of every window.
#[derive(Clone, Debug)]
pub struct ConstantThrust(pub Vec<f64>);

impl ThrustLaw for ConstantThrust {
    fn window_thrust(&mut self, _: &Biped, _: &BipedState, out: &mut [f64]) -> Result<(), BipedError> {
        if out.len() != self.0.len() {
            return Err(BipedError::WrongLength { what: "constant thrust", expected: out.len(), got: self.0.len() });
        }
        out.copy_from_slice(&self.0);
        Ok(())
    }
}

/// The default DS thrust law: at the start of each window, one thrust level `s` in `[0, 1]` of every
/// thruster's maximum, held for the whole window, chosen by root finding so that the stance-leg
/// velocity at the end of the window equals the nominal orbit's at the phase reached:
/// `q1'(t_end; s) = q1'_nominal(theta(t_end; s))`. If no level reaches it, the nearest end of the
/// range is used; a trial window that fails (slip, lift-off) counts as "too much thrust".
#[derive(Clone, Debug)]
pub struct VelocityRecoveryThrust {
    /// Step or bracket width at which the root finding stops (fraction of the maximum) (default: 1e-4).
    pub tolerance: f64,
    /// Most trial windows after the two ends of the range (default: 40).
    pub max_iterations: u32,
    /// The level chosen for the current window, keyed by (gait step, window start time).
    chosen: Option<(u32, u64, f64)>,
}

impl Default for VelocityRecoveryThrust {
    fn default() -> Self {
        Self { tolerance: 1e-4, max_iterations: 40, chosen: None }
    }
}

impl VelocityRecoveryThrust {
    /// The level chosen for the current window with its window key (a snapshot of the law).
    pub fn chosen_level(&self) -> Option<(u32, u64, f64)> {
        self.chosen
    }

    /// Restores [`VelocityRecoveryThrust::chosen_level`].
    pub fn set_chosen_level(&mut self, chosen: Option<(u32, u64, f64)>) {
        self.chosen = chosen;
    }

    /// Velocity error at the window end for thrust level `s` (positive: too fast, or a failed trial).
    fn window_error(sys: &Biped, state: &BipedState, s: f64) -> Result<f64, BipedError> {
        let thrust: Vec<f64> = sys.model().thrusters.iter().map(|t| s * t.max_thrust).collect();
        let mut current = state.clone();
        while let Phase::Window { .. } = current.phase {
            let out = ds_interval(sys, &current, &DsAction { thrust: &thrust, hip_torque: HipTorque::Builtin }, None)?;
            if out.termination.is_some() {
                return Ok(f64::INFINITY);
            }
            current = out.state;
        }
        let theta = sys.gait().phase(current.qe[0]);
        let error = sys.orbit().phase_velocity_error(theta, current.qde[0]);
        // Off the orbit's table: counts as "too little thrust".
        Ok(if error.is_nan() { f64::NEG_INFINITY } else { error })
    }

    /// The thrust level for a window starting at `state`: the Illinois variant of regula falsi on
    /// the bracket `[0, 1]`, bisection while an end is a failed trial. It stops when the next
    /// estimate is within `tolerance` of the last level tried (the error is close to linear in the
    /// level, so that estimate is far closer to the root than `tolerance`) or when the bracket is
    /// narrower than `tolerance`.
    pub fn level(&self, sys: &Biped, state: &BipedState) -> Result<f64, BipedError> {
        let e0 = Self::window_error(sys, state, 0.0)?;
        if e0 >= 0.0 {
            return Ok(0.0);
        }
        let e1 = Self::window_error(sys, state, 1.0)?;
        if e1 <= 0.0 {
            return Ok(1.0);
        }
        let (mut a, mut ea, mut b, mut eb) = (0.0, e0, 1.0, e1);
        let mut last_tried = f64::NAN;
        // Which end the last trial replaced: Illinois halves the other end's error when the same end
        // is replaced twice in a row, so that a curved error cannot hold one end still.
        let mut last_replaced_upper = None;
        for _ in 0..self.max_iterations {
            if b - a <= self.tolerance {
                break;
            }
            let finite_ends = ea.is_finite() && eb.is_finite();
            let mut s = if finite_ends { (a * eb - b * ea) / (eb - ea) } else { 0.5 * (a + b) };
            if finite_ends && (s - last_tried).abs() <= self.tolerance && s >= a && s <= b {
                return Ok(s);
            }
            if !(s > a + 0.1 * self.tolerance && s < b - 0.1 * self.tolerance) {
                s = 0.5 * (a + b);
            }
            let e = Self::window_error(sys, state, s)?;
            last_tried = s;
            let upper = e > 0.0;
            if upper {
                (b, eb) = (s, e);
                if last_replaced_upper == Some(true) && ea.is_finite() {
                    ea *= 0.5;
                }
            } else {
                (a, ea) = (s, e);
                if last_replaced_upper == Some(false) && eb.is_finite() {
                    eb *= 0.5;
                }
            }
            last_replaced_upper = Some(upper);
        }
        Ok(0.5 * (a + b))
    }
}

impl ThrustLaw for VelocityRecoveryThrust {
    fn window_thrust(&mut self, sys: &Biped, state: &BipedState, out: &mut [f64]) -> Result<(), BipedError> {
        let Some(key) = state.window_key(sys.settings().ds_interval) else {
            out.fill(0.0);
            return Ok(());
        };
        let level = match self.chosen {
            Some((step, start, level)) if (step, start) == key => level,
            _ => {
                let level = self.level(sys, state)?;
                self.chosen = Some((key.0, key.1, level));
                level
            }
        };
        for (o, t) in out.iter_mut().zip(&sys.model().thrusters) {
            *o = level * t.max_thrust;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::start::{perturbed_start, seeded_rng};

    /// The level's window-end error root by bisection alone, to `width`.
    fn bisected_root(sys: &Biped, state: &BipedState, width: f64) -> f64 {
        let (mut a, mut b) = (0.0, 1.0);
        while b - a > width {
            let s = 0.5 * (a + b);
            if VelocityRecoveryThrust::window_error(sys, state, s).unwrap() > 0.0 {
                b = s;
            } else {
                a = s;
            }
        }
        0.5 * (a + b)
    }

    #[test]
    fn the_level_is_the_window_end_velocity_root_to_the_tolerance() {
        let sys = Biped::default();
        let law = VelocityRecoveryThrust::default();
        let mut rng = seeded_rng(7);
        let mut interior = 0;
        for k in 0..12 {
            let start = if k == 0 { sys.nominal_start() } else { perturbed_start(&sys, &mut rng, 0.1).unwrap() };
            let e0 = VelocityRecoveryThrust::window_error(&sys, &start, 0.0).unwrap();
            let e1 = VelocityRecoveryThrust::window_error(&sys, &start, 1.0).unwrap();
            let level = law.level(&sys, &start).unwrap();
            if e0 >= 0.0 || e1 <= 0.0 {
                // No root inside the range: the nearest end.
                assert_eq!(level, if e0 >= 0.0 { 0.0 } else { 1.0 }, "start {k}");
                continue;
            }
            let root = bisected_root(&sys, &start, 1e-9);
            assert!((level - root).abs() <= law.tolerance, "start {k}: level {level}, root {root}");
            interior += 1;
        }
        assert!(interior >= 6, "only {interior} of 12 starts have a level inside the range");
    }
}
