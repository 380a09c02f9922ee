//! The env's keyword parameters, defined once: the [`EnvConfig`] struct, its defaults, the list of
//! keys and their kinds, reading and writing by key (what the Python keywords go through), and the
//! validation. The binding and the Python package read the keys from here (`EnvConfig::KEYS`, the
//! spec's `config`), they do not list them.

use crate::control::hzd::ControlParams;
use crate::env::residual::ResidualConfig;
#[cfg(doc)]
use crate::env::residual::RESIDUAL_KEYS;
pub use crate::env::value::{ConfigKind, ConfigValue};
use crate::error::{parse_named, require_positive, BipedError};
use crate::model::params::{Thruster, ThrusterPreset};
use crate::model::BipedModel;
use crate::physics::friction::check_backoff;
use crate::policies::action::ActionMode;
use crate::sim::system::Biped;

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

/// [`ConfigField`] for named choices: read and written by their `as_str` / `parse` names.
macro_rules! named_config_field {
    ($($ty:ty),*) => {$(
        impl ConfigField for $ty {
            fn to_value(&self) -> ConfigValue {
                ConfigValue::Name(self.as_str().to_string())
            }
            fn from_value(key: &'static str, _: ConfigKind, value: ConfigValue) -> Result<Self, BipedError> {
                match value {
                    ConfigValue::Name(name) => <$ty>::parse(&name),
                    other => Err(wrong_type(key, "a string", &other)),
                }
            }
        }
    )*};
}

named_config_field!(ActionMode, ThrustPhases);

/// When the thrusters act (the env's `thrust_phases` keyword).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ThrustPhases {
    /// In the DS window only, as in the paper: one env step is one window interval, and the step
    /// that ends the window also runs single support up to the next impact.
    #[default]
    Window,
    /// In the window and in single support: one env step is one control interval everywhere, the
    /// policy's thrust acts in single support too (its hip-torque entries there are ignored: the
    /// single-support controller sets the torques, accounting for the thrust).
    Gait,
}

impl ThrustPhases {
    /// Every value.
    pub const ALL: [ThrustPhases; 2] = [Self::Window, Self::Gait];

    /// Name accepted by [`ThrustPhases::parse`].
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Window => "window",
            Self::Gait => "gait",
        }
    }

    /// Parses `"window"` or `"gait"`.
    pub fn parse(name: &str) -> Result<Self, BipedError> {
        parse_named(Self::ALL, Self::as_str, "thrust_phases", "thrust phases", "", name)
    }
}

/// The thrusters of the env (its `thrusters` keyword).
#[derive(Clone, Debug, PartialEq)]
pub enum ThrusterSet {
    /// A named set, each thruster with the limit `max_thrust`.
    Preset(ThrusterPreset),
    /// Thrusters given one by one, each with its own range or, where it gives none, the env's
    /// `max_thrust`.
    Custom(Vec<ListedThruster>),
}

/// A thruster of a [`ThrusterSet::Custom`] list: its fields, and the largest thrust it gives of
/// its own \[N\] (`None`: the env's `max_thrust`, so that the keyword acts on every thruster that
/// does not set one).
#[derive(Clone, Debug, PartialEq)]
pub struct ListedThruster {
    /// The thruster; its `max_thrust` is used only where `max_thrust` below is given.
    pub thruster: Thruster,
    /// Its own largest thrust \[N\], in `[0, MAX_THRUST_LIMIT]` (default: none).
    pub max_thrust: Option<f64>,
}

impl ListedThruster {
    /// The thruster with its range resolved: its own, or `env_max_thrust` \[N\].
    pub fn resolved(&self, env_max_thrust: f64) -> Thruster {
        Thruster { max_thrust: self.max_thrust.unwrap_or(env_max_thrust), ..self.thruster.clone() }
    }
}

impl From<Thruster> for ListedThruster {
    /// A thruster with its own range.
    fn from(thruster: Thruster) -> Self {
        let max_thrust = Some(thruster.max_thrust);
        Self { thruster, max_thrust }
    }
}

impl Default for ThrusterSet {
    fn default() -> Self {
        Self::Preset(ThrusterPreset::Paper)
    }
}

/// Most thrusters an env takes.
pub const MAX_THRUSTERS: usize = 8;

