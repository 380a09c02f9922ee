//! The env's keyword parameters, defined once: the [`EnvConfig`] struct, its defaults, the list of
//! keys and their kinds, reading and writing by key (what the Python keywords go through), and the
//! validation. The binding and the Python package read the keys from here (`EnvConfig::KEYS`, the
//! spec's `config`), they do not list them.

use crate::control::hzd::ControlParams;
use crate::error::BipedError;
use crate::model::BipedModel;
use crate::policies::action::ActionMode;
use crate::sim::system::Biped;

/// What values a configuration key takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigKind {
    /// A non-negative integer.
    Integer,
    /// A real number.
    Real,
    /// A real number, or none (read as `+inf`: no limit).
    RealOrNone,
    /// True or false.
    Flag,
    /// One of a set of names.
    Name,
}

/// A configuration value, as read or written by key.
#[derive(Clone, Debug, PartialEq)]
pub enum ConfigValue {
    /// An integer.
    Integer(u64),
    /// A real number.
    Real(f64),
    /// A flag.
    Flag(bool),
    /// A name.
    Name(String),
    /// No value (only for [`ConfigKind::RealOrNone`]).
    None,
}

/// A field type of [`EnvConfig`]: how it reads from and writes to a [`ConfigValue`].
trait ConfigField: Sized {
    fn to_value(&self) -> ConfigValue;
    fn from_value(key: &'static str, kind: ConfigKind, value: ConfigValue) -> Result<Self, BipedError>;
}

fn wrong_type(key: &'static str, expected: &str, value: &ConfigValue) -> BipedError {
    BipedError::InvalidParameter { name: key, reason: format!("must be {expected}, got {value:?}") }
}

impl ConfigField for u32 {
    fn to_value(&self) -> ConfigValue {
        ConfigValue::Integer(u64::from(*self))
    }
    fn from_value(key: &'static str, _: ConfigKind, value: ConfigValue) -> Result<Self, BipedError> {
        match value {
            ConfigValue::Integer(v) => u32::try_from(v).map_err(|_| wrong_type(key, "an integer below 2**32", &value)),
            other => Err(wrong_type(key, "an integer", &other)),
        }
    }
}

impl ConfigField for f64 {
    fn to_value(&self) -> ConfigValue {
        ConfigValue::Real(*self)
    }
    fn from_value(key: &'static str, kind: ConfigKind, value: ConfigValue) -> Result<Self, BipedError> {
        match value {
            ConfigValue::Real(v) => Ok(v),
            ConfigValue::Integer(v) => Ok(v as f64),
            ConfigValue::None if kind == ConfigKind::RealOrNone => Ok(f64::INFINITY),
            other => Err(wrong_type(key, if kind == ConfigKind::RealOrNone { "a real number or None" } else { "a real number" }, &other)),
        }
    }
}

impl ConfigField for bool {
    fn to_value(&self) -> ConfigValue {
        ConfigValue::Flag(*self)
    }
    fn from_value(key: &'static str, _: ConfigKind, value: ConfigValue) -> Result<Self, BipedError> {
        match value {
            ConfigValue::Flag(v) => Ok(v),
            other => Err(wrong_type(key, "a bool", &other)),
        }
    }
}

impl ConfigField for ActionMode {
    fn to_value(&self) -> ConfigValue {
        ConfigValue::Name(self.as_str().to_string())
    }
    fn from_value(key: &'static str, _: ConfigKind, value: ConfigValue) -> Result<Self, BipedError> {
        match value {
            ConfigValue::Name(name) => ActionMode::parse(&name),
            other => Err(wrong_type(key, "a string", &other)),
        }
    }
}

/// Defines [`EnvConfig`] with its defaults, `KEYS`, `get` and `set` from one list of fields.
macro_rules! env_config {
    ($( $(#[doc = $doc:literal])* $name:ident : $ty:ty = $default:expr, $kind:ident; )*) => {
        /// Keyword parameters of the environment (validated by [`EnvConfig::validate`]).
        #[derive(Clone, Debug, PartialEq)]
        pub struct EnvConfig {
            $( $(#[doc = $doc])* pub $name: $ty, )*
        }

        impl Default for EnvConfig {
            fn default() -> Self {
                Self { $( $name: $default, )* }
            }
        }

        impl EnvConfig {
            /// Every key, in order, with the kind of value it takes.
            pub const KEYS: &'static [(&'static str, ConfigKind)] = &[ $( (stringify!($name), ConfigKind::$kind), )* ];

            /// The value of `key` (None for an unknown key).
            pub fn get(&self, key: &str) -> Option<ConfigValue> {
                match key {
                    $( stringify!($name) => Some(self.$name.to_value()), )*
                    _ => None,
                }
            }

            /// Sets `key` (not validated: call [`EnvConfig::validate`] when every key is set). An
            /// unknown key or a value of the wrong kind is an `InvalidParameter`.
            pub fn set(&mut self, key: &str, value: ConfigValue) -> Result<(), BipedError> {
                match key {
                    $( stringify!($name) => {
                        self.$name = <$ty as ConfigField>::from_value(stringify!($name), ConfigKind::$kind, value)?;
                        Ok(())
                    } )*
                    other => Err(BipedError::InvalidParameter {
                        name: "keyword",
                        reason: format!("unknown keyword `{other}`; valid ones are: {}", Self::key_names().join(", ")),
                    }),
                }
            }
        }
    };
}

env_config! {
    /// Episode length in completed gait steps before truncation [1] (default: 20).
    max_gait_steps: u32 = 20, Integer;
    /// Relative amplitude of the uniform noise on the initial joint velocities [1] (default: 0.01).
    reset_noise_scale: f64 = 0.01, Real;
    /// Channels of the action: `"thrust"` (the thrusters) or `"full"` (the thrusters and the two
    /// hip torques) (default: `"thrust"`).
    action_mode: ActionMode = ActionMode::Thrust, Name;
    /// Weight of the invariance penalty, applied at each window end [1/rad^2] (default: 100).
    invariance_weight: f64 = 100.0, Real;
    /// Weight of the friction penalty, every step [1] (default: 0.1).
    friction_weight: f64 = 0.1, Real;
    /// Friction and normal-force margin, as a fraction of the robot's weight, under which the
    /// friction penalty starts [1] (default: 0.1).
    friction_margin_threshold: f64 = 0.1, Real;
    /// Weight of the thrust-effort penalty, every step [1] (default: 0.05).
    thrust_weight: f64 = 0.05, Real;
    /// Bonus per completed gait step [1] (default: 1).
    step_bonus: f64 = 1.0, Real;
    /// Penalty charged once, in the step that terminates the episode (a fall, slip, lift-off,
    /// stall or numerical failure), so that ending an episode early never pays [1] (default: 10).
    termination_penalty: f64 = 10.0, Real;
    /// Weight of the speed-tracking penalty `((v - v_nominal) / v_nominal)^2`, charged at each
    /// completed gait step with `v` that step's mean hip speed [1] (default: 50).
    speed_weight: f64 = 50.0, Real;
    /// Actions are bounded corrections around the built-in reference (the default thrust law's
    /// thrust; in `"full"` mode also the window's virtual-constraint controller's hip torques)
    /// instead of absolute inputs (default: false).
    residual_actions: bool = false, Flag;
    /// Largest thrust correction of a residual action, `+1` of a thruster entry [N] (default: 20).
    residual_thrust_scale: f64 = 20.0, Real;
    /// Largest hip-torque correction of a residual action, `+1` of a torque entry [N m] (default: 1).
    residual_torque_scale: f64 = 1.0, Real;
    /// Standard deviation of the Gaussian sensor noise on the observed joint angles [rad]; the
    /// observed joint velocities get ten times it [rad/s] (the invariance error's 0.1 s time
    /// scale), and the derived entries (outputs, phase-velocity error, foot height) are computed
    /// from the noisy values (default: 0, exact observations).
    observation_noise_scale: f64 = 0.0, Real;
    /// Control intervals between a policy's action and its application, 0 or 1: with 1, each
    /// step applies the previous step's action, and the first step after a reset its own
    /// (default: 0).
    action_delay: u32 = 0, Integer;
    /// Static friction coefficient of the ground, the model's `friction` [1] (default: 0.3).
    friction: f64 = 0.3, Real;
    /// Largest thrust of each thruster, the model's `max_thrust` [N] (default: 60).
    max_thrust: f64 = 60.0, Real;
    /// Saturation of the hip torques in both phases, the actuator limit, the model's
    /// `torque_limit`, and `+1` of a torque action in `"full"` mode [N m] (default: 5).
    torque_limit: f64 = 5.0, Real;
    /// Hip-torque limit of the single-support controller and its ERG, the control's
    /// `single_support_torque_limit` [N m] (default: none, `+inf`: the actuator limit
    /// `torque_limit` alone). The paper's Fig. 9 presets (5.0, 0.85, 0.75) set this one; the DS
    /// window keeps `torque_limit`.
    single_support_torque_limit: f64 = f64::INFINITY, RealOrNone;
    /// Domain randomisation at each reset: every point mass scaled by `1 + r U(-1, 1)`, each drawn
    /// independently [1] (default: 0, off).
    randomize_masses: f64 = 0.0, Real;
    /// Leg length (with the leg's mass point) and torso length scaled by `1 + r U(-1, 1)` [1]
    /// (default: 0, off).
    randomize_lengths: f64 = 0.0, Real;
    /// Friction coefficient scaled by `1 + r U(-1, 1)` [1] (default: 0, off).
    randomize_friction: f64 = 0.0, Real;
    /// Thrust limit scaled by `1 + r U(-1, 1)` [1] (default: 0, off).
    randomize_thrust_limit: f64 = 0.0, Real;
    /// Probability of a push in each single support [1] (default: 0, off).
    push_probability: f64 = 0.0, Real;
    /// Largest horizontal impulse of a push on the hip; each push draws `U(-1, 1)` times it, at a
    /// phase drawn in [0.2, 0.8] [N s] (default: 0.01).
    push_impulse: f64 = 0.01, Real;
}

/// Largest reward weight: every reward term stays finite (a friction cost is at most 8 per step).
pub const MAX_REWARD_WEIGHT: f64 = 1e6;
/// Largest thrust limit [N], 17 times the default 60 N: beyond it the dynamics overflow.
pub const MAX_THRUST_LIMIT: f64 = 1e3;

impl EnvConfig {
    /// The names of [`EnvConfig::KEYS`].
    pub fn key_names() -> Vec<&'static str> {
        Self::KEYS.iter().map(|(k, _)| *k).collect()
    }

    /// `base` with this configuration's model keywords, the lengths scaled by `length`, the four
    /// point masses (torso, hip, each leg) by `masses`, friction and thrust limit by their factors;
    /// validated (non-finite or out-of-range parameters are an `InvalidParameter`).
    pub fn apply_model(
        &self,
        base: &Biped,
        length: f64,
        torso_length: f64,
        masses: [f64; 4],
        friction: f64,
        thrust: f64,
    ) -> Result<Biped, BipedError> {
        let mut model = base.model().clone();
        model.friction = self.friction * friction;
        model.torque_limit = self.torque_limit;
        for t in &mut model.thrusters {
            t.max_thrust = self.max_thrust * thrust;
        }
        let leg = BipedModel::default();
        model.leg_length = leg.leg_length * length;
        model.leg_com = leg.leg_com * length;
        model.torso_com = leg.torso_com * torso_length;
        model.torso_mass = leg.torso_mass * masses[0];
        model.hip_mass = leg.hip_mass * masses[1];
        model.leg_mass = leg.leg_mass * 0.5 * (masses[2] + masses[3]);
        let control = ControlParams { single_support_torque_limit: self.single_support_torque_limit, ..*base.control() };
        Biped::with_parts(model, base.gait().clone(), control, base.settings().clone(), *base.governor())
    }

    /// Whether any domain randomisation is on.
    pub fn randomizes(&self) -> bool {
        self.randomize_masses > 0.0 || self.randomize_lengths > 0.0 || self.randomize_friction > 0.0 || self.randomize_thrust_limit > 0.0
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), BipedError> {
        if self.max_gait_steps == 0 {
            return Err(BipedError::InvalidParameter { name: "max_gait_steps", reason: "must be >= 1".into() });
        }
        let non_negative = [
            ("reset_noise_scale", self.reset_noise_scale),
            ("invariance_weight", self.invariance_weight),
            ("friction_weight", self.friction_weight),
            ("thrust_weight", self.thrust_weight),
            ("step_bonus", self.step_bonus),
            ("termination_penalty", self.termination_penalty),
            ("speed_weight", self.speed_weight),
        ];
        for (name, v) in non_negative {
            if !v.is_finite() || !(0.0..=MAX_REWARD_WEIGHT).contains(&v) {
                return Err(BipedError::InvalidParameter { name, reason: format!("must be in [0, {MAX_REWARD_WEIGHT:e}], got {v}") });
            }
        }
        // Named here: the model's own check would name its internal field `thrusters`.
        if !(0.0..=MAX_THRUST_LIMIT).contains(&self.max_thrust) {
            return Err(BipedError::InvalidParameter {
                name: "max_thrust",
                reason: format!("must be in [0, {MAX_THRUST_LIMIT}] N, got {}", self.max_thrust),
            });
        }
        for (name, v) in [
            ("randomize_masses", self.randomize_masses),
            ("randomize_lengths", self.randomize_lengths),
            ("randomize_friction", self.randomize_friction),
            ("randomize_thrust_limit", self.randomize_thrust_limit),
        ] {
            if !v.is_finite() || !(0.0..0.5).contains(&v) {
                return Err(BipedError::InvalidParameter { name, reason: format!("must be in [0, 0.5), got {v}") });
            }
        }
        if !(0.0..=1.0).contains(&self.push_probability) {
            return Err(BipedError::InvalidParameter {
                name: "push_probability",
                reason: format!("must be in [0, 1], got {}", self.push_probability),
            });
        }
        if !self.push_impulse.is_finite() || self.push_impulse < 0.0 {
            return Err(BipedError::InvalidParameter {
                name: "push_impulse",
                reason: format!("must be finite and >= 0, got {}", self.push_impulse),
            });
        }
        if self.reset_noise_scale >= 1.0 {
            return Err(BipedError::InvalidParameter {
                name: "reset_noise_scale",
                reason: format!("must be < 1 (relative noise), got {}", self.reset_noise_scale),
            });
        }
        for (name, v) in [("residual_thrust_scale", self.residual_thrust_scale), ("residual_torque_scale", self.residual_torque_scale)] {
            if !v.is_finite() || v <= 0.0 {
                return Err(BipedError::InvalidParameter { name, reason: format!("must be finite and > 0, got {v}") });
            }
        }
        let noise = self.observation_noise_scale;
        if !noise.is_finite() || !(0.0..=0.1).contains(&noise) {
            return Err(BipedError::InvalidParameter {
                name: "observation_noise_scale",
                reason: format!("must be in [0, 0.1] rad, got {noise}"),
            });
        }
        if self.action_delay > 1 {
            return Err(BipedError::InvalidParameter {
                name: "action_delay",
                reason: format!("must be 0 or 1 control intervals, got {}", self.action_delay),
            });
        }
        let t = self.friction_margin_threshold;
        if !t.is_finite() || t <= 0.0 {
            return Err(BipedError::InvalidParameter {
                name: "friction_margin_threshold",
                reason: format!("must be finite and > 0, got {t}"),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every key reads back what was written, and the list of keys is the struct's.
    #[test]
    fn keys_read_back_what_was_written() {
        let mut c = EnvConfig::default();
        for (key, kind) in EnvConfig::KEYS {
            let value = c.get(key).unwrap();
            c.set(key, value.clone()).unwrap();
            assert_eq!(c.get(key).unwrap(), value, "{key}");
            let wrong = if *kind == ConfigKind::Flag { ConfigValue::Real(1.0) } else { ConfigValue::Flag(true) };
            assert!(c.set(key, wrong).is_err(), "{key} takes a {kind:?}");
        }
        assert_eq!(c, EnvConfig::default());
        c.set("single_support_torque_limit", ConfigValue::None).unwrap();
        assert_eq!(c.single_support_torque_limit, f64::INFINITY);
        assert!(c.set("friction", ConfigValue::None).is_err());
        assert!(c.set("no_such_key", ConfigValue::Real(1.0)).is_err());
        assert!(c.get("no_such_key").is_none());
        assert_eq!(EnvConfig::KEYS.len(), 25);
    }
}
