//! The reference inputs of residual actions (the trait `ReferenceInput`): the default thrust law of the
//! window, the NMPC baseline in the window and a single-support law ([`SingleSupportLaw`]: the
//! thrusters off or the stance guard), and `residual_input`, the physical input of a residual
//! action around one of them, shield included. The NMPC baseline's own single support
//! ([`crate::env::NmpcOptions`]) uses the same single-support laws.

use crate::env::laws::SingleSupportLaw;
use crate::env::residual::{ResidualConfig, ShieldConfig};
use crate::error::BipedError;
use crate::model::{BipedModel, BipedState};
use crate::physics::friction::combined_backoff;
use crate::policies::action::{decode_action, normalise_thrust, ActionMode};
use crate::policies::baseline::VelocityRecoveryThrust;
use crate::policies::nmpc::{interval_margin, Nmpc, NmpcParams};
use crate::policies::stance_guard::{self, stance_guard_thrust, StanceGuardParams};
use crate::sim::hybrid::ThrustLaw;
use crate::sim::system::Biped;
use crate::sim::window::{DsAction, HipTorque};

/// The thrust of the single-support law `law` at `seen` on the system `planned` (the model the
/// controller works from), and its status; the thrusters off where the dynamics are singular.
/// The NMPC baseline's single support and the guard reference of residual actions both use it.
pub(crate) fn single_support_thrust(planned: &Biped, seen: &BipedState, law: &SingleSupportLaw) -> Result<(Vec<f64>, String), BipedError> {
    let off = || vec![0.0; planned.model().thrusters.len()];
    Ok(match law {
        SingleSupportLaw::Off => (off(), "single support: thrusters off".to_string()),
        SingleSupportLaw::Guard(params) => match numerical(stance_guard_thrust(planned, seen, params))? {
            Some(d) => (d.thrust, format!("single support: stance guard, {}", d.status)),
            None => (off(), "single support: stance guard, singular dynamics".to_string()),
        },
    })
}

/// Singular dynamics and non-finite states reached while simulating are a `numerical`
/// termination (`Ok(None)`), not an exception; every other error propagates.
pub(crate) fn numerical<T>(r: Result<T, BipedError>) -> Result<Option<T>, BipedError> {
    match r {
        Ok(v) => Ok(Some(v)),
        Err(BipedError::Singular { .. }) | Err(BipedError::NonFinite { what: "state" }) => Ok(None),
        Err(e) => Err(e),
    }
}

/// A physical input of one control interval: the thrust of each thruster [N] and the hip torques.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct PhysicalInput {
    pub thrust: Vec<f64>,
    pub hip_torque: HipTorque,
}

impl PhysicalInput {
    fn as_action(&self) -> DsAction<'_> {
        DsAction { thrust: &self.thrust, hip_torque: self.hip_torque }
    }
}

/// What a residual action corrects in one phase: the input a zero action applies, how the torque
/// entries act around it and what margins the shield keeps for it. Every method works from the
/// nominal model `planned` and the state as the controller sees it, `seen`.
pub(crate) trait ReferenceInput {
    /// The reference input at `seen` as an absolute normalised action of `act_dim` entries, its
    /// thrust normalised on the ranges of `plant` (the episode's) so that the plant applies the
    /// reference's newtons.
    fn action(&mut self, planned: &Biped, seen: &BipedState, plant: &BipedModel, act_dim: usize) -> Result<Vec<f64>, BipedError>;

    /// Whether the torque entries of an action are absolute hip torques (corrections add to the
    /// reference's held torques); otherwise they are corrections added to the built-in
    /// controller's torques (which act in any case).
    fn holds_torques(&self) -> bool {
        false
    }

    /// The reference's own input as the shield compares corrections with it and applies it in
    /// their place, from `zero`, the input of a zero action.
    fn shielded_input(&self, zero: PhysicalInput, _shield: &ShieldConfig) -> PhysicalInput {
        zero
    }

