//! Layer 1, the model: the physical parameters, the gait's virtual constraints and the one mutable
//! state. Uses nothing but the crate's error type.

pub mod gait;
pub mod params;
pub mod state;

pub use gait::{ConstraintEval, Gait, GaitDesign};
pub use params::{BipedModel, Thruster, ThrusterPreset, AIR_DENSITY, PAIR_SPLAY};
pub use state::{BipedState, ContactState, Phase, Vector5};
