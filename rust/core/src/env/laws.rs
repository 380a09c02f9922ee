//! The reference laws by name, what the env's options choose between: [`WindowLaw`] for the DS
//! window of residual actions and [`SingleSupportLaw`] for single support, used by the residual
//! option ([`crate::env::residual`]), the references ([`crate::env::reference`]) and the NMPC
//! baseline's options ([`crate::env::nmpc_baseline`]).

use crate::error::{parse_named, BipedError};
use crate::physics::friction::combined_backoff;
use crate::policies::stance_guard::StanceGuardParams;

/// The reference of residual actions in the DS window, by name (`residual.window`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum WindowLaw {
    /// The default thrust law and the built-in torques (docs/MODEL.md §10).
    #[default]
    Default,
    /// The NMPC baseline (window-only, on the nominal model, its default parameters for the env's
    /// action mode): thrust and, in `"full"` mode, hip torques (docs/MODEL.md §12).
    Nmpc,
}

impl WindowLaw {
    /// Every value.
    pub const ALL: [WindowLaw; 2] = [Self::Default, Self::Nmpc];

    /// Name accepted by [`WindowLaw::parse`].
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Default => "default",
            Self::Nmpc => "nmpc",
        }
    }

    /// Parses `"default"` or `"nmpc"`.
    pub fn parse(name: &str) -> Result<Self, BipedError> {
        parse_named(Self::ALL, Self::as_str, "residual.window", "window reference", "", name)
    }
}

/// A thrust law of single support (`thrust_phases="gait"`), by name `"off"` or `"guard"`: the
/// reference of residual actions there (`residual.single_support`) and the NMPC baseline's thrust
/// there (`NmpcOptions::single_support`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SingleSupportLaw {
    /// The thrusters off (the paper's NMPC acts in the DS window only).
    Off,
    /// The stance guard ([`crate::policies::stance_guard::stance_guard_thrust`]) with these parameters, on the nominal model: the
    /// least thrust that keeps the stance foot's friction and normal-force margins now and after a
    /// design push (docs/MODEL.md §18). [`SingleSupportLaw::guard`] has the default parameters.
    Guard(StanceGuardParams),
}

impl SingleSupportLaw {
    /// The names, in order: `"off"`, `"guard"`.
    pub const NAMES: [&'static str; 2] = ["off", "guard"];

    /// The stance guard with its default parameters ([`StanceGuardParams::default`]).
    pub fn guard() -> Self {
        Self::Guard(StanceGuardParams::default())
    }

    /// The law's name (`"guard"` whatever the guard's parameters).
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Off => "off",
            Self::Guard(_) => "guard",
        }
    }

    /// Parses `"off"` or `"guard"` (the guard with its default parameters) as the value of `key`
    /// (named in the error).
    pub fn parse_for(key: &'static str, name: &str) -> Result<Self, BipedError> {
        let name = parse_named(Self::NAMES, |n| n, key, "single-support thrust", "", name)?;
        Ok(if name == "off" { Self::Off } else { Self::guard() })
    }

    /// The friction reserve the window NMPC plans on beside this law, its own `backoff` combined
    /// with the guard's: a controller that keeps a reserve for a more slippery ground in single
    /// support keeps it in the window too.
    pub(crate) fn window_friction_backoff(&self, backoff: f64) -> f64 {
        match self {
            Self::Guard(params) => combined_backoff(backoff, params.friction_backoff),
            Self::Off => backoff,
        }
    }
}