/// Keys of one thruster of a [`ThrusterSet::Custom`] list, the fields of [`Thruster`]; a missing
/// key takes [`Thruster::default`]'s value, a missing `max_thrust` the env's `max_thrust`.
pub const THRUSTER_KEYS: [&str; 7] =
    ["mount_axial", "mount_normal", "direction", "max_thrust", "bidirectional", "disk_area", "figure_of_merit"];

fn thruster_entries(listed: &ListedThruster) -> Vec<(String, ConfigValue)> {
    let t = &listed.thruster;
    let reals = [t.mount_axial, t.mount_normal, t.direction];
    let mut v: Vec<(String, ConfigValue)> =
        THRUSTER_KEYS[..3].iter().zip(reals).map(|(k, x)| (k.to_string(), ConfigValue::Real(x))).collect();
    if let Some(max_thrust) = listed.max_thrust {
        v.push(("max_thrust".into(), ConfigValue::Real(max_thrust)));
    }
    v.push(("bidirectional".into(), ConfigValue::Flag(t.bidirectional)));
    v.push(("disk_area".into(), ConfigValue::Real(t.disk_area)));
    v.push(("figure_of_merit".into(), ConfigValue::Real(t.figure_of_merit)));
    v
}

fn thruster_from_entries(index: usize, entries: Vec<(String, ConfigValue)>) -> Result<ListedThruster, BipedError> {
    let mut t = Thruster::default();
    let mut own_max_thrust = None;
    let bad = |reason: String| BipedError::InvalidParameter { name: "thrusters", reason: format!("thruster {index}: {reason}") };
    for (key, value) in entries {
        let real = |v: &ConfigValue| match v {
            ConfigValue::Real(x) => Ok(*x),
            ConfigValue::Integer(x) => Ok(*x as f64),
            other => Err(bad(format!("`{key}` must be a real number, got {other:?}"))),
        };
        match key.as_str() {
            "mount_axial" => t.mount_axial = real(&value)?,
            "mount_normal" => t.mount_normal = real(&value)?,
            "direction" => t.direction = real(&value)?,
            "max_thrust" => own_max_thrust = Some(real(&value)?),
            "disk_area" => t.disk_area = real(&value)?,
            "figure_of_merit" => t.figure_of_merit = real(&value)?,
            "bidirectional" => match value {
                ConfigValue::Flag(b) => t.bidirectional = b,
                other => return Err(bad(format!("`bidirectional` must be a bool, got {other:?}"))),
            },
            other => return Err(bad(format!("unknown key `{other}`; valid: {}", THRUSTER_KEYS.join(", ")))),
        }
    }
    let lengths_ok = t.mount_axial.abs() <= 10.0 && t.mount_normal.abs() <= 10.0;
    if !lengths_ok || !own_max_thrust.is_none_or(|f| (0.0..=MAX_THRUST_LIMIT).contains(&f)) {
        return Err(bad(format!(
            "mounts must be within 10 m of the hip and max_thrust in [0, {MAX_THRUST_LIMIT}] N, got {t:?} with max_thrust {own_max_thrust:?}"
        )));
    }
    if let Some(f) = own_max_thrust {
        t.max_thrust = f;
    }
    Ok(ListedThruster { thruster: t, max_thrust: own_max_thrust })
}

impl ConfigField for ThrusterSet {
    fn to_value(&self) -> ConfigValue {
        match self {
            Self::Preset(p) => ConfigValue::Name(p.as_str().to_string()),
            Self::Custom(list) => ConfigValue::Thrusters(list.iter().map(thruster_entries).collect()),
        }
    }
    fn from_value(key: &'static str, _: ConfigKind, value: ConfigValue) -> Result<Self, BipedError> {
        match value {
            ConfigValue::Name(name) => Ok(Self::Preset(ThrusterPreset::parse(&name)?)),
            ConfigValue::Thrusters(list) => {
                if list.is_empty() || list.len() > MAX_THRUSTERS {
                    return Err(BipedError::InvalidParameter {
                        name: key,
                        reason: format!("between 1 and {MAX_THRUSTERS} thrusters, got {}", list.len()),
                    });
                }
                Ok(Self::Custom(list.into_iter().enumerate().map(|(i, e)| thruster_from_entries(i, e)).collect::<Result<_, _>>()?))
            }
            other => Err(wrong_type(key, "a preset name or a list of thrusters", &other)),
        }
    }
}

