//! The single-support events and their guards (a sign change locates each).

use crate::sim::push::Push;
use crate::sim::system::{Biped, SimSettings};

use super::closed_loop::SsProbe;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum SsEvent {
    Push,
    Touchdown,
    Liftoff,
    Slip,
    Stall,
    Fall,
}

pub(super) fn ss_guard(event: SsEvent, p: &SsProbe, sys: &Biped, push: Option<&Push>) -> f64 {
    match event {
        SsEvent::Push => push.map_or(f64::INFINITY, |push| push.theta - p.theta),
        SsEvent::Touchdown => p.swing_height,
        SsEvent::Liftoff => p.force.normal,
        SsEvent::Slip => p.force.friction_margin(sys.model().friction),
        SsEvent::Stall => p.q1_dot,
        SsEvent::Fall => p.hip_height - sys.settings().min_hip_height,
    }
}

/// The impact guard fires only for a swing foot coming down ahead of the stance foot, after it was
/// armed by rising above `touchdown_arm_height` in the second half of the step.
pub(super) fn touchdown_fires(p: &SsProbe, armed: bool) -> bool {
    armed && p.swing_ahead > 0.0 && p.swing_vertical_velocity < 0.0 && p.swing_height <= 0.0
}

pub(super) fn arms_touchdown(p: &SsProbe, settings: &SimSettings) -> bool {
    p.theta > 0.5 && p.swing_ahead > 0.0 && p.swing_height > settings.touchdown_arm_height
}
