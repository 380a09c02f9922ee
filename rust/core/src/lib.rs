//! # thruster-biped-core
//!
//! Hybrid simulator of the planar three-link biped with torso thrusters of Dangol and Ramezani,
//! "Towards thruster-assisted bipedal locomotion for enhanced efficiency and robustness".
//! Pure Rust, no Python; the equations as implemented are in `docs/MODEL.md`.
//!
//! Architecture, one module per concern:
//! - [`model`]: immutable physical parameters ([`BipedModel`], [`Thruster`]);
//! - [`dynamics`]: kinematics, floating and pinned equations of motion, thrust loads;
//! - [`contact`]: unilateral Coulomb contact and the KKT dynamics giving the ground forces;
//! - [`impact`]: two-point / single-contact impacts and the leg relabelling;
//! - [`gait`]: Bezier virtual constraints, the design routine, the nominal orbit;
//! - [`control`]: feedback linearisation plus PD on the virtual constraints;
//! - [`simulation`]: the hybrid simulator (DS interval, single support, gait steps);
//! - [`thrust`]: DS thrust laws (zero, constant, the default velocity-recovery law).

pub mod contact;
pub mod control;
pub mod dynamics;
pub mod error;
pub mod gait;
pub mod impact;
pub mod integrate;
pub mod model;
pub mod simulation;
pub mod thrust;

pub use contact::{ContactForces, ContactState, GroundForce};
pub use control::ControlParams;
pub use error::BipedError;
pub use gait::{Gait, GaitDesign, NominalOrbit};
pub use impact::{ImpactKind, ImpactOutcome};
pub use model::{BipedModel, Thruster};
pub use simulation::{
    ds_interval, gait_step, simulate, single_support, Biped, BipedState, DsAction, IntervalOutcome, Phase, SimSettings,
    SimulationResult, SsOutcome, TerminationReason, Trajectory,
};
pub use thrust::{ConstantThrust, ThrustLaw, VelocityRecoveryThrust, ZeroThrust};
