//! Single support: the pinned model under the HZD controller and its ERG, from the end of a DS
//! window to the swing-foot impact (applied with the relabelling), with pushes and the
//! termination events located in time.
//!
//! The modules, each using only the ones listed before it: `outcome` (what a phase reports),
//! `closed_loop` (the right-hand side and the stance response at one instant), `events` (the
//! guards) and `run` ([`SsRun`], the phase advanced in pieces).

mod closed_loop;
mod events;
mod outcome;
mod run;

use crate::error::BipedError;
use crate::model::state::BipedState;
use crate::sim::push::Push;
use crate::sim::record::Trajectory;
use crate::sim::system::Biped;

pub use closed_loop::{stance_response, StanceResponse};
pub use outcome::{GovernorSummary, SsIntervalFigures, SsOutcome};
pub(crate) use run::SsProgress;
pub use run::SsRun;

/// Single support from the end of a DS window (a state in [`crate::model::Phase::SingleSupport`]) to the swing-foot
/// impact, which is applied together with the relabelling: the returned state is the first of the
/// next DS window. Integrates the pinned model with RK4 at `ss_step`, thrusters off; touchdown,
/// stance lift-off, slip, stall and fall are located to `event_tolerance`.
pub fn single_support(sys: &Biped, state: &BipedState, recorder: Option<&mut Trajectory>) -> Result<SsOutcome, BipedError> {
    single_support_with_push(sys, state, None, recorder)
}

/// [`single_support`] with an optional push on the hip at the push's phase.
pub fn single_support_with_push(
    sys: &Biped,
    state: &BipedState,
    push: Option<Push>,
    mut recorder: Option<&mut Trajectory>,
) -> Result<SsOutcome, BipedError> {
    let mut run = SsRun::begin(sys, state, push, recorder.as_deref_mut())?;
    run.advance(sys, u64::MAX, recorder)?;
    Ok(run.into_outcome())
}
