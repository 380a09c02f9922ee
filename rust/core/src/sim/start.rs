//! Starting states: the nominal start and seeded perturbations of it (the env's reset noise and
//! the held-out seeds of the benchmarks use the same routine).

use rand::{Rng, RngExt, SeedableRng};

use nalgebra::{Matrix2, SMatrix, Vector3};

use crate::control::erg::initial_reference;
use crate::error::{require_non_negative, BipedError};
use crate::model::state::BipedState;
use crate::physics::kinematics::{foot_jacobian, pinned_to_floating, Foot};
use crate::sim::system::Biped;

/// Random generator of every seeded draw in the crate: ChaCha12, the generator behind rand's
/// `StdRng` (the same stream for a seed), named so that its position can be saved and restored
/// exactly (`get_seed`, `get_stream`, `get_word_pos`; the env's snapshots).
pub type SeededRng = rand::rngs::ChaCha12Rng;

/// A generator seeded with `seed`.
pub fn seeded_rng(seed: u64) -> SeededRng {
    SeededRng::seed_from_u64(seed)
}

/// How [`perturb_start`] perturbs the joint velocities of the nominal start.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Perturbation {
    /// Each joint velocity scaled by `1 + scale U(-1, 1)` \[1\] (the env's reset noise and the
    /// benchmarks' held-out seeds).
    Relative(f64),
    /// Uniform offsets [rad/s]: `q1'` in `[-0.15, 0.15] scale`, `q2'` and `q3'` in
    /// `[-scale, scale]`, projected so that the rear foot, when on the ground, stays at rest (a
    /// contact-consistent start).
    Offsets(f64),
    /// The offsets of [`Perturbation::Offsets`] [rad/s] without the projection: the rear foot, when
    /// on the ground, keeps the velocity the offsets give it (the rear contact then releases or
    /// loads it in the window's first instant). The Fig. 9 scenarios' starts
    /// (`studies::fig9::scenario_start`), defined as the drawn offsets whatever the system. The same
    /// start as `Offsets` when the nominal start has no rear contact, as after the default gait's
    /// single-contact impact.
    UnprojectedOffsets(f64),
}

impl Perturbation {
    /// The scale of the perturbation ([1] for `Relative`, [rad/s] for the offsets).
    fn scale(self) -> f64 {
        match self {
            Perturbation::Relative(s) | Perturbation::Offsets(s) | Perturbation::UnprojectedOffsets(s) => s,
        }
    }

    /// Joint velocity `v` of joint `k` (0: `q1'`) perturbed by the draw `u` in `[-1, 1]`.
    fn apply(self, k: usize, v: f64, u: f64) -> f64 {
        match self {
            Perturbation::Relative(scale) => v * (1.0 + scale * u),
            Perturbation::Offsets(scale) | Perturbation::UnprojectedOffsets(scale) => {
                let range = if k == 0 { 0.15 } else { 1.0 };
                v + range * scale * u
            }
        }
    }
}

/// The nominal start with its joint velocities perturbed by `perturbation`: the hip velocity follows
/// from the pinned stance foot, and when the rear foot is on the ground the perturbed velocities
/// are projected (least squares) onto those that leave it at rest, except under
/// [`Perturbation::UnprojectedOffsets`]. Every variant sets the governor reference from the
/// perturbed velocities (`erg::initial_reference`: a window carries it unused, single support
/// restarts it from its own start). Three draws per call whatever the scale; a zero scale gives
/// the nominal start itself (its reference the nominal orbit's at the impact). The crate's one
/// perturbation routine.
pub fn perturb_start(sys: &Biped, rng: &mut impl Rng, perturbation: Perturbation) -> Result<BipedState, BipedError> {
    let scale = perturbation.scale();
    require_non_negative(&[("noise_scale", scale)])?;
    let mut state = sys.nominal_start();
    let mut qd = state.qd();
    for (k, v) in qd.iter_mut().enumerate() {
        let u: f64 = rng.random_range(-1.0..=1.0);
        *v = perturbation.apply(k, *v, u);
    }
    if scale == 0.0 {
        return Ok(state); // exactly the nominal start (its hip velocity comes from the impact map)
    }
    if state.rear_anchor.is_some() && !matches!(perturbation, Perturbation::UnprojectedOffsets(_)) {
        qd = rear_foot_at_rest(sys, &state.q(), &qd)?;
    }
    let (qe, qde) = pinned_to_floating(sys.model(), &state.q(), &qd, state.stance_anchor);
    // Keep the hip position the nominal start has (identical up to round-off) and the new velocities.
    state.qde = qde;
    debug_assert!((qe - state.qe).norm() < 1e-12);
    state.governor = initial_reference(sys.governor(), sys.gait(), &state.q(), &qd);
    Ok(state)
}

