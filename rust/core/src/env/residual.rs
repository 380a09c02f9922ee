//! The residual-action option of the env (its `residual` keyword): [`ResidualConfig`], the
//! reference a residual action corrects in each phase, the size of a correction and the shield
//! around it, as one typed value whose every combination is valid. `None` in
//! [`crate::env::EnvConfig::residual`] is absolute actions. The references themselves are in
//! [`crate::env::reference`].
//!
//! By key (what the Python keyword goes through) the option is a map of `(key, value)` pairs, the
//! keys of [`RESIDUAL_KEYS`] (a missing key takes its default), the shield a nested map of
//! [`SHIELD_KEYS`] or none.

use crate::env::laws::{SingleSupportLaw, WindowLaw};
use crate::env::value::ConfigValue;
use crate::error::{require_positive, BipedError};
use crate::physics::friction::check_backoff;

/// The shield of residual actions (`residual.shield`): a correction is applied only where it keeps
/// the margins of the phase's reference, and the reference's input otherwise (the step info's
/// `shielded` flags the steps it overrode), so that the policy acts inside the baseline's
/// constraints (docs/MODEL.md §18). What it checks, by reference, all on the nominal model:
/// - the stance guard (`single_support = guard`): the guard's worst margin over its cases, at
///   least 0, or at least the guard's own input's where that is negative;
/// - the NMPC (`window = nmpc`): the NMPC's force margins at the interval's start and end, at
///   least 0;
/// - the default window law (`window = default`), which keeps no margins of its own: nothing,
///   unless `check_default_law`;
/// - the thrusters off in single support (`single_support = off`): nothing (a reference without
///   margins; the shield has no effect there).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct ShieldConfig {
    /// The shield's friction reserve ([`crate::physics::friction`]), the relative backoff `b` of
    /// the nominal model's friction coefficient the margins are checked on, in `[0, 1)` \[1\],
    /// combined with the reference's own reserve (the NMPC's, the guard's): a plant whose friction
    /// is up to a fraction `b` below the model's keeps the margins too (default: 0, the
    /// reference's own cone).
    pub friction_backoff: f64,
    /// Also check the default window law's corrections: a correction stands only where the worst
    /// of the NMPC's force margins of the interval (one interval, the NMPC's default parameters,
    /// on the cone of `friction_backoff` alone) stays at least 0, or at least the law's own
    /// input's where that is negative; in `"full"` mode the law's own input is its thrust with the
    /// built-in torques, so an overridden step applies neither correction (default: false, the
    /// default law's corrections stand unchecked). No effect with `window = nmpc`.
    pub check_default_law: bool,
}

/// Keys of a shield's map, the fields of [`ShieldConfig`].
pub const SHIELD_KEYS: [&str; 2] = ["friction_backoff", "check_default_law"];

/// Residual actions (`residual`): each action entry is a bounded correction around a reference
/// input instead of an absolute input; a zero action is the reference. The reference reads the
/// simulator's state (not the observation) through the nominal model (docs/MODEL.md §15).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResidualConfig {
    /// The reference in the DS window (default: [`WindowLaw::Default`], the default thrust law
    /// and the built-in torques).
    pub window: WindowLaw,
    /// The reference in single support (default: [`SingleSupportLaw::Off`], the thrusters off;
    /// [`SingleSupportLaw::guard`] is the NMPC baseline's stance guard on the nominal model). It acts
    /// only with `thrust_phases="gait"`: with `"window"` the thrusters are off in single support
    /// and no env step falls there, so it has no effect. By key, `"guard"` is the guard with its
    /// default parameters.
    pub single_support: SingleSupportLaw,
    /// Largest thrust correction, `+1` of a thruster entry \[N\], > 0 (default: 20).
    pub thrust_scale: f64,
    /// Largest hip-torque correction, `+1` of a torque entry in `"full"` mode [N m], > 0 (default:
    /// 1; no effect in `"thrust"` mode).
    pub torque_scale: f64,
    /// The shield around the corrections (default: none, every correction applies).
    pub shield: Option<ShieldConfig>,
}

impl Default for ResidualConfig {
    fn default() -> Self {
        Self { window: WindowLaw::Default, single_support: SingleSupportLaw::Off, thrust_scale: 20.0, torque_scale: 1.0, shield: None }
    }
}

/// Keys of the residual option's map, the fields of [`ResidualConfig`].
pub const RESIDUAL_KEYS: [&str; 5] = ["window", "single_support", "thrust_scale", "torque_scale", "shield"];

