//! The DS action as the env and every policy see it: normalised entries in `[-1, 1]`, decoded here
//! once so that the NMPC baseline and a learned policy control exactly the same thing.

use nalgebra::Vector2;

use crate::error::{parse_named, BipedError};
use crate::model::params::BipedModel;
use crate::sim::window::HipTorque;

/// Which channels a DS action drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum ActionMode {
    /// One entry per thruster; the built-in controller sets the hip torques.
    #[default]
    Thrust,
    /// One entry per thruster, then the two hip torques `(u2, u3)`.
    Full,
}

impl ActionMode {
    /// Every mode.
    pub const ALL: [ActionMode; 2] = [Self::Thrust, Self::Full];

    /// Parses a name of [`ActionMode::as_str`]: `"thrust"` or `"full"`.
    pub fn parse(name: &str) -> Result<Self, BipedError> {
        parse_named(Self::ALL, Self::as_str, "action_mode", "action mode", "", name)
    }

    /// Name accepted by [`ActionMode::parse`].
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Thrust => "thrust",
            Self::Full => "full",
        }
    }

    /// Number of action entries for `model`.
    pub fn dim(&self, model: &BipedModel) -> usize {
        model.thrusters.len() + if *self == Self::Full { 2 } else { 0 }
    }
}

/// Physical input of a DS interval decoded from a normalised action.
#[derive(Clone, Debug, PartialEq)]
pub struct DecodedAction {
    /// Thrust per thruster \[N\].
    pub thrust: Vec<f64>,
    /// Held hip torques in [`ActionMode::Full`], else the built-in controller.
    pub hip_torque: HipTorque,
}

/// Decodes a normalised action: each entry is clipped to `[-1, 1]`; thruster entries map affinely
/// onto `[min_thrust, max_thrust]` (`-1 -> min`, `+1 -> max`; for the default unidirectional
/// thruster `-1 -> 0 N`), torque entries scale by `torque_limit`. NaN/inf or a wrong length is an
/// error.
pub fn decode_action(model: &BipedModel, mode: ActionMode, action: &[f64]) -> Result<DecodedAction, BipedError> {
    validate_action(model, mode, action)?;
    let clip = |v: f64| v.clamp(-1.0, 1.0);
    let thrust = model
        .thrusters
        .iter()
        .zip(action)
        .map(|(t, &a)| {
            let (lo, hi) = (t.min_thrust(), t.max_thrust);
            lo + 0.5 * (clip(a) + 1.0) * (hi - lo)
        })
        .collect();
    let hip_torque = match mode {
        ActionMode::Thrust => HipTorque::Builtin,
        ActionMode::Full => {
            let n = model.thrusters.len();
            HipTorque::Held(Vector2::new(clip(action[n]), clip(action[n + 1])) * model.torque_limit)
        }
    };
    Ok(DecodedAction { thrust, hip_torque })
}

/// The checks of [`decode_action`] alone: `action` has [`ActionMode::dim`] entries, all finite.
pub fn validate_action(model: &BipedModel, mode: ActionMode, action: &[f64]) -> Result<(), BipedError> {
    let expected = mode.dim(model);
    if action.len() != expected {
        return Err(BipedError::WrongLength { what: "action", expected, got: action.len() });
    }
    if action.iter().any(|v| !v.is_finite()) {
        return Err(BipedError::NonFinite { what: "action" });
    }
    Ok(())
}

/// Normalised action entry of a thrust \[N\] for thruster `index` (inverse of the affine map).
pub fn normalise_thrust(model: &BipedModel, index: usize, thrust: f64) -> f64 {
    let t = &model.thrusters[index];
    let (lo, hi) = (t.min_thrust(), t.max_thrust);
    if hi > lo {
        (2.0 * (thrust - lo) / (hi - lo) - 1.0).clamp(-1.0, 1.0)
    } else {
        -1.0
    }
}
