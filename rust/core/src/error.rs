//! Typed errors of the core. A failed gait (fall, slip, ...) is not an error: it is a
//! `TerminationReason` of the outcome (`sim::record`). This module uses no other: every layer uses it.

/// Everything the core can refuse.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BipedError {
    /// A model, gait or settings parameter is out of its domain.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParameter { name: &'static str, reason: String },
    /// A state, action or torque given to the simulator holds NaN or infinity.
    #[error("non-finite {what}")]
    NonFinite { what: &'static str },
    /// An input has the wrong number of entries.
    #[error("`{what}` has {got} entries, expected {expected}")]
    WrongLength { what: &'static str, expected: usize, got: usize },
    /// A linear system of the dynamics could not be solved (mass matrix or contact Schur complement
    /// not positive definite): the state left the model's domain.
    #[error("singular {what} at this state")]
    Singular { what: &'static str },
    /// A gait data file could not be read.
    #[error("gait file: {0}")]
    GaitFormat(String),
    /// The call does not fit the state's phase (for example a DS interval outside the window).
    #[error("wrong phase: {0}")]
    WrongPhase(String),
}

/// `Ok` when every value of `fields` (`(name, value)`) is finite and > 0, else an
/// `InvalidParameter` naming the first that is not: the one check of the strictly positive
/// parameters.
pub(crate) fn require_positive(fields: &[(&'static str, f64)]) -> Result<(), BipedError> {
    match fields.iter().find(|(_, v)| !v.is_finite() || *v <= 0.0) {
        Some(&(name, v)) => Err(BipedError::InvalidParameter { name, reason: format!("must be finite and > 0, got {v}") }),
        None => Ok(()),
    }
}

/// [`require_positive`] for parameters that may be 0 (finite and >= 0).
pub(crate) fn require_non_negative(fields: &[(&'static str, f64)]) -> Result<(), BipedError> {
    match fields.iter().find(|(_, v)| !v.is_finite() || *v < 0.0) {
        Some(&(name, v)) => Err(BipedError::InvalidParameter { name, reason: format!("must be finite and >= 0, got {v}") }),
        None => Ok(()),
    }
}

/// The member of `all` whose `name_of` is `name`, else an `InvalidParameter` for the parameter
/// `key` that lists the valid names (`what` names the kind of value, `also` what else `key`
/// takes, e.g. ", or a list of thrusters"): the one parser of the named choices (action modes,
/// thrust phases, thruster presets).
pub(crate) fn parse_named<T: Copy, const N: usize>(
    all: [T; N],
    name_of: fn(&T) -> &'static str,
    key: &'static str,
    what: &str,
    also: &str,
    name: &str,
) -> Result<T, BipedError> {
    all.into_iter().find(|v| name_of(v) == name).ok_or_else(|| BipedError::InvalidParameter {
        name: key,
        reason: format!("unknown {what} {name:?}; valid: {:?}{also}", all.map(|v| name_of(&v))),
    })
}
