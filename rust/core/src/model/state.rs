//! The one mutable state of the simulator (the `mjData` of this crate): coordinates, velocities,
//! contacts, gait phase, time and the governor's reference.

use nalgebra::{Vector2, Vector3};

use crate::error::BipedError;

/// Floating coordinates or velocities `(q1, q2, q3, x_hip, y_hip)` [rad, m].
pub type Vector5 = nalgebra::SVector<f64, 5>;

/// Which feet are held on the ground.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct ContactState {
    /// Stance foot on the ground.
    pub stance: bool,
    /// Swing (rear) foot on the ground.
    pub swing: bool,
}

impl ContactState {
    /// Only the stance foot.
    pub const STANCE: Self = Self { stance: true, swing: false };
    /// Both feet.
    pub const BOTH: Self = Self { stance: true, swing: true };
    /// Neither foot (flight).
    pub const FLIGHT: Self = Self { stance: false, swing: false };
}

/// Where in the gait cycle a state is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Inside the DS window; `interval` control intervals of it have elapsed.
    Window {
        /// Elapsed control intervals.
        interval: u32,
    },
    /// Single support, thrusters off.
    SingleSupport,
}

/// The simulator state.
#[derive(Clone, Debug, PartialEq)]
pub struct BipedState {
    /// Floating coordinates `(q1, q2, q3, x_hip, y_hip)` [rad, m].
    pub qe: Vector5,
    /// Floating velocities [rad/s, m/s].
    pub qde: Vector5,
    /// x of the stance-foot contact point \[m\].
    pub stance_anchor: f64,
    /// x of the rear-foot contact point while that foot is on the ground in the window \[m\].
    pub rear_anchor: Option<f64>,
    /// Gait phase.
    pub phase: Phase,
    /// Simulated time \[s\].
    pub time: f64,
    /// Completed gait steps (impacts of the swing foot).
    pub gait_steps: u32,
    /// Governed velocity reference `w` of `(q2, q3)` [rad/s]: integrated in single support, reset
    /// at the start of each single support to `control::erg::initial_reference`; carried unchanged
    /// through the DS window (where the plain controller runs).
    pub governor: Vector2<f64>,
}

impl BipedState {
    /// The start of the DS window this state is in, as `(gait step, start time in ns)`: the key that
    /// the window controllers use to recognise a new window (None in single support).
    pub fn window_key(&self, ds_interval: f64) -> Option<(u32, u64)> {
        let Phase::Window { interval } = self.phase else { return None };
        let window_start = self.time - interval as f64 * ds_interval;
        Some((self.gait_steps, (window_start * 1e9).round() as u64))
    }

    /// Joint angles `(q1, q2, q3)` \[rad\].
    pub fn q(&self) -> Vector3<f64> {
        Vector3::new(self.qe[0], self.qe[1], self.qe[2])
    }
    /// Joint velocities [rad/s].
    pub fn qd(&self) -> Vector3<f64> {
        Vector3::new(self.qde[0], self.qde[1], self.qde[2])
    }
    /// Which feet are held on the ground in the current phase.
    pub fn contacts(&self) -> ContactState {
        ContactState { stance: true, swing: self.rear_anchor.is_some() }
    }
    /// `NonFinite` if any entry is NaN or infinite.
    pub fn check_finite(&self) -> Result<(), BipedError> {
        let ok = self.qe.iter().chain(self.qde.iter()).all(|v| v.is_finite())
            && self.stance_anchor.is_finite()
            && self.time.is_finite()
            && self.rear_anchor.is_none_or(f64::is_finite)
            && self.governor.iter().all(|v| v.is_finite());
        if ok {
            Ok(())
        } else {
            Err(BipedError::NonFinite { what: "state" })
        }
    }
}
