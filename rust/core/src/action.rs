//! The DS action as the env and every policy see it: normalised entries in `[-1, 1]`, decoded here
//! once so that the NMPC baseline and a learned policy control exactly the same thing.

use nalgebra::Vector2;

use crate::error::BipedError;
use crate::model::BipedModel;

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
    /// Parses `"thrust"` or `"full"`.
    pub fn parse(name: &str) -> Result<Self, BipedError> {
        match name {
            "thrust" => Ok(Self::Thrust),
            "full" => Ok(Self::Full),
            other => Err(BipedError::InvalidParameter {
                name: "action_mode",
                reason: format!("unknown action mode {other:?}; valid: \"thrust\", \"full\""),
            }),
        }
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

/// Source of the hip torques `(u2, u3)` [N m] in a DS interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HipTorque {
    /// The built-in virtual-constraint controller, evaluated continuously with the thrust included.
    Builtin,
    /// These torques, held over the interval.
    Held(Vector2<f64>),
    /// The built-in controller's torques plus this held correction, saturated together to the
    /// actuator limit (a residual action; a zero correction is exactly [`HipTorque::Builtin`]).
    BuiltinPlus(Vector2<f64>),
}

impl From<Option<Vector2<f64>>> for HipTorque {
    /// `Some(u)`: held torques; `None`: the built-in controller.
    fn from(u: Option<Vector2<f64>>) -> Self {
        u.map_or(Self::Builtin, Self::Held)
    }
}

/// Physical input of a DS interval decoded from a normalised action.
#[derive(Clone, Debug, PartialEq)]
pub struct DecodedAction {
    /// Thrust per thruster [N].
    pub thrust: Vec<f64>,
    /// Held hip torques in [`ActionMode::Full`], else the built-in controller.
    pub hip_torque: HipTorque,
}

/// Decodes a normalised action: each entry is clipped to `[-1, 1]`; thruster entries map affinely
/// onto `[min_thrust, max_thrust]` (`-1 -> min`, `+1 -> max`; for the default unidirectional
/// thruster `-1 -> 0 N`), torque entries scale by `torque_limit`. NaN/inf or a wrong length is an
/// error.
pub fn decode_action(model: &BipedModel, mode: ActionMode, action: &[f64]) -> Result<DecodedAction, BipedError> {
    let expected = mode.dim(model);
    if action.len() != expected {
        return Err(BipedError::WrongLength { what: "action", expected, got: action.len() });
    }
    if action.iter().any(|v| !v.is_finite()) {
        return Err(BipedError::NonFinite { what: "action" });
    }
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

/// Normalised action entry of a thrust [N] for thruster `index` (inverse of the affine map).
pub fn normalise_thrust(model: &BipedModel, index: usize, thrust: f64) -> f64 {
    let t = &model.thrusters[index];
    let (lo, hi) = (t.min_thrust(), t.max_thrust);
    if hi > lo {
        (2.0 * (thrust - lo) / (hi - lo) - 1.0).clamp(-1.0, 1.0)
    } else {
        -1.0
    }
}
