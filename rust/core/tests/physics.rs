//! Physics invariants of the dynamics, contact and impact models.
//!
//! Every check compares the crate's closed forms against something derived independently in this
//! file: finite differences of positions / mass matrix / potential, point-mass sums written out by
//! hand, or conservation laws. All randomness comes from the crate's seeded generator with fixed seeds.

use nalgebra::{Matrix3, SMatrix, SVector, Vector2, Vector3};
use rand::RngExt;
use thruster_biped_core::physics::contact::{constrained_dynamics, Anchors};
use thruster_biped_core::physics::dynamics::{
    actuation_floating, floating_dynamics, floating_energy, pinned_dynamics, pinned_energy, thrust_load,
};
use thruster_biped_core::physics::impact::{relabel, relabel_joints, swing_foot_impact};
use thruster_biped_core::physics::kinematics::{
    com_acceleration, com_position, foot_bias_acceleration, foot_jacobian, foot_position, foot_velocity, pinned_accel_to_floating,
    pinned_to_floating, restrict_to_pinned, Foot, Matrix5,
};
use thruster_biped_core::sim::integrate::rk4_step;
use thruster_biped_core::{
    ds_interval, seeded_rng, single_support, window_forces, Biped, BipedError, BipedModel, ContactMode, ContactState, ControlParams,
    DsAction, Gait, HipTorque, ImpactKind, Phase, SeededRng, SimSettings, Thruster, Trajectory, Vector5,
};

// ---------------------------------------------------------------------------------------------
// Helpers

/// Test inputs from the crate's seeded generator (reproducible for a given seed).
struct Rng(SeededRng);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(seeded_rng(seed))
    }
    /// Uniform in [a, b).
    fn uniform(&mut self, a: f64, b: f64) -> f64 {
        self.0.random_range(a..b)
    }
    fn vec5(&mut self, lo: [f64; 5], hi: [f64; 5]) -> Vector5 {
        Vector5::from_fn(|i, _| self.uniform(lo[i], hi[i]))
    }
    fn vec3(&mut self, a: f64, b: f64) -> Vector3<f64> {
        Vector3::from_fn(|_, _| self.uniform(a, b))
    }
}

fn random_qe(rng: &mut Rng) -> Vector5 {
    let p = std::f64::consts::PI;
    rng.vec5([-p, -p, -p, -2.0, -1.0], [p, p, p, 2.0, 2.0])
}

fn random_qde(rng: &mut Rng) -> Vector5 {
    rng.vec5([-5.0, -8.0, -8.0, -3.0, -3.0], [5.0, 8.0, 8.0, 3.0, 3.0])
}

/// A model with every parameter moved off its default, and two thrusters of which one is off-axis.
fn odd_model() -> BipedModel {
    BipedModel {
        torso_mass: 0.41,
        hip_mass: 0.17,
        leg_mass: 0.13,
        leg_length: 0.71,
        leg_com: 0.27,
        torso_com: 0.36,
        gravity: 9.3,
        friction: 0.5,
        torque_limit: 7.0,
        thrusters: vec![
            Thruster {
                mount_axial: 0.22,
                mount_normal: 0.07,
                direction: 2.1,
                max_thrust: 40.0,
                bidirectional: true,
                ..Thruster::default()
            },
            Thruster {
                mount_axial: -0.05,
                mount_normal: -0.11,
                direction: -0.6,
                max_thrust: 25.0,
                bidirectional: false,
                ..Thruster::default()
            },
        ],
    }
}

fn models() -> Vec<(&'static str, BipedModel)> {
    vec![("default", BipedModel::default()), ("odd", odd_model())]
}

/// The four point masses written out by hand: (mass, position, velocity).
fn point_masses(model: &BipedModel, qe: &Vector5, qde: &Vector5) -> [(f64, Vector2<f64>, Vector2<f64>); 4] {
    let hip = Vector2::new(qe[3], qe[4]);
    let hip_v = Vector2::new(qde[3], qde[4]);
    let (p1, p2, pt) = (qe[0], qe[0] + qe[1], qe[0] + qe[1] + qe[2]);
    let (w1, w2, wt) = (qde[0], qde[0] + qde[1], qde[0] + qde[1] + qde[2]);
    let lc = model.leg_com;
    let lt = model.torso_com;
    let dir = |a: f64| Vector2::new(a.sin(), a.cos());
    let ddir = |a: f64| Vector2::new(a.cos(), -a.sin());
    [
        (model.hip_mass, hip, hip_v),
        (model.leg_mass, hip - lc * dir(p1), hip_v - lc * ddir(p1) * w1),
        (model.leg_mass, hip - lc * dir(p2), hip_v - lc * ddir(p2) * w2),
        (model.torso_mass, hip + lt * dir(pt), hip_v + lt * ddir(pt) * wt),
    ]
}

