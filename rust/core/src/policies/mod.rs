//! Layer 5, the policies: the normalised DS action every policy and the env share, the baseline
//! thrust laws, the reference NMPC, its single-support thrust law (the stance guard) and learned MLP policies evaluated natively. Uses the layers
//! below.

pub mod action;
pub mod baseline;
pub mod mlp;
pub mod nmpc;
pub mod stance_guard;
