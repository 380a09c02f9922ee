//! The impact of a landing foot against an independent solve of its complementarity problem.
//!
//! The crate resolves an impact by its two sticking laws and, when neither holds, by trying the
//! contact modes of the Coulomb problem one by one (`physics::impact`). Here the same physics is
//! posed the other way, as the Stewart-Trinkle / Anitescu-Potra linear complementarity problem of
//! the two contacts with the planar friction cone's two edges, `w = M z + q >= 0, z >= 0, z'w = 0`
//! with `z = (N_i, beta+_i, beta-_i, gamma_i)` per foot, and solved by enumerating all 2^8
//! complementary bases. Every basis whose solution is non-negative is a solution of the impact.

use nalgebra::{DMatrix, DVector, SMatrix, Vector3};
use rand::RngExt;
use thruster_biped_core::physics::dynamics::floating_dynamics;
use thruster_biped_core::physics::impact::swing_foot_impact;
use thruster_biped_core::physics::kinematics::{foot_jacobian, foot_position, foot_velocity, pinned_to_floating, Foot};
use thruster_biped_core::{seeded_rng, Biped, BipedModel, ContactMode, ImpactKind, SeededRng, Vector5};

/// Test inputs from the crate's seeded generator (reproducible for a given seed).
struct Rng(SeededRng);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(seeded_rng(seed))
    }
    fn uniform(&mut self, a: f64, b: f64) -> f64 {
        self.0.random_range(a..b)
    }
}

/// One solution of the LCP: the post-impact velocities and the impulses `(T, N)` of the stance
/// foot and of the landing foot [N s].
#[derive(Clone, Debug)]
struct LcpSolution {
    qde_post: Vector5,
    stance: (f64, f64),
    landing: (f64, f64),
}

/// Every basic solution of the impact's LCP at `(qe, qde_pre)` (stance foot and landing swing foot
/// both at the ground), by enumeration of the complementary bases.
fn lcp_solutions(model: &BipedModel, qe: &Vector5, qde_pre: &Vector5) -> Vec<LcpSolution> {
    let mass = floating_dynamics(model, qe, qde_pre).mass;
    let mass_inv = mass.try_inverse().expect("the floating mass matrix is invertible");
    let mu = model.friction;
    // Rows of the feet's Jacobians: normal and tangential, stance (0) and landing (1).
    let jacobians = [foot_jacobian(model, qe, Foot::Stance), foot_jacobian(model, qe, Foot::Swing)];
    let tangential = |i: usize| jacobians[i].row(0).transpose();
    let normal = |i: usize| jacobians[i].row(1).transpose();
    // Generalized impulse direction of each z entry: z = (N0, b+0, b-0, g0, N1, b+1, b-1, g1).
    let direction = |k: usize| -> Option<SMatrix<f64, 5, 1>> {
        let (i, r) = (k / 4, k % 4);
        match r {
            0 => Some(normal(i)),
            1 => Some(tangential(i)),
            2 => Some(-tangential(i)),
            _ => None,
        }
    };
    let mut m = DMatrix::<f64>::zeros(8, 8);
    let mut q = DVector::<f64>::zeros(8);
    for i in 0..2 {
        let (n, bp, bm, g) = (4 * i, 4 * i + 1, 4 * i + 2, 4 * i + 3);
        let vn = normal(i).dot(qde_pre);
        let vt = tangential(i).dot(qde_pre);
        // w_N = v_N+ ; w_b+ = v_T+ + gamma ; w_b- = -v_T+ + gamma ; w_g = mu N - b+ - b-.
        q[n] = vn;
        q[bp] = vt;
        q[bm] = -vt;
        for k in 0..8 {
            if let Some(d) = direction(k) {
                let response = mass_inv * d;
                m[(n, k)] = normal(i).dot(&response);
                m[(bp, k)] = tangential(i).dot(&response);
                m[(bm, k)] = -tangential(i).dot(&response);
            }
        }
        m[(bp, g)] = 1.0;
        m[(bm, g)] = 1.0;
        m[(g, n)] = mu;
        m[(g, bp)] = -1.0;
        m[(g, bm)] = -1.0;
    }
    let mut solutions = Vec::new();
    for basis in 0u32..256 {
        // Bit k set: z_k is basic (w_k = 0); clear: z_k = 0.
        let mut a = DMatrix::<f64>::zeros(8, 8);
        let mut b = DVector::<f64>::zeros(8);
        for k in 0..8 {
            if basis & (1 << k) != 0 {
                a.set_row(k, &m.row(k));
                b[k] = -q[k];
            } else {
                a[(k, k)] = 1.0;
            }
        }
        let Some(z) = a.lu().solve(&b) else { continue };
        let w = &m * &z + &q;
        let scale = z.amax().max(1.0);
        if z.iter().any(|v| !v.is_finite() || *v < -1e-10 * scale) || w.iter().any(|v| *v < -1e-10 * scale) {
            continue;
        }
        let mut qde_post = *qde_pre;
        for (k, zk) in z.iter().enumerate() {
            if let Some(d) = direction(k) {
                qde_post += mass_inv * d * *zk;
            }
        }
        solutions.push(LcpSolution { qde_post, stance: (z[1] - z[2], z[0]), landing: (z[5] - z[6], z[4]) });
    }
    solutions
}

