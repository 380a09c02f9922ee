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
//! - [`design`]: walks a gait design and reports its figures (step, speed, thrust, friction);
//! - [`control`]: feedback linearisation plus PD on the virtual constraints;
//! - [`governor`]: the explicit reference governor of the single-support controller;
//! - [`simulation`]: the hybrid simulator (DS interval, single support, gait steps);
//! - [`thrust`]: DS thrust laws (zero, constant, the default velocity-recovery law);
//! - [`action`]: the env's normalised DS action and its decoding;
//! - [`initial`]: nominal and seeded perturbed starting states;
//! - [`invariance`]: distance of a state to the nominal orbit on the zero-dynamics manifold;
//! - [`linalg`]: a fixed-size Cholesky that solves without divisions (the window's inner loop);
//! - [`nmpc`]: the reference NMPC of the DS window (Clarabel QP), the baseline policy;
//! - [`policy`]: learned DS policies (an MLP exported from Stable-Baselines3) evaluated natively.

pub mod action;
pub mod contact;
pub mod control;
pub mod design;
pub mod dynamics;
pub mod error;
pub mod gait;
pub mod governor;
pub mod impact;
pub mod initial;
pub mod integrate;
pub mod invariance;
pub mod linalg;
pub mod model;
pub mod nmpc;
pub mod policy;
pub mod simulation;
pub mod thrust;

pub use action::{decode_action, ActionMode, HipTorque};
pub use contact::{ContactForces, ContactState, GroundForce};
pub use control::ControlParams;
pub use error::BipedError;
pub use gait::{Gait, GaitDesign, NominalOrbit};
pub use governor::{GovernorParams, TorqueLimitPreset};
pub use impact::{ImpactKind, ImpactOutcome};
pub use initial::{perturbed_start, seeded_rng};
pub use invariance::{invariance_error, InvarianceError};
pub use nmpc::{Nmpc, NmpcDecision, NmpcParams, NmpcThrustLaw, NmpcVariant, StepToStepModel};
pub use policy::{Activation, DenseLayer, MlpPolicy, ObservationNormalizer, OutputMap};
pub use model::{BipedModel, Thruster};
pub use simulation::{
    ds_interval, gait_step, simulate, single_support, single_support_with_push, window_forces, Push, Biped, BipedState, DsAction, IntervalOutcome, Phase, SimSettings,
    SimulationResult, SsOutcome, TerminationReason, Trajectory,
};
pub use thrust::{ConstantThrust, ThrustLaw, VelocityRecoveryThrust, ZeroThrust};