fn bad(name: &'static str, reason: String) -> BipedError {
    BipedError::InvalidParameter { name, reason }
}

fn real(name: &'static str, value: &ConfigValue) -> Result<f64, BipedError> {
    match value {
        ConfigValue::Real(x) => Ok(*x),
        ConfigValue::Integer(x) => Ok(*x as f64),
        other => Err(bad(name, format!("must be a real number, got {other:?}"))),
    }
}

fn name_of<'a>(name: &'static str, value: &'a ConfigValue) -> Result<&'a str, BipedError> {
    match value {
        ConfigValue::Name(s) => Ok(s),
        other => Err(bad(name, format!("must be a string, got {other:?}"))),
    }
}

fn unknown(name: &'static str, key: &str, valid: &[&str]) -> BipedError {
    bad(name, format!("unknown key `{key}`; valid: {}", valid.join(", ")))
}

impl ShieldConfig {
    /// The shield as `(key, value)` pairs ([`SHIELD_KEYS`]).
    pub fn entries(&self) -> Vec<(String, ConfigValue)> {
        vec![
            ("friction_backoff".into(), ConfigValue::Real(self.friction_backoff)),
            ("check_default_law".into(), ConfigValue::Flag(self.check_default_law)),
        ]
    }

    /// A shield from `(key, value)` pairs, a missing key at its default (not validated).
    pub fn from_entries(entries: Vec<(String, ConfigValue)>) -> Result<Self, BipedError> {
        let mut shield = Self::default();
        for (key, value) in entries {
            match key.as_str() {
                "friction_backoff" => shield.friction_backoff = real("residual.shield.friction_backoff", &value)?,
                "check_default_law" => match value {
                    ConfigValue::Flag(b) => shield.check_default_law = b,
                    other => return Err(bad("residual.shield.check_default_law", format!("must be a bool, got {other:?}"))),
                },
                other => return Err(unknown("residual.shield", other, &SHIELD_KEYS)),
            }
        }
        Ok(shield)
    }
}

impl ResidualConfig {
    /// The option as `(key, value)` pairs ([`RESIDUAL_KEYS`]).
    pub fn entries(&self) -> Vec<(String, ConfigValue)> {
        vec![
            ("window".into(), ConfigValue::Name(self.window.as_str().into())),
            ("single_support".into(), ConfigValue::Name(self.single_support.as_str().into())),
            ("thrust_scale".into(), ConfigValue::Real(self.thrust_scale)),
            ("torque_scale".into(), ConfigValue::Real(self.torque_scale)),
            ("shield".into(), self.shield.map_or(ConfigValue::None, |s| ConfigValue::Map(s.entries()))),
        ]
    }

    /// The option from `(key, value)` pairs, a missing key at its default (not validated: see
    /// [`ResidualConfig::validate`]).
    pub fn from_entries(entries: Vec<(String, ConfigValue)>) -> Result<Self, BipedError> {
        let mut r = Self::default();
        for (key, value) in entries {
            match key.as_str() {
                "window" => r.window = WindowLaw::parse(name_of("residual.window", &value)?)?,
                "single_support" => {
                    r.single_support = SingleSupportLaw::parse_for("residual.single_support", name_of("residual.single_support", &value)?)?
                }
                "thrust_scale" => r.thrust_scale = real("residual.thrust_scale", &value)?,
                "torque_scale" => r.torque_scale = real("residual.torque_scale", &value)?,
                "shield" => {
                    r.shield = match value {
                        ConfigValue::None => None,
                        ConfigValue::Map(entries) => Some(ShieldConfig::from_entries(entries)?),
                        other => return Err(bad("residual.shield", format!("must be None or a map of {SHIELD_KEYS:?}, got {other:?}"))),
                    }
                }
                other => return Err(unknown("residual", other, &RESIDUAL_KEYS)),
            }
        }
        Ok(r)
    }

