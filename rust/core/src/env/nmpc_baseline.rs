//! The NMPC baseline bound to an env: its options ([`NmpcOptions`], one typed value shared by the
//! core, the binding and the Python `NmpcPolicy`), its decisions ([`Env::nmpc_decision`]) and its
//! history-independent labels ([`Env::nmpc_label`]).

use std::borrow::Cow;

use crate::env::laws::SingleSupportLaw;
use crate::env::reference::single_support_thrust;
use crate::env::value::ConfigValue;
use crate::env::{needs_reset_error, nominal_view, Env};
use crate::error::BipedError;
use crate::model::{BipedState, Phase};
use crate::physics::friction::check_backoff;
use crate::policies::action::normalise_thrust;
use crate::policies::nmpc::{LabelConvergence, Nmpc, NmpcDecision, NmpcLabel, NmpcParams, NmpcVariant};
use crate::policies::stance_guard::StanceGuardParams;
use crate::sim::system::Biped;

/// Which system the NMPC baseline plans on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum NmpcModel {
    /// The env's nominal model, whatever the episode's plant (a controller on a real robot).
    #[default]
    Nominal,
    /// The episode's plant, domain randomisation included (an oracle).
    True,
}

impl NmpcModel {
    /// Parses `"nominal"` or `"true"`.
    pub fn parse(name: &str) -> Result<Self, BipedError> {
        match name {
            "nominal" => Ok(Self::Nominal),
            "true" => Ok(Self::True),
            other => Err(BipedError::InvalidParameter {
                name: "model",
                reason: format!("unknown NMPC model {other:?}; valid: \"nominal\", \"true\""),
            }),
        }
    }

    /// Name accepted by [`NmpcModel::parse`].
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Nominal => "nominal",
            Self::True => "true",
        }
    }
}

/// The options of the NMPC baseline bound to an env (the Python `NmpcOptions`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NmpcOptions {
    /// What the NMPC's cost sees (by key `horizon`): [`NmpcVariant::WindowOnly`] (`"window"`, the
    /// default) with the system's parameters ([`NmpcParams::for_system`]), or
    /// [`NmpcVariant::AcrossImpact`] (`"impact"`) with [`NmpcParams::across_impact`] (keeping the
    /// system's speed adaptation).
    pub variant: NmpcVariant,
    /// The system it plans on (by key `model`): the nominal one (`"nominal"`, the default) or the
    /// episode's plant (`"true"`); they differ under domain randomisation only.
    pub model: NmpcModel,
    /// Its thrust in single support (`thrust_phases="gait"`), on the model it plans on (default:
    /// the stance guard with its default parameters). The guard's friction reserve is the window
    /// NMPC's too: it plans on the reserve combined with its own.
    pub single_support: SingleSupportLaw,
}

impl Default for NmpcOptions {
    fn default() -> Self {
        Self { variant: NmpcVariant::WindowOnly, model: NmpcModel::Nominal, single_support: SingleSupportLaw::guard() }
    }
}

/// Keys of the NMPC options by key ([`NmpcOptions::from_entries`]).
pub const NMPC_OPTION_KEYS: [&str; 5] = ["horizon", "model", "single_support", "design_push", "friction_backoff"];

