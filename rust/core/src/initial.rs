//! Starting states: the nominal start and seeded perturbations of it (the env's reset noise and
//! the held-out seeds of the benchmarks use the same routine).

use rand::{Rng, RngExt, SeedableRng};

use crate::dynamics::pinned_to_floating;
use crate::error::BipedError;
use crate::simulation::{Biped, BipedState};

/// Random generator of every seeded draw in the crate (ChaCha-based `StdRng`, reproducible for a
/// given seed and crate version).
pub type SeededRng = rand::rngs::StdRng;

/// A generator seeded with `seed`.
pub fn seeded_rng(seed: u64) -> SeededRng {
    SeededRng::seed_from_u64(seed)
}

/// The nominal start with each joint velocity scaled by `1 + noise_scale * U(-1, 1)` (the hip
/// velocity follows from the stance contact, so the contact stays consistent). `noise_scale = 0`
/// gives the nominal start.
pub fn perturbed_start(sys: &Biped, rng: &mut impl Rng, noise_scale: f64) -> Result<BipedState, BipedError> {
    if !noise_scale.is_finite() || noise_scale < 0.0 {
        return Err(BipedError::InvalidParameter { name: "noise_scale", reason: format!("must be finite and >= 0, got {noise_scale}") });
    }
    let mut state = sys.nominal_start();
    let mut qd = state.qd();
    for v in qd.iter_mut() {
        *v *= 1.0 + noise_scale * rng.random_range(-1.0..=1.0);
    }
    let (qe, qde) = pinned_to_floating(&sys.model, &state.q(), &qd, state.stance_anchor);
    // Keep the hip position the nominal start has (identical up to round-off) and the new velocities.
    state.qde = qde;
    debug_assert!((qe - state.qe).norm() < 1e-12);
    Ok(state)
}
