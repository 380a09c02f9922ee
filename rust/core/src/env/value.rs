//! The values of the env's keyword parameters as read and written by key ([`ConfigValue`]) and
//! their kinds ([`ConfigKind`]): what the binding converts Python values to and from. Below
//! [`crate::env::config`] and the nested options, which read and write their fields through them.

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
    /// A thruster preset's name, or a list of thrusters, each a list of `(key, value)` pairs
    /// (the keys of [`crate::env::config::THRUSTER_KEYS`]).
    Thrusters,
    /// None, or a nested option as a map of `(key, value)` pairs (the `residual` option, the keys
    /// of [`crate::env::residual::RESIDUAL_KEYS`]; its `shield` a nested map or none).
    Options,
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
    /// A list of thrusters, each as `(key, value)` pairs (see [`ConfigKind::Thrusters`]).
    Thrusters(Vec<Vec<(String, ConfigValue)>>),
    /// A nested option as `(key, value)` pairs (see [`ConfigKind::Options`]).
    Map(Vec<(String, ConfigValue)>),
    /// No value (for [`ConfigKind::RealOrNone`] and [`ConfigKind::Options`]).
    None,
}