impl NmpcOptions {
    /// The options from `(key, value)` pairs of [`NMPC_OPTION_KEYS`] (the Python `NmpcOptions`),
    /// a missing or none key at its default: `horizon` `"window"` or `"impact"`, `model`
    /// `"nominal"` or `"true"`, `single_support` `"guard"` or `"off"`, and the guard's
    /// `design_push` [N s] and `friction_backoff` (its friction reserve) \[1\], which are the guard's
    /// own and refused with `"off"`. Validated.
    pub fn from_entries(entries: Vec<(String, ConfigValue)>) -> Result<Self, BipedError> {
        let mut options = Self::default();
        let mut guard = (None, None);
        let mut law = "guard".to_string();
        for (key, value) in entries {
            let key_name = NMPC_OPTION_KEYS.into_iter().find(|k| *k == key).ok_or_else(|| BipedError::InvalidParameter {
                name: "options",
                reason: format!("unknown NMPC option `{key}`; valid: {}", NMPC_OPTION_KEYS.join(", ")),
            })?;
            let name = |value: ConfigValue| match value {
                ConfigValue::Name(s) => Ok(s),
                other => Err(BipedError::InvalidParameter { name: key_name, reason: format!("must be a string, got {other:?}") }),
            };
            let real = |value: ConfigValue| match value {
                ConfigValue::Real(x) => Ok(x),
                ConfigValue::Integer(x) => Ok(x as f64),
                other => Err(BipedError::InvalidParameter { name: key_name, reason: format!("must be a real number, got {other:?}") }),
            };
            if value == ConfigValue::None {
                continue;
            }
            match key_name {
                "horizon" => {
                    let horizon = name(value)?;
                    options.variant = NmpcVariant::parse(&horizon).map_err(|_| BipedError::InvalidParameter {
                        name: "horizon",
                        reason: format!("unknown NMPC horizon {horizon:?}; valid: \"window\", \"impact\""),
                    })?
                }
                "model" => options.model = NmpcModel::parse(&name(value)?)?,
                "single_support" => law = name(value)?,
                "design_push" => guard.0 = Some(real(value)?),
                _ => guard.1 = Some(real(value)?),
            }
        }
        options.single_support = match (SingleSupportLaw::parse_for("single_support", &law)?, guard) {
            (SingleSupportLaw::Guard(params), (design_push, friction_backoff)) => {
                let params = StanceGuardParams {
                    design_push: design_push.unwrap_or(params.design_push),
                    friction_backoff: friction_backoff.unwrap_or(params.friction_backoff),
                    ..params
                };
                check_backoff("friction_backoff", params.friction_backoff)?;
                params.validate()?;
                SingleSupportLaw::Guard(params)
            }
            (SingleSupportLaw::Off, (None, None)) => SingleSupportLaw::Off,
            (SingleSupportLaw::Off, (given, _)) => {
                return Err(BipedError::InvalidParameter {
                    name: if given.is_some() { "design_push" } else { "friction_backoff" },
                    reason: "is the stance guard's: it needs single_support=\"guard\"".into(),
                })
            }
        };
        Ok(options)
    }

    /// The options as `(key, value)` pairs of [`NMPC_OPTION_KEYS`] (the guard's parameters as
    /// none with `"off"`).
    pub fn entries(&self) -> Vec<(String, ConfigValue)> {
        let (design_push, friction_backoff) = match &self.single_support {
            SingleSupportLaw::Guard(p) => (ConfigValue::Real(p.design_push), ConfigValue::Real(p.friction_backoff)),
            SingleSupportLaw::Off => (ConfigValue::None, ConfigValue::None),
        };
        vec![
            ("horizon".into(), ConfigValue::Name(self.variant.as_str().into())),
            ("model".into(), ConfigValue::Name(self.model.as_str().into())),
            ("single_support".into(), ConfigValue::Name(self.single_support.as_str().into())),
            ("design_push".into(), design_push),
            ("friction_backoff".into(), friction_backoff),
        ]
    }
}

/// What an NMPC decision was asked with, and the decision.
#[derive(Clone, Debug)]
pub(super) struct NmpcMemo {
    request: NmpcOptions,
    decision: NmpcDecision,
}

impl Env {
    /// The NMPC baseline's decision for the current state with `options` (its plan persists over
    /// the episode and advances once per env step: asking again before the env steps, with the
    /// same options, returns the same decision). Asking with another variant or friction reserve
    /// than the bound NMPC's builds it anew (its plan starts over). In single support
    /// (`thrust_phases="gait"`) the options' single-support law decides (`reference::single_support_thrust`,
    /// on the same model the NMPC plans on).
    pub fn nmpc_decision(&mut self, options: &NmpcOptions) -> Result<NmpcDecision, BipedError> {
        self.check_nmpc_request(options)?;
        if let Some(memo) = self.nmpc_memo.as_ref().filter(|m| m.request == *options) {
            return Ok(memo.decision.clone());
        }
        let decision = self.nmpc_decision_at_step(options)?;
        self.nmpc_memo = Some(NmpcMemo { request: *options, decision: decision.clone() });
        Ok(decision)
    }