    /// Whether the corrected input keeps the margins the reference's input `reference` keeps (the
    /// shield's test); dynamics singular at either count as a breach.
    fn keeps_margins(
        &self,
        planned: &Biped,
        seen: &BipedState,
        shield: &ShieldConfig,
        corrected: &PhysicalInput,
        reference: &PhysicalInput,
    ) -> Result<bool, BipedError>;
}

/// The thrust `thrust` [N] as an absolute normalised action on the ranges of `plant`, torque entries 0.
fn normalised_thrust(plant: &BipedModel, thrust: &[f64], act_dim: usize) -> Vec<f64> {
    let mut action = vec![0.0; act_dim];
    for (i, f) in thrust.iter().enumerate() {
        action[i] = normalise_thrust(plant, i, *f);
    }
    action
}

/// The default thrust law of the window with the built-in torques (`residual.window = default`).
pub(crate) struct DefaultWindowLaw<'a> {
    pub law: &'a mut VelocityRecoveryThrust,
    pub action_mode: ActionMode,
}

impl ReferenceInput for DefaultWindowLaw<'_> {
    fn action(&mut self, planned: &Biped, seen: &BipedState, plant: &BipedModel, act_dim: usize) -> Result<Vec<f64>, BipedError> {
        let mut thrust = vec![0.0; plant.thrusters.len()];
        // One that meets singular dynamics leaves the thrusters off: the interval itself then
        // reports the failure.
        if numerical(self.law.window_thrust(planned, seen, &mut thrust))?.is_none() {
            thrust.fill(0.0);
        }
        Ok(normalised_thrust(plant, &thrust, act_dim))
    }

    fn shielded_input(&self, zero: PhysicalInput, shield: &ShieldConfig) -> PhysicalInput {
        if shield.check_default_law && self.action_mode == ActionMode::Full {
            // The law's own input has the built-in torques alone: the shield checks the torque
            // corrections too, and an overridden step applies neither.
            PhysicalInput { hip_torque: HipTorque::BuiltinPlus(nalgebra::Vector2::zeros()), ..zero }
        } else {
            zero
        }
    }

    fn keeps_margins(
        &self,
        planned: &Biped,
        seen: &BipedState,
        shield: &ShieldConfig,
        corrected: &PhysicalInput,
        reference: &PhysicalInput,
    ) -> Result<bool, BipedError> {
        if !shield.check_default_law {
            return Ok(true);
        }
        // The law keeps no margins of its own: the correction must not lower the worst of the
        // NMPC's force margins of the interval below the law's own input's (or below 0 where that
        // keeps them), on the shield's cone.
        let params = NmpcParams { friction_backoff: shield.friction_backoff, ..NmpcParams::for_system(planned, self.action_mode) };
        let at = |input: &PhysicalInput| numerical(interval_margin(&params, planned, seen, &input.as_action())).map(Option::flatten);
        Ok(match (at(corrected)?, at(reference)?) {
            (Some(m), Some(m_law)) => m >= m_law.min(0.0),
            (Some(_), None) => true,
            (None, _) => false,
        })
    }
}

/// The NMPC baseline in the window (`residual.window = nmpc`): its thrust and, in `"full"` mode,
/// its hip torques.
pub(crate) struct NmpcWindow<'a> {
    pub nmpc: &'a mut Nmpc,
}

impl ReferenceInput for NmpcWindow<'_> {
    fn action(&mut self, planned: &Biped, seen: &BipedState, _plant: &BipedModel, _act_dim: usize) -> Result<Vec<f64>, BipedError> {
        Ok(self.nmpc.decide(planned, seen)?.action)
    }

    fn holds_torques(&self) -> bool {
        true
    }

    fn keeps_margins(
        &self,
        planned: &Biped,
        seen: &BipedState,
        shield: &ShieldConfig,
        corrected: &PhysicalInput,
        _reference: &PhysicalInput,
    ) -> Result<bool, BipedError> {
        // The reference NMPC's force constraints, on the nominal model.
        let params = NmpcParams {
            friction_backoff: combined_backoff(self.nmpc.params.friction_backoff, shield.friction_backoff),
            ..self.nmpc.params.clone()
        };
        Ok(numerical(interval_margin(&params, planned, seen, &corrected.as_action()))?.flatten().is_some_and(|m| m >= 0.0))
    }
}

