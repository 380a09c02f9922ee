//! # thruster-biped-core
//!
//! Hybrid simulator, controllers and reinforcement-learning environment of the planar three-link
//! biped with torso thrusters of Dangol and Ramezani, "Towards thruster-assisted bipedal locomotion
//! for enhanced efficiency and robustness". Pure Rust, no Python; the equations as implemented are
//! in `docs/MODEL.md`.
//!
//! ## Layers
//! Each module uses only the ones above it in this list (no cycles):
//! 1. [`model`]: immutable physical parameters ([`BipedModel`], [`Thruster`]), the gait's virtual
//!    constraints ([`Gait`]) and the one mutable state ([`BipedState`]);
//! 2. [`physics`]: kinematics, equations of motion, unilateral contact, impacts;
//! 3. [`control`]: the HZD controller, its explicit reference governor (ERG), the zero dynamics
//!    ([`NominalOrbit`]) and the invariance error;
//! 4. [`sim`]: the system ([`Biped`]: everything constant, validated once), one DS control interval
//!    ([`ds_interval`]), single support ([`single_support`]), whole gait steps ([`gait_step`],
//!    [`simulate`]), starting states and recording;
//! 5. [`policies`]: the normalised action, the baseline thrust laws, the reference NMPC ([`Nmpc`])
//!    and learned MLP policies ([`MlpPolicy`]);
//! 6. [`env`](mod@env): the reinforcement-learning environment ([`Env`], [`VecEnv`]): configuration,
//!    observation, rewards, episode end, autoreset;
//! 7. [`studies`]: the paper's Fig. 9 scenarios and the gait-design report.
//!
//! [`BipedError`] is the one error type of every layer.
//!
//! ## The env loop in Rust
//! ```
//! use thruster_biped_core::{Env, EnvConfig};
//!
//! let mut env = Env::new(EnvConfig::default(), 0)?;
//! let mut obs = vec![0.0f32; env.spec().obs_dim()];
//! env.reset(Some(1), &mut obs)?;
//! loop {
//!     let action = env.default_law_action()?;
//!     let info = env.step(&action, &mut obs)?;
//!     if info.terminated || info.truncated {
//!         break;
//!     }
//! }
//! # Ok::<(), thruster_biped_core::BipedError>(())
//! ```

// `!(x > 0.0)` is how the checks here refuse NaN along with the out-of-range values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod control;
pub mod env;
pub mod error;
pub mod model;
pub mod physics;
pub mod policies;
pub mod sim;
pub mod studies;

pub use control::erg::{GovernorParams, TorqueLimitPreset};
pub use control::hzd::ControlParams;
pub use control::invariance::{InvarianceError, INVARIANCE_TIME_SCALE};
pub use control::zero_dynamics::NominalOrbit;
pub use env::{
    Env, EnvConfig, EnvSpec, NmpcModel, NmpcOptions, ResidualConfig, ShieldConfig, SingleSupportLaw, StepInfo, ThrustPhases, ThrusterSet,
    VecEnv, VecStep, WindowLaw,
};
pub use error::BipedError;
pub use model::{BipedModel, BipedState, ContactState, Gait, GaitDesign, Phase, Thruster, ThrusterPreset, Vector5};
pub use physics::contact::{ContactForces, GroundForce};
pub use physics::impact::{ContactMode, ImpactKind, ImpactOutcome};
pub use policies::action::{decode_action, ActionMode, DecodedAction};
pub use policies::baseline::{ConstantThrust, VelocityRecoveryThrust, ZeroThrust};
pub use policies::mlp::{Activation, DenseLayer, MlpPolicy, ObservationNormalizer, OutputMap};
pub use policies::nmpc::{LabelConvergence, Nmpc, NmpcDecision, NmpcLabel, NmpcParams, NmpcThrustLaw, NmpcVariant, StepToStepModel};
pub use policies::stance_guard::{stance_guard_thrust, StanceGuardDecision, StanceGuardParams};
pub use sim::hybrid::{gait_step, simulate, SimulationResult, StepRecord, ThrustLaw, WindowSummary};
pub use sim::push::Push;
pub use sim::record::{Event, EventKind, PhaseTag, Sample, TerminationReason, Trajectory};
pub use sim::single_support::{
    single_support, single_support_with_push, stance_response, GovernorSummary, SsIntervalFigures, SsOutcome, SsRun, StanceResponse,
};
pub use sim::start::{perturbed_start, seeded_rng, SeededRng};
pub use sim::system::{Biped, SimSettings};
pub use sim::window::{ds_interval, window_forces, DsAction, HipTorque, IntervalEvents, IntervalOutcome};