/// A state with both feet on the ground (symmetric legs), the stance foot at rest (pinned
/// coordinates) and the swing foot coming down, drawn far beyond the gait.
fn random_descending_state(model: &BipedModel, rng: &mut Rng) -> Option<(Vector5, Vector5)> {
    let q1 = rng.uniform(0.05, 0.45);
    let q = Vector3::new(q1, -2.0 * q1, rng.uniform(-1.3, 1.3) + q1);
    let qd = Vector3::new(rng.uniform(-2.0, 3.5), rng.uniform(-8.0, 8.0), rng.uniform(-8.0, 8.0));
    let (qe, qde) = pinned_to_floating(model, &q, &qd, rng.uniform(-1.0, 1.0));
    (foot_velocity(model, &qe, &qde, Foot::Swing)[1] < -1e-6).then_some((qe, qde))
}

/// On random states every impact the crate computes is consistent, and every one of them is a
/// solution of the independently posed LCP when it is inside the friction cone (the sticking laws
/// do not require the cone; their result is then a solution of the infinite-friction problem, see
/// docs/MODEL.md §5). Where the crate had to solve the Coulomb problem, its answer is one of the
/// enumerated solutions; and no enumerated solution leaves the landing foot without an impulse
/// (with the stance foot at rest, the landing foot cannot rebound).
#[test]
fn impacts_agree_with_an_independent_enumeration_of_the_contact_modes() {
    let mut rng = Rng::new(0x5EED_0360);
    let mut counts = std::collections::BTreeMap::<&str, usize>::new();
    for model in [BipedModel::default(), BipedModel { friction: 0.8, ..BipedModel::default() }] {
        for i in 0..3000 {
            let Some((qe, qde)) = random_descending_state(&model, &mut rng) else { continue };
            assert!(foot_position(&model, &qe, Foot::Swing)[1].abs() < 1e-12);
            let out = swing_foot_impact(&model, &qe, &qde).expect("a regular state");
            assert!(out.consistent, "#{i}: unresolved impact {out:?}");
            let solutions = lcp_solutions(&model, &qe, &qde);
            assert!(!solutions.is_empty(), "#{i}: the LCP has no basic solution (q_e {qe:?}, q_e' {qde:?})");
            for s in &solutions {
                assert!(s.landing.1 > 0.0, "#{i}: an LCP solution in which the landing foot rebounds: {s:?}");
            }
            let matches = |s: &LcpSolution| {
                let scale = s.qde_post.amax().max(1.0);
                (s.qde_post - out.qde_post).amax() < 1e-8 * scale
                    && (s.landing.0 - out.landing_impulse.tangential).abs() < 1e-8 * scale
                    && (s.landing.1 - out.landing_impulse.normal).abs() < 1e-8 * scale
                    && (s.stance.0 - out.other_impulse.tangential).abs() < 1e-8 * scale
                    && (s.stance.1 - out.other_impulse.normal).abs() < 1e-8 * scale
            };
            let label = match out.kind {
                ImpactKind::TwoPoint => "two_point",
                ImpactKind::SingleContact => "single_contact",
                ImpactKind::Sliding => "sliding",
            };
            let in_cone = out.in_friction_cone;
            *counts.entry(label).or_default() += 1;
            if out.kind == ImpactKind::Sliding || in_cone {
                assert!(
                    solutions.iter().any(matches),
                    "#{i}: {label} impact (in cone: {in_cone}) {out:?} is none of the LCP's {} solutions {solutions:?}",
                    solutions.len()
                );
            }
            if out.kind == ImpactKind::Sliding {
                // The sticking laws were rejected: the answer has a foot sliding.
                assert!(out.landing_mode.slides() || out.other_mode.slides(), "#{i}: {out:?}");
                assert_ne!(out.landing_mode, ContactMode::Separate);
            }
        }
    }
    eprintln!("impact kinds on random states: {counts:?}");
    // The scan reaches both the sticking laws and the Coulomb problem.
    assert!(counts.get("single_contact").copied().unwrap_or(0) > 100, "{counts:?}");
    assert!(counts.get("sliding").copied().unwrap_or(0) > 100, "{counts:?}");
}

/// The sticking laws come first and are as they were: near the gait (pre-impact states of walking)
/// the impact is the single-contact law, which the LCP also finds when its impulse is in the cone.
#[test]
fn near_the_gait_the_sticking_law_applies_and_is_an_lcp_solution() {
    let sys = Biped::default();
    let model = sys.model();
    let pre = sys.state_on_manifold(1.0, sys.orbit().stance_velocity(1.0));
    let out = swing_foot_impact(model, &pre.qe, &pre.qde).unwrap();
    assert_eq!((out.kind, out.other_mode, out.landing_mode), (ImpactKind::SingleContact, ContactMode::Separate, ContactMode::Stick));
    assert!(out.in_friction_cone);
    let solutions = lcp_solutions(model, &pre.qe, &pre.qde);
    assert!(solutions.iter().any(|s| (s.qde_post - out.qde_post).amax() < 1e-9), "{out:?} vs {solutions:?}");
}