impl ReferenceInput for SingleSupportLaw {
    fn action(&mut self, planned: &Biped, seen: &BipedState, plant: &BipedModel, act_dim: usize) -> Result<Vec<f64>, BipedError> {
        let (thrust, _) = single_support_thrust(planned, seen, self)?;
        Ok(normalised_thrust(plant, &thrust, act_dim))
    }

    fn keeps_margins(
        &self,
        planned: &Biped,
        seen: &BipedState,
        shield: &ShieldConfig,
        corrected: &PhysicalInput,
        reference: &PhysicalInput,
    ) -> Result<bool, BipedError> {
        let Self::Guard(params) = self else {
            return Ok(true); // the thrusters off keep no margins
        };
        // Where no thrust keeps every margin, the guard's worst one must not drop.
        let params = StanceGuardParams { friction_backoff: combined_backoff(params.friction_backoff, shield.friction_backoff), ..*params };
        let at = |f: &[f64]| numerical(stance_guard::worst_margin(planned, seen, &params, f));
        Ok(match (at(&corrected.thrust)?, at(&reference.thrust)?) {
            (Some(m), Some(m_guard)) => m >= m_guard.min(0.0),
            _ => false,
        })
    }
}

/// The physical input of a residual action `action` (entries already clipped to [-1, 1]) around
/// `reference`, on the episode's plant `plant` with the nominal model `planned` seeing `seen`: the
/// reference's normalised input plus `a_i * thrust_scale` newtons per thruster and `a *
/// torque_scale` on the torques, decoded like an absolute action; then the shield, if any. Returns
/// the input and whether the shield replaced the corrected input by the reference's.
pub(crate) fn residual_input(
    reference: &mut dyn ReferenceInput,
    residual: &ResidualConfig,
    action_mode: ActionMode,
    planned: &Biped,
    seen: &BipedState,
    plant: &Biped,
    action: &[f64],
) -> Result<(PhysicalInput, bool), BipedError> {
    let model = plant.model();
    let n = model.thrusters.len();
    let zero = reference.action(planned, seen, model, action_mode.dim(model))?;
    let per_unit: Vec<f64> = model
        .thrusters
        .iter()
        .map(|t| if t.max_thrust > t.min_thrust() { 2.0 * residual.thrust_scale / (t.max_thrust - t.min_thrust()) } else { 0.0 })
        .chain([residual.torque_scale / model.torque_limit; 2])
        .collect();
    let corrected: Vec<f64> = zero.iter().zip(action).zip(&per_unit).map(|((r, a), u)| r + a * u).collect();
    let holds_torques = reference.holds_torques();
    let absolute = |normalised: &[f64]| -> Result<PhysicalInput, BipedError> {
        let d = decode_action(model, action_mode, normalised)?;
        let hip_torque = match action_mode {
            ActionMode::Full if !holds_torques => {
                HipTorque::BuiltinPlus(nalgebra::Vector2::new(action[n], action[n + 1]) * residual.torque_scale)
            }
            _ => d.hip_torque,
        };
        Ok(PhysicalInput { thrust: d.thrust, hip_torque })
    };
    let input = absolute(&corrected)?;
    let Some(shield) = &residual.shield else {
        return Ok((input, false));
    };
    // The reference's input is taken as a zero action applies it (through the action's
    // normalisation), so that a zero action is never overridden.
    let own = reference.shielded_input(absolute(&zero)?, shield);
    if input != own && !reference.keeps_margins(planned, seen, shield, &input, &own)? {
        return Ok((own, true));
    }
    Ok((input, false))
}