    /// Checks each value's range (no value depends on another).
    pub fn validate(&self) -> Result<(), BipedError> {
        require_positive(&[("residual.thrust_scale", self.thrust_scale), ("residual.torque_scale", self.torque_scale)])?;
        if let SingleSupportLaw::Guard(params) = &self.single_support {
            params.validate()?;
        }
        if let Some(shield) = &self.shield {
            check_backoff("residual.shield.friction_backoff", shield.friction_backoff)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{Env, EnvConfig, ThrustPhases};
    use crate::model::params::ThrusterPreset;
    use crate::policies::action::ActionMode;

    /// Every shape the option takes: each window law, single-support law, shield (none, with and
    /// without a reserve and the default-law check).
    fn every_shape() -> Vec<ResidualConfig> {
        let shields = [
            None,
            Some(ShieldConfig::default()),
            Some(ShieldConfig { friction_backoff: 0.2, check_default_law: false }),
            Some(ShieldConfig { friction_backoff: 0.0, check_default_law: true }),
            Some(ShieldConfig { friction_backoff: 0.2, check_default_law: true }),
        ];
        let mut all = Vec::new();
        for window in WindowLaw::ALL {
            for single_support in [SingleSupportLaw::Off, SingleSupportLaw::guard()] {
                for shield in shields {
                    all.push(ResidualConfig { window, single_support, thrust_scale: 5.0, torque_scale: 0.5, shield });
                }
            }
        }
        all
    }

    /// Every combination the shape allows is a valid env in both thrust phases and action modes,
    /// and steps; by key it reads back what was written.
    #[test]
    fn every_combination_is_valid_and_reads_back() {
        for residual in every_shape() {
            let back = ResidualConfig::from_entries(residual.entries()).unwrap();
            assert_eq!(back, residual);
            let mut c = EnvConfig::default();
            c.set("residual", c.get("residual").unwrap()).unwrap();
            assert_eq!(c.residual, None);
            c.set("residual", ConfigValue::Map(residual.entries())).unwrap();
            assert_eq!(c.residual, Some(residual));
            assert_eq!(c.get("residual"), Some(ConfigValue::Map(residual.entries())));
            for thrust_phases in ThrustPhases::ALL {
                for action_mode in [ActionMode::Thrust, ActionMode::Full] {
                    let config = EnvConfig {
                        residual: Some(residual),
                        thrust_phases,
                        action_mode,
                        thrusters: crate::env::ThrusterSet::Preset(ThrusterPreset::Pair),
                        ..EnvConfig::default()
                    };
                    config.validate().unwrap();
                    let mut env = Env::new(config, 1).unwrap();
                    let mut o = vec![0.0f32; env.spec().obs_dim()];
                    env.reset(Some(1), &mut o).unwrap();
                    let action = vec![0.3; env.spec().act_dim()];
                    for _ in 0..12 {
                        env.step(&action, &mut o).unwrap();
                    }
                }
            }
        }
    }

    /// Missing keys take their defaults; unknown keys, wrong types and values out of range are
    /// refused, each naming its key.
    #[test]
    fn bad_entries_are_refused_by_name() {
        assert_eq!(ResidualConfig::from_entries(vec![]).unwrap(), ResidualConfig::default());
        let set = |key: &str, value: ConfigValue| ResidualConfig::from_entries(vec![(key.to_string(), value)]);
        let name_of_error = |r: Result<ResidualConfig, BipedError>| match r.and_then(|r| r.validate().map(|()| r)) {
            Err(BipedError::InvalidParameter { name, .. }) => name,
            other => panic!("expected an error, got {other:?}"),
        };
        assert_eq!(name_of_error(set("windows", ConfigValue::Name("nmpc".into()))), "residual");
        assert_eq!(name_of_error(set("window", ConfigValue::Name("mpc".into()))), "residual.window");
        assert_eq!(name_of_error(set("window", ConfigValue::Real(1.0))), "residual.window");
        assert_eq!(name_of_error(set("single_support", ConfigValue::Name("on".into()))), "residual.single_support");
        assert_eq!(name_of_error(set("thrust_scale", ConfigValue::Real(0.0))), "residual.thrust_scale");
        assert_eq!(name_of_error(set("torque_scale", ConfigValue::Real(f64::NAN))), "residual.torque_scale");
        assert_eq!(name_of_error(set("shield", ConfigValue::Flag(true))), "residual.shield");
        let shield = |key: &str, value: ConfigValue| set("shield", ConfigValue::Map(vec![(key.to_string(), value)]));
        assert_eq!(name_of_error(shield("friction_backoff", ConfigValue::Real(1.0))), "residual.shield.friction_backoff");
        assert_eq!(name_of_error(shield("check_default_law", ConfigValue::Real(1.0))), "residual.shield.check_default_law");
        assert_eq!(name_of_error(shield("backoff", ConfigValue::Real(0.1))), "residual.shield");
        assert_eq!(set("thrust_scale", ConfigValue::Integer(5)).unwrap().thrust_scale, 5.0);
        let mut c = EnvConfig::default();
        assert!(c.set("residual", ConfigValue::Flag(true)).is_err());
        assert!(c.set("residual", ConfigValue::Name("default".into())).is_err());
    }
}