impl ConfigField for Option<ResidualConfig> {
    fn to_value(&self) -> ConfigValue {
        self.map_or(ConfigValue::None, |r| ConfigValue::Map(r.entries()))
    }
    fn from_value(key: &'static str, _: ConfigKind, value: ConfigValue) -> Result<Self, BipedError> {
        match value {
            ConfigValue::None => Ok(None),
            ConfigValue::Map(entries) => Ok(Some(ResidualConfig::from_entries(entries)?)),
            other => Err(wrong_type(key, "None or a map of residual keys", &other)),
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
    /// Episode length in completed gait steps before truncation \[1\] (default: 20).
    max_gait_steps: u32 = 20, Integer;
    /// Relative amplitude of the uniform noise on the initial joint velocities \[1\] (default: 0.01).
    reset_noise_scale: f64 = 0.01, Real;
    /// Channels of the action: `"thrust"` (the thrusters) or `"full"` (the thrusters and the two
    /// hip torques) (default: `"thrust"`).
    action_mode: ActionMode = ActionMode::Thrust, Name;
    /// Weight of the invariance penalty, applied at each window end [1/rad^2] (default: 100).
    invariance_weight: f64 = 100.0, Real;
    /// Weight of the friction penalty, every step \[1\] (default: 0.1).
    friction_weight: f64 = 0.1, Real;
    /// Friction and normal-force margin, as a fraction of the robot's weight, under which the
    /// friction penalty starts \[1\] (default: 0.1).
    friction_margin_threshold: f64 = 0.1, Real;
    /// The friction penalty's friction reserve ([`crate::physics::friction`]), the relative backoff
    /// `b` of a friction cone the penalty also measures, `(1 - b) mu` with `mu` the nominal
    /// model's, in `[0, 1)` \[1\]: the penalty's friction margin is the smaller
    /// of the plant's over the step and `(1 - b) mu N - |T|` of the feet in contact at the step's
    /// end, so that a policy that cannot see the ground's friction is charged for the friction a
    /// ground `b` below the model's lacks, on every plant (docs/MODEL.md §15) (default: 0, off).
    friction_reward_backoff: f64 = 0.0, Real;
    /// Weight of the thrust-effort penalty, every step \[1\] (default: 0.05).
    thrust_weight: f64 = 0.05, Real;
    /// Bonus per completed gait step \[1\] (default: 1).
    step_bonus: f64 = 1.0, Real;
    /// Penalty charged once, in the step that terminates the episode (a fall, slip, lift-off,
    /// stall or numerical failure), so that ending an episode early never pays \[1\] (default: 10).
    termination_penalty: f64 = 10.0, Real;
    /// Weight of the speed-tracking penalty `((v - v_nominal) / v_nominal)^2`, charged at each
    /// completed gait step with `v` that step's mean hip speed \[1\] (default: 50).
    speed_weight: f64 = 50.0, Real;
    /// Residual actions: `None` (the default), absolute actions; or a [`ResidualConfig`], each
    /// action entry a bounded correction around a reference input (in the window the default
    /// thrust law and the built-in torques, or the NMPC baseline; in single support the thrusters
    /// off or the stance guard), with an optional shield that keeps the reference's margins
    /// (docs/MODEL.md §15, §18). Every value of the option is valid with every other keyword.
    residual: Option<ResidualConfig> = None, Options;
    /// Standard deviation of the Gaussian sensor noise on the observed joint angles \[rad\]; the
    /// observed joint velocities get ten times it [rad/s] (the invariance error's 0.1 s time
    /// scale), and the derived entries (outputs, phase-velocity error, foot height) are computed
    /// from the noisy values (default: 0, exact observations).
    observation_noise_scale: f64 = 0.0, Real;
    /// Control intervals between a policy's action and its application, 0 or 1: with 1, each
    /// step applies the previous step's action as it was commanded (from single support without
    /// its ignored hip-torque entries, held as 0), and the first step after a reset its own
    /// (default: 0).
    action_delay: u32 = 0, Integer;
    /// Static friction coefficient of the ground, the model's `friction` \[1\] (default: 0.3).
    friction: f64 = 0.3, Real;
    /// Largest thrust of each thruster of a preset, and of each thruster of a custom list that
    /// gives none of its own, the model's `max_thrust` \[N\] (default: 60).
    max_thrust: f64 = 60.0, Real;
    /// The thrusters on the torso: a preset, `"paper"` (one one-way thruster along the torso
    /// towards the hip), `"pair"` (two one-way thrusters at the torso mass, 30 degrees either side
    /// of the paper's direction) or `"trio"` (the paper's and the pair's), or a list of thrusters, each given by the keys of
    /// [`THRUSTER_KEYS`] (mount point on the torso \[m\], direction in the torso frame \[rad\], range
    /// \[N\], one-way or two-way) (default: `"paper"`). The action and the observation have one
    /// thrust entry per thruster.
    thrusters: ThrusterSet = ThrusterSet::default(), Thrusters;
    /// When the thrusters act: `"window"`, in the 20 ms DS window only, one env step per window
    /// interval with single support run inside the window's last step (the paper); or `"gait"`,
    /// in single support too, one env step per 2 ms control interval everywhere (default: `"window"`).
    thrust_phases: ThrustPhases = ThrustPhases::Window, Name;
    /// Saturation of the hip torques in both phases, the actuator limit, the model's
    /// `torque_limit`, and `+1` of a torque action in `"full"` mode [N m] (default: 5).
    torque_limit: f64 = 5.0, Real;
    /// Hip-torque limit of the single-support controller and its ERG, the control's
    /// `single_support_torque_limit` [N m] (default: none, `+inf`: the actuator limit
    /// `torque_limit` alone). The paper's Fig. 9 presets (5.0, 0.85, 0.75) set this one; the DS
    /// window keeps `torque_limit`.
    single_support_torque_limit: f64 = f64::INFINITY, RealOrNone;
    /// Domain randomisation at each reset: every point mass scaled by `1 + r U(-1, 1)`, each drawn
    /// independently \[1\] (default: 0, off).
    randomize_masses: f64 = 0.0, Real;
    /// Leg length (with the leg's mass point) and torso length scaled by `1 + r U(-1, 1)` \[1\]
    /// (default: 0, off).
    randomize_lengths: f64 = 0.0, Real;
    /// Friction coefficient scaled by `1 + r U(-1, 1)` \[1\] (default: 0, off).
    randomize_friction: f64 = 0.0, Real;
    /// Thrust limit scaled by `1 + r U(-1, 1)` \[1\] (default: 0, off).
    randomize_thrust_limit: f64 = 0.0, Real;
    /// Probability of a push in each single support \[1\] (default: 0, off).
    push_probability: f64 = 0.0, Real;
    /// Largest horizontal impulse of a push on the hip; each push draws `U(-1, 1)` times it, at a
    /// phase drawn in [0.2, 0.8] [N s], in [0, `MAX_PUSH_IMPULSE`] (default: 0.01).
    push_impulse: f64 = 0.01, Real;
}

/// Largest reward weight: every reward term stays finite (a friction cost is at most 8 per step).
pub const MAX_REWARD_WEIGHT: f64 = 1e6;
/// Largest thrust limit \[N\], 17 times the default 60 N: beyond it the dynamics overflow.
pub const MAX_THRUST_LIMIT: f64 = 1e3;
/// Largest `push_impulse` [N s]: it changes the hip's speed by more than ten times the gait's.
/// Far beyond it the integration overflows (a fuzzed 4e8 N s left the hip work NaN at a fall).
pub const MAX_PUSH_IMPULSE: f64 = 10.0;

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
        model.thrusters = match &self.thrusters {
            ThrusterSet::Preset(preset) => preset.thrusters(self.max_thrust * thrust),
            ThrusterSet::Custom(list) => list
                .iter()
                .map(|listed| {
                    let t = listed.resolved(self.max_thrust);
                    Thruster { max_thrust: t.max_thrust * thrust, ..t }
                })
                .collect(),
        };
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
        if !(0.0..=MAX_PUSH_IMPULSE).contains(&self.push_impulse) {
            return Err(BipedError::InvalidParameter {
                name: "push_impulse",
                reason: format!("must be in [0, {MAX_PUSH_IMPULSE}] N s, got {}", self.push_impulse),
            });
        }
        if self.reset_noise_scale >= 1.0 {
            return Err(BipedError::InvalidParameter {
                name: "reset_noise_scale",
                reason: format!("must be < 1 (relative noise), got {}", self.reset_noise_scale),
            });
        }
        check_backoff("friction_reward_backoff", self.friction_reward_backoff)?;
        if let Some(residual) = &self.residual {
            residual.validate()?;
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
        require_positive(&[("friction_margin_threshold", self.friction_margin_threshold)])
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
            assert!(c.validate().is_ok(), "{key}");
            assert!(c.set(key, wrong).is_err(), "{key} takes a {kind:?}");
        }
        assert_eq!(c, EnvConfig::default());
        c.set("single_support_torque_limit", ConfigValue::None).unwrap();
        assert_eq!(c.single_support_torque_limit, f64::INFINITY);
        assert!(c.set("friction", ConfigValue::None).is_err());
        assert!(c.set("no_such_key", ConfigValue::Real(1.0)).is_err());
        assert!(c.get("no_such_key").is_none());
        assert_eq!(EnvConfig::KEYS.len(), 26);
    }

