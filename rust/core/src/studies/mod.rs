//! Layer 7, the studies: the paper's Fig. 9 scenarios and the gait-design report. Uses the layers
//! below; nothing uses it.

pub mod design;
pub mod fig9;
