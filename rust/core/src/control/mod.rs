//! Layer 3, the control: the HZD controller (feedback linearisation with PD on the virtual
//! constraints), its explicit reference governor, the zero dynamics and the invariance error
//! against them. Uses the model and physics layers.

pub mod erg;
pub mod hzd;
pub mod invariance;
pub mod zero_dynamics;
