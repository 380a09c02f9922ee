//! The NMPC as a thrust law of the hybrid simulator (thrust-only mode).

use crate::error::BipedError;
use crate::model::state::BipedState;
use crate::policies::action::{decode_action, ActionMode};
use crate::sim::system::Biped;

use super::controller::Nmpc;
use super::decision::NmpcDecision;

/// The NMPC as a [`ThrustLaw`](crate::sim::hybrid::ThrustLaw) for [`simulate`](crate::sim::hybrid::simulate)
/// (thrust-only mode), recording every decision.
#[derive(Clone, Debug)]
pub struct NmpcThrustLaw {
    /// The controller.
    pub nmpc: Nmpc,
    /// Every decision taken, in order.
    pub decisions: Vec<NmpcDecision>,
}

impl NmpcThrustLaw {
    /// Wraps `nmpc`, which must be in [`ActionMode::Thrust`].
    pub fn new(nmpc: Nmpc) -> Result<Self, BipedError> {
        if nmpc.params.mode != ActionMode::Thrust {
            return Err(BipedError::InvalidParameter { name: "mode", reason: "a thrust law drives the thrusters only".into() });
        }
        Ok(Self { nmpc, decisions: Vec::new() })
    }
}

impl crate::sim::hybrid::ThrustLaw for NmpcThrustLaw {
    fn window_thrust(&mut self, sys: &Biped, state: &BipedState, out: &mut [f64]) -> Result<(), BipedError> {
        let decision = self.nmpc.decide(sys, state)?;
        let decoded = decode_action(sys.model(), ActionMode::Thrust, &decision.action)?;
        out.copy_from_slice(&decoded.thrust);
        self.decisions.push(decision);
        Ok(())
    }
}