fn cross(a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// Angular momentum about `p` (counter-clockwise positive), from the point masses.
fn angular_momentum(model: &BipedModel, qe: &Vector5, qde: &Vector5, p: &Vector2<f64>) -> f64 {
    point_masses(model, qe, qde).iter().map(|(m, r, v)| m * cross(&(r - p), v)).sum()
}

fn linear_momentum(model: &BipedModel, qe: &Vector5, qde: &Vector5) -> Vector2<f64> {
    point_masses(model, qe, qde).iter().map(|(m, _, v)| *m * v).sum()
}

fn unit5(k: usize) -> Vector5 {
    let mut e = Vector5::zeros();
    e[k] = 1.0;
    e
}

fn unit3(k: usize) -> Vector3<f64> {
    let mut e = Vector3::zeros();
    e[k] = 1.0;
    e
}

// ---------------------------------------------------------------------------------------------
// 1. Mass matrices

/// D_e and D_s are symmetric positive definite, and the kinetic/potential energies built on them
/// equal the point-mass sums 1/2 sum m v^2 and g sum m y.
#[test]
fn mass_matrices_symmetric_positive_definite_and_match_point_masses() {
    let mut rng = Rng::new(0x5EED_0001);
    for (name, model) in models() {
        let mt = model.total_mass();
        for i in 0..200 {
            let qe = random_qe(&mut rng);
            let qde = random_qde(&mut rng);
            let d = floating_dynamics(&model, &qe, &qde).mass;
            let asym = (d - d.transpose()).amax();
            assert!(asym <= 1e-14 * d.amax(), "{name} #{i}: floating D not symmetric ({asym:e})");
            let eig = d.symmetric_eigenvalues();
            // Smallest eigenvalue is bounded below by the geometry (no configuration makes a mass
            // motionless for a non-zero velocity); 1e-4 is far below what the defaults give (~1e-2).
            assert!(eig.min() > 1e-4, "{name} #{i}: floating D eigenvalues {eig:?}");
            assert!(d.cholesky().is_some(), "{name} #{i}: floating D Cholesky failed");

            let (kin, pot) = floating_energy(&model, &qe, &qde);
            let pm = point_masses(&model, &qe, &qde);
            let kin_ref: f64 = pm.iter().map(|(m, _, v)| 0.5 * m * v.norm_squared()).sum();
            let pot_ref: f64 = pm.iter().map(|(m, r, _)| m * model.gravity * r[1]).sum();
            assert!((kin - kin_ref).abs() <= 1e-12 * kin_ref.max(1.0), "{name} #{i}: floating kinetic {kin} vs {kin_ref}");
            assert!((pot - pot_ref).abs() <= 1e-12 * (mt * model.gravity), "{name} #{i}: floating potential {pot} vs {pot_ref}");
            let com: Vector2<f64> = pm.iter().map(|(m, r, _)| *m * r).sum::<Vector2<f64>>() / mt;
            assert!((com_position(&model, &qe) - com).amax() <= 1e-13, "{name} #{i}: com_position");

            let q = qe.fixed_rows::<3>(0).into_owned();
            let qd = qde.fixed_rows::<3>(0).into_owned();
            let ds = pinned_dynamics(&model, &q, &qd).mass;
            assert!((ds - ds.transpose()).amax() <= 1e-14 * ds.amax(), "{name} #{i}: pinned D not symmetric");
            let eig = ds.symmetric_eigenvalues();
            assert!(eig.min() > 1e-4, "{name} #{i}: pinned D eigenvalues {eig:?}");
            assert!(ds.cholesky().is_some(), "{name} #{i}: pinned D Cholesky failed");

            // Pinned energies = point-mass energies of the same motion with the stance foot at rest at (0.3, 0).
            let (qe_p, qde_p) = pinned_to_floating(&model, &q, &qd, 0.3);
            let (kin_s, pot_s) = pinned_energy(&model, &q, &qd);
            let pm = point_masses(&model, &qe_p, &qde_p);
            let kin_ref: f64 = pm.iter().map(|(m, _, v)| 0.5 * m * v.norm_squared()).sum();
            let pot_ref: f64 = pm.iter().map(|(m, r, _)| m * model.gravity * r[1]).sum();
            assert!((kin_s - kin_ref).abs() <= 1e-12 * kin_ref.max(1.0), "{name} #{i}: pinned kinetic {kin_s} vs {kin_ref}");
            assert!((pot_s - pot_ref).abs() <= 1e-12 * (mt * model.gravity), "{name} #{i}: pinned potential {pot_s} vs {pot_ref}");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// 2. Bias forces from the Lagrangian

/// `C(q, q') q' + G(q)` from Christoffel symbols of finite-differenced `D(q)` and the
/// finite-differenced potential.
fn lagrangian_bias<const N: usize>(
    q: &SVector<f64, N>,
    qd: &SVector<f64, N>,
    mass: impl Fn(&SVector<f64, N>) -> SMatrix<f64, N, N>,
    potential: impl Fn(&SVector<f64, N>) -> f64,
) -> SVector<f64, N> {
    let eps = 1e-5;
    let dd: Vec<SMatrix<f64, N, N>> = (0..N)
        .map(|k| {
            let mut e = SVector::<f64, N>::zeros();
            e[k] = eps;
            (mass(&(q + e)) - mass(&(q - e))) / (2.0 * eps)
        })
        .collect();
    let mut h = SVector::<f64, N>::zeros();
    for i in 0..N {
        let mut c = 0.0;
        for j in 0..N {
            for k in 0..N {
                c += (dd[k][(i, j)] - 0.5 * dd[i][(j, k)]) * qd[j] * qd[k];
            }
        }
        let mut e = SVector::<f64, N>::zeros();
        e[i] = eps;
        let g = (potential(&(q + e)) - potential(&(q - e))) / (2.0 * eps);
        h[i] = c + g;
    }
    h
}

#[test]
fn bias_matches_lagrangian_finite_differences() {
    let mut rng = Rng::new(0x5EED_0002);
    for (name, model) in models() {
        let mut worst_f: f64 = 0.0;
        let mut worst_p: f64 = 0.0;
        for i in 0..100 {
            let qe = random_qe(&mut rng);
            let qde = random_qde(&mut rng);
            let zero5 = Vector5::zeros();
            let reference =
                lagrangian_bias(&qe, &qde, |q| floating_dynamics(&model, q, &zero5).mass, |q| floating_energy(&model, q, &zero5).1);
            let bias = floating_dynamics(&model, &qe, &qde).bias;
            let scale = reference.amax().max(1.0);
            let err = (bias - reference).amax() / scale;
            worst_f = worst_f.max(err);
            assert!(err < 1e-8, "{name} #{i}: floating bias {bias:?} vs Lagrangian {reference:?} (rel {err:e})");

            let q = qe.fixed_rows::<3>(0).into_owned();
            let qd = qde.fixed_rows::<3>(0).into_owned();
            let zero3 = Vector3::zeros();
            let reference = lagrangian_bias(&q, &qd, |q| pinned_dynamics(&model, q, &zero3).mass, |q| pinned_energy(&model, q, &zero3).1);
            let bias = pinned_dynamics(&model, &q, &qd).bias;
            let err = (bias - reference).amax() / reference.amax().max(1.0);
            worst_p = worst_p.max(err);
            assert!(err < 1e-8, "{name} #{i}: pinned bias {bias:?} vs Lagrangian {reference:?} (rel {err:e})");
        }
        eprintln!("{name}: worst relative bias error floating {worst_f:e}, pinned {worst_p:e}");
    }
}

// ---------------------------------------------------------------------------------------------
// 3. The pinned model is the floating one restricted to p_stance = const

#[test]
fn pinned_model_is_restriction_of_floating_model() {
    let mut rng = Rng::new(0x5EED_0003);
    let eps = 1e-6;
    for (name, model) in models() {
        for i in 0..100 {
            let q = rng.vec3(-1.5, 1.5);
            let qd = rng.vec3(-6.0, 6.0);
            let anchor = rng.uniform(-1.0, 1.0);
            let (qe, qde) = pinned_to_floating(&model, &q, &qd, anchor);
            // The stance foot is at (anchor, 0) and at rest.
            assert!((foot_position(&model, &qe, Foot::Stance) - Vector2::new(anchor, 0.0)).amax() < 1e-15);
            assert!(foot_velocity(&model, &qe, &qde, Foot::Stance).amax() < 1e-14);
            // E = d q_e / d q by central differences of pinned_to_floating.
            let mut e = SMatrix::<f64, 5, 3>::zeros();
            for k in 0..3 {
                let d = unit3(k) * eps;
                let plus = pinned_to_floating(&model, &(q + d), &qd, anchor).0;
                let minus = pinned_to_floating(&model, &(q - d), &qd, anchor).0;
                e.set_column(k, &((plus - minus) / (2.0 * eps)));
            }
            assert!((e * qd - qde).amax() < 1e-8, "{name} #{i}: q_e' != E q'");
            // E' q' = d/dt (E(q) q') with q'' = 0: differentiate the velocity map along q'.
            let edot_qd = (pinned_to_floating(&model, &(q + eps * qd), &qd, anchor).1
                - pinned_to_floating(&model, &(q - eps * qd), &qd, anchor).1)
                / (2.0 * eps);
            let fd = floating_dynamics(&model, &qe, &qde);
            let pd = pinned_dynamics(&model, &q, &qd);
            let ds = e.transpose() * fd.mass * e;
            let hs = e.transpose() * (fd.mass * edot_qd + fd.bias);
            let err_d = (ds - pd.mass).amax() / pd.mass.amax();
            let err_h = (hs - pd.bias).amax() / pd.bias.amax().max(1.0);
            assert!(err_d < 1e-8, "{name} #{i}: D_s {:?} vs E^T D_e E {:?}", pd.mass, ds);
            assert!(err_h < 1e-7, "{name} #{i}: H_s {:?} vs E^T(D_e E' q' + H_e) {:?} (rel {err_h:e})", pd.bias, hs);
            // The helpers built on E agree with it.
            let qdd = rng.vec3(-20.0, 20.0);
            let qdde = pinned_accel_to_floating(&model, &q, &qd, &qdd);
            assert!((qdde - (e * qdd + edot_qd)).amax() < 1e-6, "{name} #{i}: pinned_accel_to_floating");
            let generalized = rng.vec5([-10.0; 5], [10.0; 5]);
            let restricted = restrict_to_pinned(&model, q[0], &generalized);
            assert!((restricted - e.transpose() * generalized).amax() < 1e-8, "{name} #{i}: restrict_to_pinned");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// 4. Jacobians and thrust loads

#[test]
fn foot_jacobians_bias_accelerations_and_thrust_loads_match_finite_differences() {
    let mut rng = Rng::new(0x5EED_0004);
    let eps = 1e-6;
    for (name, model) in models() {
        for i in 0..100 {
            let qe = random_qe(&mut rng);
            let qde = random_qde(&mut rng);
            for foot in [Foot::Stance, Foot::Swing] {
                let j = foot_jacobian(&model, &qe, foot);
                let mut fd = SMatrix::<f64, 2, 5>::zeros();
                for k in 0..5 {
                    let d = unit5(k) * eps;
                    fd.set_column(k, &((foot_position(&model, &(qe + d), foot) - foot_position(&model, &(qe - d), foot)) / (2.0 * eps)));
                }
                assert!((j - fd).amax() < 1e-8, "{name} #{i} {foot:?}: Jacobian {j:?} vs FD {fd:?}");
                assert!((foot_velocity(&model, &qe, &qde, foot) - j * qde).amax() < 1e-14);
                // J' q' = d/dt (J(q) q') at fixed q', differentiated along q'.
                let jdot_qd = (foot_jacobian(&model, &(qe + eps * qde), foot) * qde - foot_jacobian(&model, &(qe - eps * qde), foot) * qde)
                    / (2.0 * eps);
                let bias = foot_bias_acceleration(&model, &qe, &qde, foot);
                assert!((bias - jdot_qd).amax() < 1e-6 * jdot_qd.amax().max(1.0), "{name} #{i} {foot:?}: J'q' {bias:?} vs FD {jdot_qd:?}");
            }

            // com_acceleration = second derivative of com_position along q(t) = q + q' t + q'' t^2 / 2.
            let qdde = rng.vec5([-30.0; 5], [30.0; 5]);
            let h = 1e-4;
            let at = |t: f64| com_position(&model, &(qe + qde * t + qdde * (0.5 * t * t)));
            let fd_acc = (at(h) - 2.0 * at(0.0) + at(-h)) / (h * h);
            let acc = com_acceleration(&model, &qe, &qde, &qdde);
            assert!((acc - fd_acc).amax() < 1e-5 * acc.amax().max(1.0), "{name} #{i}: com acceleration {acc:?} vs FD {fd_acc:?}");

            // Thrust: generalized force = sum J_r^T F with the mount-point Jacobian by finite differences.
            let thrust: Vec<f64> = model.thrusters.iter().map(|_| rng.uniform(-50.0, 50.0)).collect();
            let load = thrust_load(&model, &qe, &thrust);
            let mut generalized = Vector5::zeros();
            let mut force_sum = Vector2::zeros();
            for (t, &mag) in model.thrusters.iter().zip(&thrust) {
                let mount = |qe: &Vector5| {
                    let phi = qe[0] + qe[1] + qe[2];
                    let axis = Vector2::new(phi.sin(), phi.cos());
                    let normal = Vector2::new(phi.cos(), -phi.sin());
                    Vector2::new(qe[3], qe[4]) + t.mount_axial * axis + t.mount_normal * normal
                };
                let mut jr = SMatrix::<f64, 2, 5>::zeros();
                for k in 0..5 {
                    let d = unit5(k) * eps;
                    jr.set_column(k, &((mount(&(qe + d)) - mount(&(qe - d))) / (2.0 * eps)));
                }
                // World direction: torso angle plus the thruster's angle, both clockwise from vertical.
                let a = qe[0] + qe[1] + qe[2] + t.direction;
                let f = mag * Vector2::new(a.sin(), a.cos());
                generalized += jr.transpose() * f;
                force_sum += f;
            }
            assert!((load.force - force_sum).amax() < 1e-12, "{name} #{i}: thrust force {:?} vs {force_sum:?}", load.force);
            assert!(
                (load.generalized - generalized).amax() < 1e-7,
                "{name} #{i}: thrust generalized {:?} vs J^T F {generalized:?}",
                load.generalized
            );
        }
    }
    // The default thruster pushes along the torso towards the hip and passes through the hip: no
    // moment about the hip, whatever the configuration.
    let model = BipedModel::default();
    let qe = Vector5::new(0.1, -0.3, -0.25, 0.0, 0.6);
    let load = thrust_load(&model, &qe, &[30.0]);
    let phi = qe[0] + qe[1] + qe[2];
    assert!((load.force + 30.0 * Vector2::new(phi.sin(), phi.cos())).amax() < 1e-12);
    assert!(load.generalized.fixed_rows::<3>(0).amax() < 1e-12, "axial thrust makes a joint moment: {:?}", load.generalized);
}

// ---------------------------------------------------------------------------------------------
// 5. Passive energy conservation and RK4 order

/// Integrates `x' = f(x)` over `[0, t_end]` with `rk4_step` at step `h`.
fn integrate<const N: usize>(
    x0: &SVector<f64, N>,
    h: f64,
    t_end: f64,
    f: impl Fn(&SVector<f64, N>) -> Result<SVector<f64, N>, BipedError>,
) -> SVector<f64, N> {
    let n = (t_end / h).round() as usize;
    assert!((n as f64 * h - t_end).abs() < 1e-12);
    let mut x = *x0;
    for _ in 0..n {
        x = rk4_step(&x, h, &f).expect("passive dynamics are regular");
    }
    x
}

/// Relative energy drifts and final-state errors (against a run at h/32) for the steps h, h/2,
/// h/4, and the two error ratios.
fn convergence<const N: usize>(
    x0: &SVector<f64, N>,
    h: f64,
    t_end: f64,
    f: impl Fn(&SVector<f64, N>) -> Result<SVector<f64, N>, BipedError>,
    energy: impl Fn(&SVector<f64, N>) -> f64,
) -> ([f64; 3], [f64; 3], [f64; 2]) {
    let reference = integrate(x0, h / 32.0, t_end, &f);
    let e0 = energy(x0);
    let runs: Vec<SVector<f64, N>> = [h, h / 2.0, h / 4.0].iter().map(|&hh| integrate(x0, hh, t_end, &f)).collect();
    let errors = [0, 1, 2].map(|k| (runs[k] - reference).amax());
    let drifts = [0, 1, 2].map(|k| (energy(&runs[k]) - e0).abs() / e0.abs().max(1e-300));
    (drifts, errors, [errors[0] / errors[1], errors[1] / errors[2]])
}

#[test]
fn passive_flight_conserves_energy_with_fourth_order_convergence() {
    let model = BipedModel::default();
    let settings = SimSettings::default();
    let rhs = |x: &SVector<f64, 10>| -> Result<SVector<f64, 10>, BipedError> {
        let qe: Vector5 = x.fixed_rows::<5>(0).into_owned();
        let qde: Vector5 = x.fixed_rows::<5>(5).into_owned();
        let m = constrained_dynamics(
            &model,
            &qe,
            &qde,
            &Vector5::zeros(),
            ContactState::FLIGHT,
            &Anchors::default(),
            settings.contact_time_constant,
        )?;
        assert!(m.forces.stance.is_none() && m.forces.swing.is_none());
        let mut dx = SVector::<f64, 10>::zeros();
        dx.fixed_rows_mut::<5>(0).copy_from(&qde);
        dx.fixed_rows_mut::<5>(5).copy_from(&m.qdd);
        Ok(dx)
    };
    let energy = |x: &SVector<f64, 10>| {
        let (k, p) = floating_energy(&model, &x.fixed_rows::<5>(0).into_owned(), &x.fixed_rows::<5>(5).into_owned());
        k + p
    };
    // Tumbling flight: legs scissoring, torso spinning, hip thrown up and forward.
    let x0 = SVector::<f64, 10>::from_column_slice(&[0.2, -0.4, -0.3, 0.0, 0.7, 2.0, -4.0, 3.0, 1.0, 3.0]);
    let (drifts, errors, ratios) = convergence(&x0, 8e-3, 2.0, rhs, energy);
    eprintln!("flight: relative energy drifts {drifts:?}, errors {errors:?}, ratios {ratios:?}");
    assert!(drifts[0] < 1e-9 && drifts[2] < 1e-11, "flight energy drifts {drifts:?}");
    assert!(errors[2] > 1e-11, "errors too close to round-off to measure the order: {errors:?}");
    for r in ratios {
        assert!((10.0..=24.0).contains(&r), "flight RK4 error ratio {r} (errors {errors:?})");
    }
    // Free flight: the centre of mass follows the parabola exactly (up to the integration error).
    let x = integrate(&x0, 1e-3, 2.0, rhs);
    let qe0: Vector5 = x0.fixed_rows::<5>(0).into_owned();
    let qde0: Vector5 = x0.fixed_rows::<5>(5).into_owned();
    let v0 = linear_momentum(&model, &qe0, &qde0) / model.total_mass();
    let expected = com_position(&model, &qe0) + 2.0 * v0 + Vector2::new(0.0, -0.5 * model.gravity * 4.0);
    let got = com_position(&model, &x.fixed_rows::<5>(0).into_owned());
    assert!((got - expected).amax() < 1e-8, "com {got:?} vs ballistic {expected:?}");
}

#[test]
fn passive_pinned_single_support_conserves_energy_with_fourth_order_convergence() {
    let model = BipedModel::default();
    let rhs = |x: &SVector<f64, 6>| -> Result<SVector<f64, 6>, BipedError> {
        let q = Vector3::new(x[0], x[1], x[2]);
        let qd = Vector3::new(x[3], x[4], x[5]);
        let d = pinned_dynamics(&model, &q, &qd);
        let qdd = d.mass.cholesky().ok_or(BipedError::Singular { what: "test" })?.solve(&(-d.bias));
        Ok(SVector::<f64, 6>::new(qd[0], qd[1], qd[2], qdd[0], qdd[1], qdd[2]))
    };
    let energy = |x: &SVector<f64, 6>| {
        let (k, p) = pinned_energy(&model, &Vector3::new(x[0], x[1], x[2]), &Vector3::new(x[3], x[4], x[5]));
        k + p
    };
    // Limp robot toppling forward over its stance foot (no ground: it swings through).
    let x0 = SVector::<f64, 6>::new(0.15, -0.3, -0.5, 1.5, -2.0, 3.0);
    let (drifts, errors, ratios) = convergence(&x0, 8e-3, 2.0, rhs, energy);
    eprintln!("pinned: relative energy drifts {drifts:?}, errors {errors:?}, ratios {ratios:?}");
    assert!(drifts[0] < 1e-3 && drifts[2] < 1e-5, "pinned energy drifts {drifts:?}");
    assert!(drifts[0] > drifts[1] && drifts[1] > drifts[2], "energy drift must shrink with the step: {drifts:?}");
    assert!(errors[2] > 1e-11, "errors too close to round-off to measure the order: {errors:?}");
    for r in ratios {
        assert!((10.0..=24.0).contains(&r), "pinned RK4 error ratio {r} (errors {errors:?})");
    }
}

// ---------------------------------------------------------------------------------------------
// 6. Newton's law on the ground forces

#[test]
fn ground_forces_satisfy_newtons_law_and_the_contact_law() {
    let mut rng = Rng::new(0x5EED_0006);
    let tau = SimSettings::default().contact_time_constant;
    for (name, model) in models() {
        let mt = model.total_mass();
        let mut worst: f64 = 0.0;
        for i in 0..400 {
            let contacts = if i % 2 == 0 { ContactState::STANCE } else { ContactState::BOTH };
            // Half the states are physical (feet on the ground, stance foot at rest; for BOTH,
            // symmetric legs at rest with only the torso moving, the one motion pinned feet allow),
            // half are arbitrary floating states.
            let (qe, qde) = if i % 4 < 2 {
                let q1 = rng.uniform(-0.5, 0.5);
                let (q1, q1d, q2, q2d) = if contacts.swing {
                    let q1 = if q1.abs() < 0.05 { 0.05f64.copysign(q1) } else { q1 };
                    (q1, 0.0, -2.0 * q1, 0.0)
                } else {
                    (q1, rng.uniform(-3.0, 3.0), rng.uniform(-1.0, 1.0), rng.uniform(-5.0, 5.0))
                };
                let q = Vector3::new(q1, q2, rng.uniform(-1.0, 1.0));
                let qd = Vector3::new(q1d, q2d, rng.uniform(-5.0, 5.0));
                let (qe, qde) = pinned_to_floating(&model, &q, &qd, rng.uniform(-1.0, 1.0));
                if contacts.swing {
                    assert!(foot_position(&model, &qe, Foot::Swing)[1].abs() < 1e-12);
                    assert!(foot_velocity(&model, &qe, &qde, Foot::Swing).amax() < 1e-12);
                }
                (qe, qde)
            } else {
                let mut qe = random_qe(&mut rng);
                if qe[1].abs() < 0.1 {
                    qe[1] = 0.1f64.copysign(qe[1]); // keep the feet apart: J of both feet full rank
                }
                (qe, random_qde(&mut rng))
            };
            let thrust: Vec<f64> = model.thrusters.iter().map(|_| rng.uniform(-60.0, 60.0)).collect();
            let u = Vector2::new(rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0));
            let load = thrust_load(&model, &qe, &thrust);
            let generalized = actuation_floating() * u + load.generalized;
            let anchors =
                Anchors { stance: foot_position(&model, &qe, Foot::Stance)[0], swing: foot_position(&model, &qe, Foot::Swing)[0] };
            let motion = constrained_dynamics(&model, &qe, &qde, &generalized, contacts, &anchors, tau)
                .unwrap_or_else(|e| panic!("{name} #{i}: {e}"));
            assert_eq!(motion.forces.stance.is_some(), contacts.stance);
            assert_eq!(motion.forces.swing.is_some(), contacts.swing);
            let ground = motion.forces.total();
            let lhs = ground + Vector2::new(0.0, -mt * model.gravity) + load.force;
            let rhs = mt * com_acceleration(&model, &qe, &qde, &motion.qdd);
            let scale = ground.amax().max(mt * model.gravity).max(load.force.amax());
            let err = (lhs - rhs).amax() / scale;
            worst = worst.max(err);
            assert!(err < 1e-9, "{name} #{i} {contacts:?}: sum F = {lhs:?}, M a_com = {rhs:?} (rel {err:e})");

            // Equations of motion residual D q'' + H = Q + J^T lambda, and the Baumgarte law for
            // each held foot: p'' = -(2/tau) p' - (p - anchor)/tau^2.
            let fd = floating_dynamics(&model, &qe, &qde);
            let mut jt_lambda = Vector5::zeros();
            for (foot, f, anchor) in
                [(Foot::Stance, motion.forces.stance, anchors.stance), (Foot::Swing, motion.forces.swing, anchors.swing)]
            {
                let Some(f) = f else { continue };
                let j = foot_jacobian(&model, &qe, foot);
                jt_lambda += j.transpose() * Vector2::new(f.tangential, f.normal);
                let acc = j * motion.qdd + foot_bias_acceleration(&model, &qe, &qde, foot);
                let p = foot_position(&model, &qe, foot);
                let want = -(2.0 / tau) * (j * qde) - (p - Vector2::new(anchor, 0.0)) / (tau * tau);
                assert!(
                    (acc - want).amax() < 1e-8 * want.amax().max(1.0),
                    "{name} #{i} {foot:?}: foot acceleration {acc:?} vs Baumgarte {want:?}"
                );
            }
            let residual = fd.mass * motion.qdd + fd.bias - generalized - jt_lambda;
            assert!(residual.amax() < 1e-9 * scale, "{name} #{i}: EOM residual {residual:?}");
        }
        eprintln!("{name}: worst relative Newton residual {worst:e}");
    }
}

/// With the stance foot exactly at its anchor and at rest (Baumgarte terms zero), the floating KKT
/// model with the stance contact and the pinned model are the same dynamics: same accelerations
/// (through E q'' + E' q'), and the KKT multiplier equals the pinned model's ground force from
/// Newton's law. This ties the DS-window model to the single-support model.
#[test]
fn stance_contact_kkt_equals_pinned_dynamics() {
    let mut rng = Rng::new(0x5EED_0061);
    let tau = SimSettings::default().contact_time_constant;
    for (name, model) in models() {
        let mt = model.total_mass();
        for i in 0..200 {
            let q = Vector3::new(rng.uniform(-0.6, 0.6), rng.uniform(-1.2, 1.2), rng.uniform(-1.2, 1.2));
            let qd = rng.vec3(-4.0, 4.0);
            let anchor = rng.uniform(-1.0, 1.0);
            let (qe, qde) = pinned_to_floating(&model, &q, &qd, anchor);
            let u = Vector2::new(rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0));
            let thrust: Vec<f64> = model.thrusters.iter().map(|_| rng.uniform(-40.0, 40.0)).collect();
            let load = thrust_load(&model, &qe, &thrust);
            let generalized = actuation_floating() * u + load.generalized;
            let anchors = Anchors { stance: anchor, swing: 0.0 };
            let kkt = constrained_dynamics(&model, &qe, &qde, &generalized, ContactState::STANCE, &anchors, tau).unwrap();
            let pd = pinned_dynamics(&model, &q, &qd);
            let applied = Vector3::new(0.0, u[0], u[1]) + restrict_to_pinned(&model, q[0], &load.generalized);
            let qdd = pd.mass.cholesky().unwrap().solve(&(applied - pd.bias));
            let qdde = pinned_accel_to_floating(&model, &q, &qd, &qdd);
            let scale = qdde.amax().max(1.0);
            assert!((kkt.qdd - qdde).amax() < 1e-9 * scale, "{name} #{i}: KKT q'' {:?} vs pinned {:?}", kkt.qdd, qdde);
            let f = mt * (com_acceleration(&model, &qe, &qde, &qdde) + Vector2::new(0.0, model.gravity)) - load.force;
            let g = kkt.forces.stance.unwrap();
            let err = (Vector2::new(g.tangential, g.normal) - f).amax();
            assert!(err < 1e-9 * f.amax().max(1.0), "{name} #{i}: KKT force {g:?} vs pinned Newton {f:?}");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// 7. Impacts and relabelling

/// Checks shared by every impact: the kept feet stop, linear momentum changes by the impulses and
/// angular momentum about the landing foot changes by the moment of the other impulse only.
fn check_impact_laws(model: &BipedModel, qe: &Vector5, qde_pre: &Vector5, label: &str) -> thruster_biped_core::ImpactOutcome {
    let out = swing_foot_impact(model, qe, qde_pre).expect("impact");
    let post = out.qde_post;
    let p_land = foot_position(model, qe, Foot::Swing);
    let p_stance = foot_position(model, qe, Foot::Stance);
    let other = Vector2::new(out.other_impulse.tangential, out.other_impulse.normal);
    let landing = Vector2::new(out.landing_impulse.tangential, out.landing_impulse.normal);
    match out.kind {
        ImpactKind::TwoPoint => {
            assert_eq!((out.other_mode, out.landing_mode), (ContactMode::Stick, ContactMode::Stick));
            assert!(out.rejected_pull.is_none());
        }
        ImpactKind::SingleContact => {
            assert_eq!((out.other_mode, out.landing_mode), (ContactMode::Separate, ContactMode::Stick));
        }
        ImpactKind::Sliding => {
            assert!(out.consistent && (out.other_mode.slides() || out.landing_mode.slides()), "{label}: {out:?}");
        }
    }
    // Each foot does what its mode says.
    let mu = model.friction;
    for (foot, mode, impulse) in [(Foot::Swing, out.landing_mode, landing), (Foot::Stance, out.other_mode, other)] {
        let v = foot_velocity(model, qe, &post, foot);
        let scale = impulse.amax().max(1.0);
        match mode {
            ContactMode::Stick => assert!(v.amax() < 1e-12, "{label}: sticking {foot:?} foot moves after the impact: {v:?}"),
            ContactMode::SlideForward | ContactMode::SlideBackward => {
                let s = if mode == ContactMode::SlideForward { 1.0 } else { -1.0 };
                assert!(v[1].abs() < 1e-12, "{label}: sliding {foot:?} foot leaves the ground: {v:?}");
                assert!(s * v[0] >= -1e-9, "{label}: {foot:?} foot slides against its mode {mode:?}: {v:?}");
                assert!(impulse[1] >= -1e-12, "{label}: sliding {foot:?} foot pulled: {impulse:?}");
                assert!(
                    (impulse[0] + s * mu * impulse[1]).abs() < 1e-12 * scale,
                    "{label}: {foot:?} impulse off the cone edge {impulse:?}"
                );
            }
            ContactMode::Separate => {
                assert_eq!(impulse, Vector2::zeros(), "{label}: separating {foot:?} foot with an impulse");
            }
        }
    }
    let dp = linear_momentum(model, qe, &post) - linear_momentum(model, qe, qde_pre);
    assert!((dp - (landing + other)).amax() < 1e-12, "{label}: momentum change {dp:?} vs impulses {:?}", landing + other);
    let dh = angular_momentum(model, qe, &post, &p_land) - angular_momentum(model, qe, qde_pre, &p_land);
    let moment = cross(&(p_stance - p_land), &other);
    assert!((dh - moment).abs() < 1e-12, "{label}: angular momentum change about the landing foot {dh:e} vs {moment:e}");
    // The impact is the generalized-momentum jump D (q'+ - q'-) = J^T Lambda.
    let d: Matrix5 = floating_dynamics(model, qe, qde_pre).mass;
    let jump = d * (post - qde_pre)
        - foot_jacobian(model, qe, Foot::Swing).transpose() * landing
        - foot_jacobian(model, qe, Foot::Stance).transpose() * other;
    assert!(jump.amax() < 1e-12, "{label}: D dq' - J^T Lambda = {jump:?}");
    // A plastic impact dissipates exactly the kinetic energy of the velocity jump (Carnot).
    let (k_pre, _) = floating_energy(model, qe, qde_pre);
    let (k_post, _) = floating_energy(model, qe, &post);
    let dv = post - qde_pre;
    let carnot = 0.5 * dv.dot(&(d * dv));
    assert!(k_post <= k_pre + 1e-15, "{label}: the impact created energy: {k_pre} -> {k_post}");
    if out.kind == ImpactKind::Sliding {
        // Sliding dissipates the friction work on top: -sum T v_T+ >= 0 per sliding foot.
        assert!(k_pre - k_post >= carnot - 1e-12, "{label}: energy loss {} below Carnot {carnot}", k_pre - k_post);
    } else {
        assert!((k_pre - k_post - carnot).abs() < 1e-12, "{label}: energy loss {} vs Carnot {carnot}", k_pre - k_post);
    }
    out
}

#[test]
fn nominal_impact_is_single_contact_and_conserves_angular_momentum_about_the_landing_foot() {
    let sys = Biped::default();
    let model = &sys.model();
    let pre = sys.state_on_manifold(1.0, sys.orbit().stance_velocity(1.0));
    // Both feet are on the ground at theta = 1 and the stance foot is at rest.
    assert!(foot_position(model, &pre.qe, Foot::Swing)[1].abs() < 1e-12);
    assert!(foot_velocity(model, &pre.qe, &pre.qde, Foot::Stance).amax() < 1e-14);
    assert!(foot_velocity(model, &pre.qe, &pre.qde, Foot::Swing)[1] < 0.0, "swing foot must come down");
    let out = check_impact_laws(model, &pre.qe, &pre.qde, "nominal");
    assert_eq!(out.kind, ImpactKind::SingleContact);
    let pull = out.rejected_pull.expect("the two-point impact was rejected");
    eprintln!(
        "nominal impact: rejected pull {pull} N s, landing impulse {:?}, rear foot velocity after {:?}",
        out.landing_impulse,
        foot_velocity(model, &pre.qe, &out.qde_post, Foot::Stance)
    );
    assert!(pull < -0.05, "rejected two-point normal impulse {pull} should be clearly pulling");
    assert!(out.landing_impulse.normal > 0.0, "landing normal impulse {:?}", out.landing_impulse);
    // Consistency of the separation: the rear foot leaves the ground upward (physics-findings 3).
    let rear_v = foot_velocity(model, &pre.qe, &out.qde_post, Foot::Stance);
    assert!(rear_v[1] > 0.05, "rear foot after a single-contact impact must move up, got {rear_v:?}");
    // Angular momentum about the landing foot is conserved (the only impulse acts there).
    let p = foot_position(model, &pre.qe, Foot::Swing);
    let h_pre = angular_momentum(model, &pre.qe, &pre.qde, &p);
    let h_post = angular_momentum(model, &pre.qe, &out.qde_post, &p);
    assert!((h_pre - h_post).abs() < 1e-12 * h_pre.abs().max(1.0), "H about landing foot {h_pre} -> {h_post}");
    assert!(h_pre.abs() > 0.01, "a walking robot carries angular momentum about the landing foot, got {h_pre}");
}

#[test]
fn constructed_two_point_impacts_have_pushing_impulses_at_both_feet() {
    let model = BipedModel::default();
    // Construction: both feet on the ground (symmetric legs, q2 = -2 q1) and the whole robot
    // dropping straight down at 1 m/s (every point moves down, both feet included), so both feet
    // are driven into the ground. With pinned feet the legs form a rigid triangle and only the
    // torso can rotate about the hip (physics-findings 2); the torso's impulse on the hip acts along
    // the torso, so a torso leaning back pushes the hip forward, which loads the front (landing) leg
    // and unloads the rear one. With a moderate lean both feet still push.
    //
    // (a) Upright torso: the problem is mirror-symmetric about the vertical through the hip, every
    // mass moves straight down, so everything stops, the normal impulses are equal and together
    // carry the whole momentum M * 1 m/s, and the tangential ones cancel.
    let q = Vector3::new(0.2, -0.4, 0.2);
    let (qe, _) = pinned_to_floating(&model, &q, &Vector3::zeros(), 0.0);
    let qde = Vector5::new(0.0, 0.0, 0.0, 0.0, -1.0);
    assert!(foot_position(&model, &qe, Foot::Swing)[1].abs() < 1e-12);
    let out = check_impact_laws(&model, &qe, &qde, "symmetric drop");
    eprintln!("symmetric drop: stance {:?}, landing {:?}", out.other_impulse, out.landing_impulse);
    assert_eq!(out.kind, ImpactKind::TwoPoint);
    assert!(out.qde_post.amax() < 1e-12, "a symmetric drop must stop everything: {:?}", out.qde_post);
    let half = 0.5 * model.total_mass();
    assert!((out.other_impulse.normal - half).abs() < 1e-12 && (out.landing_impulse.normal - half).abs() < 1e-12);
    assert!((out.other_impulse.tangential + out.landing_impulse.tangential).abs() < 1e-12);
    assert!(out.other_impulse.tangential > 0.0, "the rear foot is pushed backward, so the ground pushes it forward");

    // (b) Torso leaning back 0.2 rad, plus a forward roll of the stance leg with the swing leg
    // mirroring it (the stance foot still moves down).
    let q = Vector3::new(0.2, -0.4, 0.0);
    let (qe, _) = pinned_to_floating(&model, &q, &Vector3::zeros(), 0.0);
    let qde = Vector5::new(0.3, -0.6, 0.0, 0.0, -1.0);
    assert!(foot_position(&model, &qe, Foot::Swing)[1].abs() < 1e-12);
    assert!(foot_velocity(&model, &qe, &qde, Foot::Stance)[1] < -0.5 && foot_velocity(&model, &qe, &qde, Foot::Swing)[1] < -0.5);
    let out = check_impact_laws(&model, &qe, &qde, "leaning drop");
    eprintln!("leaning drop: stance {:?}, landing {:?}, post {:?}", out.other_impulse, out.landing_impulse, out.qde_post);
    assert_eq!(out.kind, ImpactKind::TwoPoint);
    assert!(out.other_impulse.normal > 0.1 && out.landing_impulse.normal > out.other_impulse.normal);
    // Pinned feet leave only torso rotation free (physics-findings 2): legs and hip stop.
    for k in [0, 1, 3, 4] {
        assert!(out.qde_post[k].abs() < 1e-12, "coordinate {k} still moves after a two-point impact: {:?}", out.qde_post);
    }
    assert!(out.qde_post[2].abs() > 0.1, "the torso keeps rotating");

    // (c) Leaning far back (-0.85 rad, the gait's lean at theta = 0), the same drop pulls on the rear
    // foot, and without it the rear foot would go on into the ground: neither sticking law holds,
    // and in the Coulomb problem's solution a foot slides.
    let q = Vector3::new(0.2, -0.4, -0.65);
    let (qe, _) = pinned_to_floating(&model, &q, &Vector3::zeros(), 0.0);
    let out = check_impact_laws(&model, &qe, &Vector5::new(0.0, 0.0, 0.0, 0.0, -1.0), "far lean drop");
    assert_eq!(out.kind, ImpactKind::Sliding);
    assert!(out.consistent && out.other_impulse.normal > 0.0 && out.landing_impulse.normal > 0.0, "{out:?}");
    assert!(out.rejected_pull.unwrap() < -0.05);
}

/// Pre-impact states of walking (on or near the gait's constraint surface at theta = 1, stance
/// foot at rest, swing foot coming down): the impact is always the single-contact one, and it is
/// self-consistent: the landing impulse pushes, the rear foot leaves the ground upward, and the
/// friction-cone flag says whether |Lambda_T| <= mu Lambda_N.
#[test]
fn walking_impacts_are_consistent_single_contact_impacts() {
    let sys = Biped::default();
    let model = &sys.model();
    let mut rng = Rng::new(0x5EED_0071);
    let (mut checked, mut outside_cone) = (0, 0);
    let mut ratio_range = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..500 {
        let (q, mut qd) = sys.gait().state_on_manifold(1.0, rng.uniform(1.0, 3.0));
        qd[1] += rng.uniform(-1.0, 1.0);
        qd[2] += rng.uniform(-1.0, 1.0);
        let (qe, qde) = pinned_to_floating(model, &q, &qd, rng.uniform(-1.0, 1.0));
        if foot_velocity(model, &qe, &qde, Foot::Swing)[1] >= 0.0 {
            continue;
        }
        checked += 1;
        let out = check_impact_laws(model, &qe, &qde, &format!("walking #{i}"));
        assert_eq!(out.kind, ImpactKind::SingleContact, "walking #{i}");
        assert!(out.consistent, "walking #{i}");
        assert!(out.rejected_pull.unwrap() < 0.0);
        assert!(out.landing_impulse.normal > 0.0, "walking #{i}: landing impulse {:?}", out.landing_impulse);
        let rear_v = foot_velocity(model, &qe, &out.qde_post, Foot::Stance);
        assert!(rear_v[1] > 0.1, "walking #{i}: rear foot after impact {rear_v:?}");
        let ratio = out.landing_impulse.tangential.abs() / out.landing_impulse.normal;
        ratio_range = (ratio_range.0.min(ratio), ratio_range.1.max(ratio));
        assert_eq!(out.in_friction_cone, ratio <= model.friction, "walking #{i}: cone flag, ratio {ratio}");
        outside_cone += usize::from(!out.in_friction_cone);
    }
    eprintln!("walking impacts: {checked} checked, {outside_cone} outside the friction cone, |T|/N in {ratio_range:?}");
    assert!(checked > 300);
    // On the constraint surface itself the impact stays inside the cone (ratio 0.264 for mu = 0.3).
    let pre = sys.state_on_manifold(1.0, sys.orbit().stance_velocity(1.0));
    let out = swing_foot_impact(model, &pre.qe, &pre.qde).unwrap();
    let ratio = out.landing_impulse.tangential.abs() / out.landing_impulse.normal;
    assert!(out.in_friction_cone && ratio < model.friction && ratio > 0.2, "nominal impact ratio {ratio}");
}

/// Every impact meets the unilateral conditions of the law it applied, and with the stance foot at
/// rest every impact is resolved (`consistent`): where neither sticking law is admissible, which
/// happens only far from a gait, the Coulomb complementarity problem is, with a foot sliding. Near
/// the gait (see `walking_impacts_are_consistent_single_contact_impacts`) the single-contact law
/// applies.
#[test]
fn impact_outcomes_satisfy_the_unilateral_conditions_for_any_descending_swing_foot() {
    let model = BipedModel::default();
    let mut rng = Rng::new(0x5EED_0072);
    let (mut n, mut pulling_landing, mut penetrating_rear, mut flagged, mut sliding) = (0, 0, 0, 0, 0);
    let mut first_failure = None;
    for _ in 0..5000 {
        let q1 = rng.uniform(0.05, 0.4);
        let q = Vector3::new(q1, -2.0 * q1, rng.uniform(-1.2, 1.2) + q1);
        let qd = Vector3::new(rng.uniform(-1.0, 3.0), rng.uniform(-6.0, 6.0), rng.uniform(-6.0, 6.0));
        let (qe, qde) = pinned_to_floating(&model, &q, &qd, 0.0);
        if foot_velocity(&model, &qe, &qde, Foot::Swing)[1] >= 0.0 {
            continue;
        }
        n += 1;
        let out = check_impact_laws(&model, &qe, &qde, "descending swing foot");
        if !out.consistent {
            flagged += 1;
            continue;
        }
        let bad = match out.kind {
            ImpactKind::TwoPoint => {
                let b = out.landing_impulse.normal < 0.0;
                pulling_landing += usize::from(b);
                b
            }
            ImpactKind::SingleContact => {
                let b = foot_velocity(&model, &qe, &out.qde_post, Foot::Stance)[1] < 0.0;
                penetrating_rear += usize::from(b);
                b
            }
            ImpactKind::Sliding => {
                sliding += 1;
                out.landing_impulse.normal < 0.0 || out.other_impulse.normal < 0.0
            }
        };
        if bad && first_failure.is_none() {
            first_failure = Some((q, qd, out));
        }
    }
    assert!(
        first_failure.is_none(),
        "{n} states: {pulling_landing} two-point impacts with a pulling landing foot, {penetrating_rear} single-contact \
         impacts with the rear foot moving down; first: {first_failure:?}"
    );
    // The scan reaches wild states on purpose: there the sticking laws fail and a foot slides, but
    // no impact is left unresolved.
    assert_eq!(flagged, 0, "{flagged} of {n} impacts unresolved");
    assert!(sliding > 0 && sliding < n / 2, "{sliding} of {n} impacts sliding");
}

#[test]
fn relabelling_is_an_involution_that_swaps_the_feet_and_keeps_the_torso() {
    let mut rng = Rng::new(0x5EED_0007);
    let model = BipedModel::default();
    for i in 0..200 {
        let qe = random_qe(&mut rng);
        let qde = random_qde(&mut rng);
        let r = relabel(&qe);
        assert!((relabel(&r) - qe).amax() < 1e-15, "#{i}: R R != I");
        assert!((relabel(&relabel(&qde)) - qde).amax() < 1e-15);
        let q = Vector3::new(qe[0], qe[1], qe[2]);
        let expected = Vector3::new(q[0] + q[1], -q[1], q[1] + q[2]);
        assert_eq!(relabel_joints(&q), expected);
        assert_eq!((r[0], r[1], r[2], r[3], r[4]), (expected[0], expected[1], expected[2], qe[3], qe[4]));
        assert!((r[0] + r[1] + r[2] - (qe[0] + qe[1] + qe[2])).abs() < 1e-14, "#{i}: torso angle changed");
        let rd = relabel(&qde);
        for (a, b) in [(Foot::Stance, Foot::Swing), (Foot::Swing, Foot::Stance)] {
            assert!((foot_position(&model, &r, a) - foot_position(&model, &qe, b)).amax() < 1e-14, "#{i}: feet not swapped");
            assert!((foot_velocity(&model, &r, &rd, a) - foot_velocity(&model, &qe, &qde, b)).amax() < 1e-13);
        }
        // Relabelling changes names, not the robot: energy and torso position are unchanged.
        let (k0, p0) = floating_energy(&model, &qe, &qde);
        let (k1, p1) = floating_energy(&model, &r, &rd);
        assert!((k0 - k1).abs() < 1e-12 * k0.max(1.0) && (p0 - p1).abs() < 1e-12);
    }
    // The relabelling matrix, applied to velocities, is the same linear map.
    let m = Matrix3::new(1.0, 1.0, 0.0, 0.0, -1.0, 0.0, 0.0, 1.0, 1.0);
    assert_eq!(m * m, Matrix3::identity());
    let v = Vector3::new(0.3, -1.7, 2.2);
    assert!((relabel_joints(&v) - m * v).amax() < 1e-15);
}

// ---------------------------------------------------------------------------------------------
// 7b. Double support inside the DS window

/// A DS-window state with both feet on the ground at rest: new stance foot ahead at the origin
/// (q1 = -0.2), rear foot behind (q2 = 0.4), absolute torso angle `lean`.
fn double_support_state(sys: &Biped, lean: f64) -> thruster_biped_core::BipedState {
    let q = Vector3::new(-0.2, 0.4, lean - 0.2);
    let (qe, qde) = pinned_to_floating(sys.model(), &q, &Vector3::zeros(), 0.0);
    let mut state = sys.nominal_start();
    state.qe = qe;
    state.qde = qde;
    state.stance_anchor = 0.0;
    state.rear_anchor = Some(foot_position(sys.model(), &qe, Foot::Swing)[0]);
    state.phase = Phase::Window { interval: 0 };
    assert!(foot_position(sys.model(), &qe, Foot::Swing)[1].abs() < 1e-12);
    state
}

/// Physics-findings 2 through the whole DS machinery: with both feet held, the legs and the hip
/// cannot move, and a thrust along the torso axis (through the hip) does no work on the one free
/// coordinate, so with the same hip torques the motion is identical with and without thrust and
/// only the ground forces change, by exactly minus the thrust force.
#[test]
fn double_support_window_thrust_along_the_torso_only_loads_the_ground() {
    let sys = Biped::default();
    let start = double_support_state(&sys, -0.2);
    let u = Vector2::zeros(); // limp hips: the torso falls back under gravity, the pinned legs cannot move
    let window = |thrust: f64| {
        let mut state = start.clone();
        let mut outs = Vec::new();
        while let Phase::Window { .. } = state.phase {
            let out = ds_interval(&sys, &state, &DsAction { thrust: &[thrust], hip_torque: HipTorque::Held(u) }, None).unwrap();
            assert_eq!(out.termination, None, "thrust {thrust}: {:?}", out.termination);
            assert!(!out.events.rear_liftoff && out.state.rear_anchor.is_some());
            state = out.state.clone();
            outs.push(out);
        }
        outs
    };
    let (off, on) = (window(0.0), window(40.0));
    assert_eq!(off.len(), sys.settings().window_intervals as usize);
    for (k, (a, b)) in off.iter().zip(&on).enumerate() {
        for i in [0, 1, 3, 4] {
            assert!((a.state.qe[i] - start.qe[i]).abs() < 1e-9, "interval {k}: coordinate {i} moved: {:?}", a.state.qe);
            assert!((b.state.qe[i] - start.qe[i]).abs() < 1e-9, "interval {k}: coordinate {i} moved under thrust");
        }
        assert!(
            (a.state.qe - b.state.qe).amax() < 1e-9 && (a.state.qde - b.state.qde).amax() < 1e-8,
            "interval {k}: thrust changed the motion"
        );
        let load = thrust_load(sys.model(), &b.state.qe, &[40.0]).force;
        let df = b.forces.total() - a.forces.total();
        assert!((df + load).amax() < 1e-6 * load.amax(), "interval {k}: ground force change {df:?} vs -thrust {:?}", -load);
    }
    let torso_turn = off.last().unwrap().state.qe[2] - start.qe[2];
    assert!(torso_turn < -5e-4, "the torso should fall back, turned {torso_turn}");
}

/// A rear foot whose normal force is already negative at the start of an interval cannot stay on the
/// ground: the interval should release it (rear lift-off, a contact switch), not end the rollout as
/// a slip.
#[test]
fn rear_foot_pulled_at_the_interval_start_lifts_off_instead_of_slipping() {
    let sys = Biped::default();
    let start = double_support_state(&sys, -0.8);
    let out = ds_interval(&sys, &start, &DsAction { thrust: &[10.0], hip_torque: HipTorque::Held(Vector2::zeros()) }, None).unwrap();
    let rear = out.forces.swing.map(|f| f.normal);
    assert!(
        out.events.rear_liftoff,
        "rear foot not released: termination {:?} at t = {}, rear normal force {rear:?}",
        out.termination, out.state.time
    );
}

// ---------------------------------------------------------------------------------------------
// 8. Bad input is refused, never a panic

#[test]
fn bad_inputs_are_typed_errors() {
    let sys = Biped::default();
    let start = sys.nominal_start();
    assert!(matches!(start.phase, Phase::Window { interval: 0 }));
    let ok = DsAction { thrust: &[10.0], hip_torque: HipTorque::Builtin };
    assert!(ds_interval(&sys, &start, &ok, None).is_ok());

    let nan_thrust = DsAction { thrust: &[f64::NAN], hip_torque: HipTorque::Builtin };
    assert!(matches!(ds_interval(&sys, &start, &nan_thrust, None), Err(BipedError::NonFinite { .. })));
    let inf_thrust = DsAction { thrust: &[f64::INFINITY], hip_torque: HipTorque::Builtin };
    assert!(matches!(ds_interval(&sys, &start, &inf_thrust, None), Err(BipedError::NonFinite { .. })));
    for thrust in [&[][..], &[1.0, 2.0][..]] {
        let a = DsAction { thrust, hip_torque: HipTorque::Builtin };
        assert!(
            matches!(ds_interval(&sys, &start, &a, None), Err(BipedError::WrongLength { expected: 1, got, .. }) if got == thrust.len())
        );
    }
    for k in 0..5 {
        let mut bad = start.clone();
        bad.qe[k] = f64::NAN;
        assert!(matches!(ds_interval(&sys, &bad, &ok, None), Err(BipedError::NonFinite { .. })), "NaN qe[{k}]");
        let mut bad = start.clone();
        bad.qde[k] = f64::NEG_INFINITY;
        assert!(matches!(ds_interval(&sys, &bad, &ok, None), Err(BipedError::NonFinite { .. })), "inf qde[{k}]");
    }
    let mut bad = start.clone();
    bad.stance_anchor = f64::NAN;
    assert!(matches!(ds_interval(&sys, &bad, &ok, None), Err(BipedError::NonFinite { .. })));
    let mut bad = start.clone();
    bad.rear_anchor = Some(f64::INFINITY);
    assert!(matches!(ds_interval(&sys, &bad, &ok, None), Err(BipedError::NonFinite { .. })));
    for u in [Vector2::new(f64::INFINITY, 0.0), Vector2::new(0.0, f64::NAN)] {
        let a = DsAction { thrust: &[10.0], hip_torque: HipTorque::Held(u) };
        assert!(matches!(ds_interval(&sys, &start, &a, None), Err(BipedError::NonFinite { .. })), "torque {u:?}");
    }

    let ss = sys.state_on_manifold(0.3, 1.7);
    assert!(matches!(ds_interval(&sys, &ss, &ok, None), Err(BipedError::WrongPhase(_))));
    assert!(matches!(single_support(&sys, &start, None), Err(BipedError::WrongPhase(_))));
    let mut bad = ss.clone();
    bad.qde[0] = f64::NAN;
    assert!(matches!(single_support(&sys, &bad, None), Err(BipedError::NonFinite { .. })));
    let mut bad = ss.clone();
    bad.time = f64::INFINITY;
    assert!(matches!(single_support(&sys, &bad, None), Err(BipedError::NonFinite { .. })));

    // Gait files.
    let good = Gait::default_gait().to_json();
    assert!(Gait::from_json(&good).is_ok());
    let mut value: serde_json::Value = serde_json::from_str(&good).unwrap();
    let mut variants: Vec<String> = vec!["".into(), "not json".into(), "{}".into(), "[1, 2, 3]".into(), good[..good.len() / 2].into()];
    variants.push(good.replacen("\"q1_start\": -0.2", "\"q1_start\": NaN", 1));
    variants.push(good.replacen("\"q1_start\": -0.2", "\"q1_start\": 1e999", 1));
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v = value.clone();
        f(&mut v);
        v.to_string()
    };
    variants.push(edit(&|v| v["q3_coefficients"].as_array_mut().unwrap().truncate(6)));
    variants.push(edit(&|v| v["q2_coefficients"] = serde_json::json!([0.1])));
    variants.push(edit(&|v| v["q3_coefficients"] = serde_json::json!([0.1])));
    variants.push(edit(&|v| v["q1_end"] = serde_json::json!(-0.3)));
    variants.push(edit(&|v| v["nominal_stance_velocity"] = serde_json::json!(-1.0)));
    variants.push(edit(&|v| v["q2_coefficients"][2] = serde_json::json!("x")));
    variants.push(edit(&|v| v.as_object_mut().unwrap().remove("q1_end").map(|_| ()).unwrap()));
    value["name"] = serde_json::json!(3);
    variants.push(value.to_string());
    assert!(variants[5].contains("NaN") && variants[6].contains("1e999"));
    for (k, text) in variants.iter().enumerate() {
        assert!(matches!(Gait::from_json(text), Err(BipedError::GaitFormat(_))), "gait variant {k} accepted: {text}");
    }

    // Model parameters.
    let new = |m: BipedModel| Biped::new(m, Gait::default_gait(), ControlParams::default(), SimSettings::default());
    assert!(new(BipedModel::default()).is_ok());
    type Edit = Box<dyn Fn(&mut BipedModel)>;
    let edits: Vec<(&str, Edit)> = vec![
        ("torso_mass<0", Box::new(|m| m.torso_mass = -0.3)),
        ("hip_mass=0", Box::new(|m| m.hip_mass = 0.0)),
        ("leg_mass NaN", Box::new(|m| m.leg_mass = f64::NAN)),
        ("leg_length inf", Box::new(|m| m.leg_length = f64::INFINITY)),
        ("leg_length<0", Box::new(|m| m.leg_length = -0.6)),
        ("leg_com>l", Box::new(|m| m.leg_com = 1.0)),
        ("leg_com NaN", Box::new(|m| m.leg_com = f64::NAN)),
        ("torso_com<0", Box::new(|m| m.torso_com = -0.1)),
        ("gravity NaN", Box::new(|m| m.gravity = f64::NAN)),
        ("friction<0", Box::new(|m| m.friction = -0.3)),
        ("torque_limit inf", Box::new(|m| m.torque_limit = f64::INFINITY)),
        ("no thrusters", Box::new(|m| m.thrusters.clear())),
        ("max_thrust<0", Box::new(|m| m.thrusters[0].max_thrust = -1.0)),
        ("mount NaN", Box::new(|m| m.thrusters[0].mount_axial = f64::NAN)),
        ("direction inf", Box::new(|m| m.thrusters[0].direction = f64::INFINITY)),
    ];
    for (label, f) in edits {
        let mut m = BipedModel::default();
        f(&mut m);
        assert!(matches!(new(m), Err(BipedError::InvalidParameter { .. })), "{label} accepted");
    }

    // Controller parameters, the single-support torque limit among them (inf: the actuator's).
    let with = |c: ControlParams| Biped::new(BipedModel::default(), Gait::default_gait(), c, SimSettings::default());
    let sys = with(ControlParams::default()).unwrap();
    assert_eq!(sys.single_support_torque_limit(), sys.model().torque_limit);
    let sys = with(ControlParams { single_support_torque_limit: 0.75, ..ControlParams::default() }).unwrap();
    assert_eq!(sys.single_support_torque_limit(), 0.75);
    let sys = with(ControlParams { single_support_torque_limit: 9.0, ..ControlParams::default() }).unwrap();
    assert_eq!(sys.single_support_torque_limit(), 5.0, "never above the actuator limit");
    for (label, c) in [
        ("kp=0", ControlParams { kp: 0.0, ..ControlParams::default() }),
        ("kd NaN", ControlParams { kd: f64::NAN, ..ControlParams::default() }),
        ("ss limit 0", ControlParams { single_support_torque_limit: 0.0, ..ControlParams::default() }),
        ("ss limit<0", ControlParams { single_support_torque_limit: -1.0, ..ControlParams::default() }),
        ("ss limit NaN", ControlParams { single_support_torque_limit: f64::NAN, ..ControlParams::default() }),
    ] {
        assert!(matches!(with(c), Err(BipedError::InvalidParameter { .. })), "{label} accepted");
    }
    // A built system cannot take it either: its parts change only through validating constructors.
    let nan = ControlParams { single_support_torque_limit: f64::NAN, ..ControlParams::default() };
    assert!(matches!(Biped::default().with_control(nan), Err(BipedError::InvalidParameter { name: "single_support_torque_limit", .. })));
}

#[test]
fn wild_finite_states_never_panic() {
    let sys = Biped::default();
    let mut rng = Rng::new(0x5EED_0008);
    let nominal = sys.nominal_start();
    let mid_step = sys.state_on_manifold(0.3, 1.7);
    let mut counts = [0usize; 3]; // ok-running, ok-terminated, err
    for i in 0..300 {
        let window = i % 2 == 0;
        // A third of the states are near the gait (so the event handling runs), the rest wild.
        let (qe, qde) = if i % 3 == 0 {
            let base = if window { &nominal } else { &mid_step };
            let s = rng.uniform(0.0, 0.5).powi(2);
            (base.qe + Vector5::from_fn(|_, _| rng.uniform(-s, s)), base.qde + Vector5::from_fn(|_, _| rng.uniform(-5.0 * s, 5.0 * s)))
        } else {
            let scale = if i % 3 == 1 { 1.0 } else { 10.0 };
            (Vector5::from_fn(|_, _| rng.uniform(-3.0, 3.0) * scale), Vector5::from_fn(|_, _| rng.uniform(-10.0, 10.0) * scale))
        };
        // Built from a valid state so that fields this test does not care about keep valid values.
        let mut state = if window { nominal.clone() } else { mid_step.clone() };
        state.qe = qe;
        state.qde = qde;
        state.stance_anchor = if i % 3 == 0 { rng.uniform(-0.01, 0.01) } else { rng.uniform(-5.0, 5.0) };
        state.rear_anchor = if i % 4 == 0 { Some(rng.uniform(-5.0, 5.0)) } else { None };
        state.phase = if window { Phase::Window { interval: (i / 2 % 12) as u32 } } else { Phase::SingleSupport };
        state.time = rng.uniform(0.0, 100.0);
        state.gait_steps = i as u32;
        let thrust = [rng.uniform(-1e3, 1e3)];
        let torque = if i % 5 == 0 { Some(Vector2::new(rng.uniform(-1e3, 1e3), rng.uniform(-1e3, 1e3))) } else { None };
        let result = std::panic::catch_unwind(|| {
            if window {
                ds_interval(&sys, &state, &DsAction { thrust: &thrust, hip_torque: torque.into() }, None).map(|o| o.termination.is_some())
            } else {
                single_support(&sys, &state, None).map(|o| o.termination.is_some())
            }
        });
        match result {
            Ok(Ok(false)) => counts[0] += 1,
            Ok(Ok(true)) => counts[1] += 1,
            Ok(Err(_)) => counts[2] += 1,
            Err(_) => panic!("#{i}: the simulator panicked on {state:?} (thrust {thrust:?}, torque {torque:?})"),
        }
    }
    eprintln!("wild states: {} ran, {} terminated, {} errors", counts[0], counts[1], counts[2]);
    assert_eq!(counts.iter().sum::<usize>(), 300);
    assert!(counts[0] > 0, "no state ran normally: the near-gait states should");
}

// ---------------------------------------------------------------------------------------------
// Residual torques and the hip motors' work

/// A zero correction on the built-in controller is the built-in controller, bit for bit; a
/// non-zero one moves the state.
#[test]
fn zero_torque_correction_is_the_builtin_controller() {
    let sys = Biped::default();
    let mut builtin = sys.nominal_start();
    let mut residual = builtin.clone();
    let mut corrected = builtin.clone();
    for _ in 0..sys.settings().window_intervals {
        builtin = ds_interval(&sys, &builtin, &DsAction { thrust: &[25.0], hip_torque: HipTorque::Builtin }, None).unwrap().state;
        residual = ds_interval(&sys, &residual, &DsAction { thrust: &[25.0], hip_torque: HipTorque::BuiltinPlus(Vector2::zeros()) }, None)
            .unwrap()
            .state;
        corrected =
            ds_interval(&sys, &corrected, &DsAction { thrust: &[25.0], hip_torque: HipTorque::BuiltinPlus(Vector2::new(0.3, -0.3)) }, None)
                .unwrap()
                .state;
    }
    assert_eq!(builtin, residual);
    assert!((corrected.qde - builtin.qde).amax() > 1e-3);
}

/// Trapezoid of `|u2 q2'| + |u3 q3'|` over the recorded integration steps.
fn recorded_hip_work(t: &Trajectory) -> f64 {
    let power = |k: usize| {
        let s = &t.samples[k];
        (s.torque[0] * s.qde[1]).abs() + (s.torque[1] * s.qde[2]).abs()
    };
    (1..t.samples.len()).map(|k| 0.5 * (t.samples[k].time - t.samples[k - 1].time) * (power(k - 1) + power(k))).sum()
}

/// The hip work the window and single support report is the integral of the motors' power over
/// the recorded integration steps, and it converges as the steps halve.
#[test]
fn hip_work_is_the_integral_of_the_motor_power() {
    let sys = Biped::default();
    let start = sys.nominal_start();
    let action = DsAction { thrust: &[30.0], hip_torque: HipTorque::Builtin };
    let mut s = start.clone();
    let mut window_work = 0.0;
    let mut window_trace = Trajectory::default();
    while let Phase::Window { .. } = s.phase {
        let out = ds_interval(&sys, &s, &action, Some(&mut window_trace)).unwrap();
        window_work += out.hip_work;
        s = out.state;
    }
    // The recording starts at the end of the first substep: the first piece from the start state.
    let (_, u0) = window_forces(&sys, &start, &action).unwrap();
    let first = &window_trace.samples[0];
    let p0 = (u0[0] * start.qde[1]).abs() + (u0[1] * start.qde[2]).abs();
    let p1 = (first.torque[0] * first.qde[1]).abs() + (first.torque[1] * first.qde[2]).abs();
    let recorded_window = 0.5 * (first.time - start.time) * (p0 + p1) + recorded_hip_work(&window_trace);
    assert!(window_work > 0.0 && (window_work - recorded_window).abs() <= 1e-12 * window_work, "{window_work} vs {recorded_window}");
    let mut ss_trace = Trajectory::default();
    let ss = single_support(&sys, &s, Some(&mut ss_trace)).unwrap();
    assert!(ss.impact.is_some());
    let recorded = recorded_hip_work(&ss_trace);
    assert!((ss.hip_work - recorded).abs() <= 1e-12 * recorded.max(1e-9), "{} vs {recorded}", ss.hip_work);
    assert!(ss.hip_work > 0.0 && ss.hip_work < 5.0, "{}", ss.hip_work);

    // Step halving: the single-support work converges (second order or better).
    let work_at = |h: f64| {
        let fine = sys.clone().with_settings(SimSettings { ss_step: h, ..sys.settings().clone() }).unwrap();
        single_support(&fine, &s, None).unwrap().hip_work
    };
    let (w1, w2, w4) = (work_at(sys.settings().ss_step), work_at(sys.settings().ss_step / 2.0), work_at(sys.settings().ss_step / 4.0));
    assert!((w2 - w4).abs() < 0.5 * (w1 - w2).abs() + 1e-9, "{w1} {w2} {w4}");
}