    /// The system `model` names: the nominal one or the episode's plant.
    fn planned(&self, model: NmpcModel) -> &Biped {
        match model {
            NmpcModel::Nominal => &self.spec.sys,
            NmpcModel::True => &self.sys,
        }
    }

    /// The current state as the NMPC planning on `model` sees it.
    fn seen_by(&self, model: NmpcModel) -> Cow<'_, BipedState> {
        match model {
            NmpcModel::Nominal => nominal_view(&self.spec, &self.state),
            NmpcModel::True => Cow::Borrowed(&self.state),
        }
    }

    /// The NMPC parameters [`Env::nmpc_decision`] plans with, on the system its model names.
    fn nmpc_params(&self, options: &NmpcOptions) -> NmpcParams {
        let mode = self.spec.config.action_mode;
        let system = NmpcParams::for_system(self.planned(options.model), mode);
        let mut params = match options.variant {
            NmpcVariant::WindowOnly => system,
            NmpcVariant::AcrossImpact => {
                NmpcParams { speed_adaptation_gain: system.speed_adaptation_gain, ..NmpcParams::across_impact(mode) }
            }
        };
        params.friction_backoff = options.single_support.window_friction_backoff(params.friction_backoff);
        params
    }

    /// The checks shared by the NMPC's decision and its label.
    fn check_nmpc_request(&self, options: &NmpcOptions) -> Result<(), BipedError> {
        if let SingleSupportLaw::Guard(params) = &options.single_support {
            params.validate()?;
        }
        if self.done {
            return Err(needs_reset_error());
        }
        if self.spec.config.residual.is_some() {
            return Err(BipedError::InvalidParameter {
                name: "residual",
                reason: "the NMPC decides absolute inputs: bind it to an env with residual=None".into(),
            });
        }
        Ok(())
    }

    /// The single-support decision of the NMPC baseline (`thrust_phases="gait"`), a function of
    /// the state: the single-support law's thrust.
    fn nmpc_single_support_decision(&self, planned: &Biped, seen: &BipedState, law: &SingleSupportLaw) -> Result<NmpcDecision, BipedError> {
        // The torque entries are the single-support controller's anyway.
        let started = std::time::Instant::now();
        let (thrust, status) = single_support_thrust(planned, seen, law)?;
        let mut action: Vec<f64> = thrust.iter().enumerate().map(|(i, &f)| normalise_thrust(self.sys.model(), i, f)).collect();
        action.resize(self.spec.act_dim(), 0.0);
        let mut decision = NmpcDecision::idle(action, &status);
        decision.solve_time = started.elapsed().as_secs_f64();
        Ok(decision)
    }

    /// A new decision of the running NMPC for the current env step (one real-time iteration).
    fn nmpc_decision_at_step(&mut self, options: &NmpcOptions) -> Result<NmpcDecision, BipedError> {
        let params = self.nmpc_params(options);
        let bound = self.nmpc.as_ref().map(|(n, m)| (n.params.variant, n.params.friction_backoff, *m));
        if bound != Some((options.variant, params.friction_backoff, options.model)) {
            self.nmpc = Some((Box::new(Nmpc::new(self.planned(options.model), params)?), options.model));
        }
        let planned: &Biped = match options.model {
            NmpcModel::Nominal => &self.spec.sys,
            NmpcModel::True => &self.sys,
        };
        let seen = match options.model {
            NmpcModel::Nominal => nominal_view(&self.spec, &self.state),
            NmpcModel::True => Cow::Borrowed(&self.state),
        };
        if self.state.phase == Phase::SingleSupport {
            return self.nmpc_single_support_decision(planned, &seen, &options.single_support);
        }
        let (nmpc, _) = self.nmpc.as_mut().expect("built above");
        nmpc.decide(planned, &seen)
    }

    /// The NMPC's history-independent label of the current state: the NMPC problem posed at this
    /// state alone (a fresh NMPC: its reference anchored at this state, no adapted speed offset,
    /// the increment cost about the env's last applied action, which the observation carries),
    /// solved from a cold start by repeating its QP step at this state until the plan moves by at
    /// most `tolerance` (normalised units, largest entry) or `max_iterations` steps were taken
    /// (see [`NmpcLabel::converged`]). In single support, the same single-support thrust as
    /// [`Env::nmpc_decision`]. The running NMPC is not touched.
    pub fn nmpc_label(&self, options: &NmpcOptions, convergence: &LabelConvergence) -> Result<NmpcLabel, BipedError> {
        self.check_nmpc_request(options)?;
        convergence.validate()?;
        let planned = self.planned(options.model);
        let seen = self.seen_by(options.model);
        if self.state.phase == Phase::SingleSupport {
            let decision = self.nmpc_single_support_decision(planned, &seen, &options.single_support)?;
            return Ok(NmpcLabel { action: decision.action, iterations: 0, converged: true, last_change: 0.0 });
        }
        let params = self.nmpc_params(options);
        // A cold NMPC of the running one's parameters: its across-impact model is built the same
        // way (deterministically), so a bound NMPC of the same parameters is cloned and reset.
        let mut cold = match self.nmpc.as_ref() {
            Some((n, m)) if *m == options.model && n.params == params => n.as_ref().clone(),
            _ => Nmpc::new(planned, params)?,
        };
        cold.reset();
        cold.converged_label(planned, &seen, &self.last_action, convergence)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The options read back by key; the guard's parameters are refused with `"off"`, a bad
    /// reserve or name anywhere.
    #[test]
    fn options_by_key() {
        let entry = |k: &str, v: ConfigValue| (k.to_string(), v);
        assert_eq!(NmpcOptions::from_entries(vec![]).unwrap(), NmpcOptions::default());
        let options = NmpcOptions::from_entries(vec![
            entry("horizon", ConfigValue::Name("impact".into())),
            entry("model", ConfigValue::Name("true".into())),
            entry("friction_backoff", ConfigValue::Real(0.2)),
            entry("design_push", ConfigValue::None),
        ])
        .unwrap();
        let SingleSupportLaw::Guard(params) = options.single_support else { panic!("a guard") };
        assert_eq!((options.variant, options.model), (NmpcVariant::AcrossImpact, NmpcModel::True));
        assert_eq!((params.friction_backoff, params.design_push), (0.2, StanceGuardParams::default().design_push));
        assert_eq!(NmpcOptions::from_entries(options.entries()).unwrap(), options);
        let off = NmpcOptions::from_entries(vec![entry("single_support", ConfigValue::Name("off".into()))]).unwrap();
        assert_eq!(off.single_support, SingleSupportLaw::Off);
        assert_eq!(NmpcOptions::from_entries(off.entries()).unwrap(), off);
        for bad in [
            vec![entry("single_support", ConfigValue::Name("off".into())), entry("design_push", ConfigValue::Real(0.04))],
            vec![entry("single_support", ConfigValue::Name("off".into())), entry("friction_backoff", ConfigValue::Real(0.2))],
            vec![entry("friction_backoff", ConfigValue::Real(1.0))],
            vec![entry("friction_backoff", ConfigValue::Real(f64::NAN))],
            vec![entry("design_push", ConfigValue::Real(-1.0))],
            vec![entry("horizon", ConfigValue::Name("forever".into()))],
            vec![entry("horizon", ConfigValue::Real(1.0))],
            vec![entry("window", ConfigValue::Name("window".into()))],
        ] {
            assert!(NmpcOptions::from_entries(bad.clone()).is_err(), "{bad:?}");
        }
    }
}