/// [`perturb_start`] with [`Perturbation::Relative`]`(noise_scale)`.
pub fn perturbed_start(sys: &Biped, rng: &mut impl Rng, noise_scale: f64) -> Result<BipedState, BipedError> {
    perturb_start(sys, rng, Perturbation::Relative(noise_scale))
}

/// The joint velocities nearest to `qd` that leave the rear (swing) foot at rest with the stance
/// foot pinned: `qd - A^T (A A^T)^-1 A qd`, `A = J_rear E`, `E = d q_e' / d q'`.
fn rear_foot_at_rest(sys: &Biped, q: &Vector3<f64>, qd: &Vector3<f64>) -> Result<Vector3<f64>, BipedError> {
    let model = &sys.model();
    let (qe, _) = pinned_to_floating(model, q, &Vector3::zeros(), 0.0);
    let (s, c) = crate::physics::kinematics::sin_cos(q[0]);
    let mut e = SMatrix::<f64, 5, 3>::zeros();
    e[(0, 0)] = 1.0;
    e[(1, 1)] = 1.0;
    e[(2, 2)] = 1.0;
    e[(3, 0)] = model.leg_length * c;
    e[(4, 0)] = -model.leg_length * s;
    let a: SMatrix<f64, 2, 3> = foot_jacobian(model, &qe, Foot::Swing) * e;
    let gram: Matrix2<f64> = a * a.transpose();
    let inv = gram.try_inverse().ok_or(BipedError::Singular { what: "rear-foot constraint at reset" })?;
    Ok(qd - a.transpose() * (inv * (a * qd)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::kinematics::foot_velocity;

    /// The projection leaves both feet at rest and keeps admissible velocities unchanged.
    #[test]
    fn projection_keeps_the_rear_foot_at_rest() {
        let sys = Biped::default();
        let q = Vector3::new(-0.2, 0.4, -0.65);
        let qd = rear_foot_at_rest(&sys, &q, &Vector3::new(1.9, -0.3, -2.0)).unwrap();
        let (qe, qde) = pinned_to_floating(sys.model(), &q, &qd, 0.0);
        assert!(foot_velocity(sys.model(), &qe, &qde, Foot::Swing).norm() < 1e-12);
        assert!(foot_velocity(sys.model(), &qe, &qde, Foot::Stance).norm() < 1e-12);
        assert!((rear_foot_at_rest(&sys, &q, &qd).unwrap() - qd).norm() < 1e-12);
    }

    /// Same seed, same start; zero noise is the nominal start; bad scales are refused.
    #[test]
    fn perturbed_starts_are_seeded() {
        let sys = Biped::default();
        let a = perturbed_start(&sys, &mut seeded_rng(3), 0.05).unwrap();
        let b = perturbed_start(&sys, &mut seeded_rng(3), 0.05).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, perturbed_start(&sys, &mut seeded_rng(4), 0.05).unwrap());
        assert_eq!(perturbed_start(&sys, &mut seeded_rng(3), 0.0).unwrap(), sys.nominal_start());
        assert!(perturbed_start(&sys, &mut seeded_rng(3), f64::NAN).is_err());
    }

    /// The offsets: in their ranges, the governor reference set from the perturbed velocities, the
    /// positions the nominal start's. The default gait's nominal start has no rear contact, so the
    /// projection has nothing to hold and both offset variants give the same start (the projection
    /// itself: `projection_keeps_the_rear_foot_at_rest`).
    #[test]
    fn offsets_with_and_without_the_projection() {
        let sys = Biped::default();
        let nominal = sys.nominal_start();
        assert_eq!(nominal.rear_anchor, None);
        let free = perturb_start(&sys, &mut seeded_rng(5), Perturbation::UnprojectedOffsets(0.5)).unwrap();
        let held = perturb_start(&sys, &mut seeded_rng(5), Perturbation::Offsets(0.5)).unwrap();
        assert_eq!(free, held);
        let offsets = free.qd() - nominal.qd();
        assert!(offsets[0].abs() <= 0.075 && offsets[1].abs() <= 0.5 && offsets[2].abs() <= 0.5 && offsets.amax() > 0.05, "{offsets:?}");
        assert_eq!(free.governor, initial_reference(sys.governor(), sys.gait(), &free.q(), &free.qd()));
        assert_ne!(free.governor, nominal.governor);
        assert_eq!((free.qe, free.stance_anchor, free.phase), (nominal.qe, nominal.stance_anchor, nominal.phase));
        assert!(foot_velocity(sys.model(), &free.qe, &free.qde, Foot::Stance).norm() < 1e-12, "the stance foot stays put");
        assert!(perturb_start(&sys, &mut seeded_rng(5), Perturbation::UnprojectedOffsets(-1.0)).is_err());
    }
}
