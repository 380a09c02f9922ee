//! Layer 2, the physics: kinematics, equations of motion, unilateral contact and impacts of the
//! model, as pure functions of the parameters and a configuration. Uses the model layer.

pub mod contact;
pub mod dynamics;
pub mod friction;
pub mod impact;
pub mod kinematics;
pub(crate) mod linalg;