    /// A list of thrusters reads back as written; presets and bad lists are checked.
    #[test]
    fn thruster_lists_and_presets() {
        let mut c = EnvConfig::default();
        let pair = ThrusterPreset::Pair.thrusters(40.0);
        let listed: Vec<ListedThruster> = pair.iter().cloned().map(ListedThruster::from).collect();
        c.set("thrusters", ThrusterSet::Custom(listed.clone()).to_value()).unwrap();
        assert_eq!(c.thrusters, ThrusterSet::Custom(listed));
        let sys = c.apply_model(&Biped::default(), 1.0, 1.0, [1.0; 4], 1.0, 1.0).unwrap();
        assert_eq!(sys.model().thrusters, pair);
        // A listed thruster's own range stands whatever `max_thrust`; one without takes it.
        c.max_thrust = 30.0;
        c.validate().unwrap();
        assert_eq!(c.apply_model(&Biped::default(), 1.0, 1.0, [1.0; 4], 1.0, 1.0).unwrap().model().thrusters, pair);
        let mut own_and_env = ThrusterSet::Custom(pair.iter().cloned().map(ListedThruster::from).collect()).to_value();
        if let ConfigValue::Thrusters(list) = &mut own_and_env {
            list[1].retain(|(key, _)| key != "max_thrust");
        }
        c.set("thrusters", own_and_env.clone()).unwrap();
        assert_eq!(c.get("thrusters").unwrap(), own_and_env, "a list without a range reads back without one");
        let limits: Vec<f64> = c
            .apply_model(&Biped::default(), 1.0, 1.0, [1.0; 4], 1.0, 1.0)
            .unwrap()
            .model()
            .thrusters
            .iter()
            .map(|t| t.max_thrust)
            .collect();
        assert_eq!(limits, vec![40.0, 30.0]);
        c.set("thrusters", ConfigValue::Name("pair".into())).unwrap();
        c.validate().unwrap();
        let sys = c.apply_model(&Biped::default(), 1.0, 1.0, [1.0; 4], 1.0, 1.0).unwrap();
        assert_eq!(sys.model().thrusters, ThrusterPreset::Pair.thrusters(30.0));
        assert!(c.set("thrusters", ConfigValue::Name("quartet".into())).is_err());
        c.set("thrusters", ConfigValue::Name("trio".into())).unwrap();
        assert_eq!(c.apply_model(&Biped::default(), 1.0, 1.0, [1.0; 4], 1.0, 1.0).unwrap().model().thrusters.len(), 3);
        assert!(c.set("thrusters", ConfigValue::Thrusters(vec![])).is_err());
        let unknown = vec![vec![("thrust".to_string(), ConfigValue::Real(1.0))]];
        assert!(c.set("thrusters", ConfigValue::Thrusters(unknown)).is_err());
        let negative = vec![vec![("max_thrust".to_string(), ConfigValue::Real(-1.0))]];
        assert!(c.set("thrusters", ConfigValue::Thrusters(negative)).is_err());
        assert!(c.set("thrust_phases", ConfigValue::Name("always".into())).is_err());
        c.set("thrust_phases", ConfigValue::Name("gait".into())).unwrap();
        assert_eq!(c.thrust_phases, ThrustPhases::Gait);
    }
}
