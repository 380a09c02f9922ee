//! Kinematics and equations of motion `D(q) q'' + H(q, q') = B u + Q_thrust + J^T lambda`.
//!
//! All bodies are point masses, so every mass sits at `base + sum_k a_k (sin phi_k, cos phi_k)` with
//! `phi = T q` the absolute link angles. The Lagrangian then gives closed forms (docs/MODEL.md,
//! "Equations of motion"): `M_kj = mbar_kj cos(phi_k - phi_j)`, Coriolis `mbar_kj sin(phi_k - phi_j) phi_j'^2`,
//! gravity `-g ma_k sin(phi_k)`. The floating model uses the hip as base (coordinates
//! `q_e = (q1, q2, q3, x_hip, y_hip)`); the pinned single-support model is the same Lagrangian with
//! the base at the fixed stance foot, i.e. the restriction of the floating model to `p_stance = const`.

use nalgebra::{Matrix3, SMatrix, Vector2, Vector3};

use crate::model::params::BipedModel;
use crate::physics::kinematics::{com_position, floating_moments, pinned_moments, sin_cos, Angles, Matrix5, Trig, Vector5, T};

/// `T^T M T` for the all-ones lower-triangular `T`: `(T^T M T)_ij = sum_{k>=i, l>=j} M_kl`, two
/// passes of suffix sums instead of two matrix products (this is in the inner loop).
fn suffix_congruence(m: &Matrix3<f64>) -> Matrix3<f64> {
    let mut r = *m;
    for k in 0..3 {
        r[(k, 1)] += r[(k, 2)];
        r[(k, 0)] += r[(k, 1)];
    }
    for j in 0..3 {
        r[(1, j)] += r[(2, j)];
        r[(0, j)] += r[(1, j)];
    }
    r
}

/// `T^T v`: suffix sums.
fn suffix_sum(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v[0] + v[1] + v[2], v[1] + v[2], v[2])
}

/// Angle block of the dynamics in absolute-angle coordinates: (mass, Coriolis + gravity).
fn angle_block(mbar: &Matrix3<f64>, ma: &Vector3<f64>, g: f64, tr: &Trig, dphi: &Vector3<f64>) -> (Matrix3<f64>, Vector3<f64>) {
    let mut m = Matrix3::zeros();
    let mut h = Vector3::zeros();
    for k in 0..3 {
        for j in 0..3 {
            m[(k, j)] = mbar[(k, j)] * tr.cos_diff(k, j);
            h[k] += mbar[(k, j)] * tr.sin_diff(k, j) * dphi[j] * dphi[j];
        }
        h[k] -= g * ma[k] * tr.s[k];
    }
    (m, h)
}

/// Mass matrix and bias forces (Coriolis, centrifugal, gravity) of a model.
#[derive(Clone, Copy, Debug)]
pub struct FloatingDynamics {
    /// `D_e(q_e)`, symmetric positive definite.
    pub mass: Matrix5,
    /// `H_e(q_e, q_e')`.
    pub bias: Vector5,
}

/// Pinned single-support model (stance foot fixed).
#[derive(Clone, Copy, Debug)]
pub struct PinnedDynamics {
    /// `D_s(q)`.
    pub mass: Matrix3<f64>,
    /// `H_s(q, q')`.
    pub bias: Vector3<f64>,
}

/// Floating (unpinned) model, coordinates `q_e = (q1, q2, q3, x_hip, y_hip)`.
pub fn floating_dynamics(model: &BipedModel, qe: &Vector5, qde: &Vector5) -> FloatingDynamics {
    floating_dynamics_at(model, &Angles::of_floating(qe), qde)
}

/// [`floating_dynamics`] with the configuration's angles already evaluated.
pub(crate) fn floating_dynamics_at(model: &BipedModel, tr: &Angles, qde: &Vector5) -> FloatingDynamics {
    let qd = qde.fixed_rows::<3>(0).into_owned();
    let dphi = T * qd;
    let (mbar, ma) = floating_moments(model);
    let g = model.gravity;
    let mt = model.total_mass();
    let (m_aa, h_a) = angle_block(&mbar, &ma, g, tr, &dphi);
    // Coupling between angles and hip translation: d p_i / d phi_k . d p_i / d base.
    let mut m_ab = SMatrix::<f64, 3, 2>::zeros();
    let mut h_b = Vector2::new(0.0, mt * g);
    for k in 0..3 {
        m_ab[(k, 0)] = ma[k] * tr.c[k];
        m_ab[(k, 1)] = -ma[k] * tr.s[k];
        h_b[0] -= ma[k] * tr.s[k] * dphi[k] * dphi[k];
        h_b[1] -= ma[k] * tr.c[k] * dphi[k] * dphi[k];
    }
    let mut mass = Matrix5::zeros();
    mass.fixed_view_mut::<3, 3>(0, 0).copy_from(&suffix_congruence(&m_aa));
    let coupling =
        SMatrix::<f64, 3, 2>::from_columns(&[suffix_sum(&m_ab.column(0).into_owned()), suffix_sum(&m_ab.column(1).into_owned())]);
    mass.fixed_view_mut::<3, 2>(0, 3).copy_from(&coupling);
    mass.fixed_view_mut::<2, 3>(3, 0).copy_from(&coupling.transpose());
    mass[(3, 3)] = mt;
    mass[(4, 4)] = mt;
    let mut bias = Vector5::zeros();
    bias.fixed_rows_mut::<3>(0).copy_from(&suffix_sum(&h_a));
    bias.fixed_rows_mut::<2>(3).copy_from(&h_b);
    FloatingDynamics { mass, bias }
}

/// Solves `D_e x = r` using the structure of the floating mass matrix, `D_e = [A B; B^T M I]`
/// (the hip block is the total mass times the identity): eliminating the hip block leaves the 3x3
/// Schur complement `S = A - B B^T / M`, factorised once. Several times cheaper than a generic 5x5
/// factorisation, and this is the inner loop of the window dynamics and the impacts.
#[derive(Clone, Copy, Debug)]
pub(crate) struct FloatingSolver {
    schur: crate::physics::linalg::Cholesky<3>,
    coupling: SMatrix<f64, 3, 2>,
    /// `1 / M` [1/kg].
    inv_total_mass: f64,
}

impl FloatingSolver {
    /// Factorises `mass` (a floating mass matrix); `None` if it is not positive definite.
    pub fn new(mass: &Matrix5) -> Option<Self> {
        let total_mass = mass[(3, 3)];
        debug_assert!(mass[(4, 4)] == total_mass && mass[(3, 4)] == 0.0, "not a floating mass matrix");
        if !(total_mass > 0.0) {
            return None;
        }
        let a: Matrix3<f64> = mass.fixed_view::<3, 3>(0, 0).into_owned();
        let coupling: SMatrix<f64, 3, 2> = mass.fixed_view::<3, 2>(0, 3).into_owned();
        let inv_total_mass = 1.0 / total_mass;
        let schur = crate::physics::linalg::Cholesky::new(&(a - coupling * coupling.transpose() * inv_total_mass))?;
        Some(Self { schur, coupling, inv_total_mass })
    }

    /// `D_e^-1 r` for `N` right-hand sides.
    pub fn solve<const N: usize>(&self, r: &SMatrix<f64, 5, N>) -> SMatrix<f64, 5, N> {
        let ra: SMatrix<f64, 3, N> = r.fixed_rows::<3>(0).into_owned();
        let rb: SMatrix<f64, 2, N> = r.fixed_rows::<2>(3).into_owned();
        let xa = self.schur.solve(&(ra - self.coupling * rb * self.inv_total_mass));
        let xb = (rb - self.coupling.transpose() * xa) * self.inv_total_mass;
        let mut x = SMatrix::<f64, 5, N>::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&xa);
        x.fixed_rows_mut::<2>(3).copy_from(&xb);
        x
    }
}

/// Pinned single-support model, coordinates `q = (q1, q2, q3)`.
pub fn pinned_dynamics(model: &BipedModel, q: &Vector3<f64>, qd: &Vector3<f64>) -> PinnedDynamics {
    pinned_dynamics_at(model, &Angles::of(q), qd)
}

/// [`pinned_dynamics`] with the configuration's angles already evaluated.
pub(crate) fn pinned_dynamics_at(model: &BipedModel, tr: &Angles, qd: &Vector3<f64>) -> PinnedDynamics {
    let dphi = T * qd;
    let (mbar, ma) = pinned_moments(model);
    let (m, h) = angle_block(&mbar, &ma, model.gravity, tr, &dphi);
    PinnedDynamics { mass: suffix_congruence(&m), bias: suffix_sum(&h) }
}

/// Actuation matrix of the floating model: hip torques act on `q2` and `q3`.
pub fn actuation_floating() -> SMatrix<f64, 5, 2> {
    let mut b = SMatrix::<f64, 5, 2>::zeros();
    b[(1, 0)] = 1.0;
    b[(2, 1)] = 1.0;
    b
}

/// Actuation matrix of the pinned model.
pub fn actuation_pinned() -> SMatrix<f64, 3, 2> {
    SMatrix::<f64, 3, 2>::new(0.0, 0.0, 1.0, 0.0, 0.0, 1.0)
}

/// Kinetic and potential energy of the floating model \[J\]; potential is zero at `y = 0`.
pub fn floating_energy(model: &BipedModel, qe: &Vector5, qde: &Vector5) -> (f64, f64) {
    let dynamics = floating_dynamics(model, qe, qde);
    let kinetic = 0.5 * qde.dot(&(dynamics.mass * qde));
    let potential = model.total_mass() * model.gravity * com_position(model, qe)[1];
    (kinetic, potential)
}

/// Kinetic and potential energy of the pinned model, stance foot at `y = 0` \[J\].
pub fn pinned_energy(model: &BipedModel, q: &Vector3<f64>, qd: &Vector3<f64>) -> (f64, f64) {
    let dynamics = pinned_dynamics(model, q, qd);
    let kinetic = 0.5 * qd.dot(&(dynamics.mass * qd));
    let (_, ma) = pinned_moments(model);
    let phi = T * q;
    let potential = model.gravity * (0..3).map(|k| ma[k] * sin_cos(phi[k]).1).sum::<f64>();
    (kinetic, potential)
}

/// The net thrust acting on the robot: force and floating generalized force.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ThrustLoad {
    /// Sum of the thruster forces in the world frame \[N\].
    pub force: Vector2<f64>,
    /// `sum_i J_i^T F_i` over the thruster mount points.
    pub generalized: Vector5,
}

/// Thrust load of the given thruster magnitudes \[N\] (already saturated) at this configuration.
pub fn thrust_load(model: &BipedModel, qe: &Vector5, thrust: &[f64]) -> ThrustLoad {
    thrust_load_at(model, &Angles::of_floating(qe), thrust)
}

/// [`thrust_load`] with the configuration's angles already evaluated.
pub(crate) fn thrust_load_at(model: &BipedModel, tr: &Angles, thrust: &[f64]) -> ThrustLoad {
    let (s, c) = (tr.s[2], tr.c[2]);
    let axis = Vector2::new(s, c);
    let normal = Vector2::new(c, -s);
    let mut load = ThrustLoad::default();
    for (thruster, &magnitude) in model.thrusters.iter().zip(thrust) {
        let (ds, dc) = sin_cos(thruster.direction);
        let force = magnitude * (dc * axis + ds * normal);
        // d r / d phi_torso for r = hip + axial * axis + lateral * normal.
        let lever = thruster.mount_axial * normal - thruster.mount_normal * axis;
        let q_torso = lever.dot(&force);
        load.force += force;
        load.generalized[0] += q_torso;
        load.generalized[1] += q_torso;
        load.generalized[2] += q_torso;
        load.generalized[3] += force[0];
        load.generalized[4] += force[1];
    }
    load
}

#[cfg(test)]
mod tests {

    /// Point masses written as `p_i = base + sum_k a[i][k] (sin phi_k, cos phi_k)`.
    struct MassLayout {
        /// Hip, stance-leg, swing-leg and torso masses [kg].
        m: [f64; 4],
        a: [[f64; 3]; 4],
    }

    impl MassLayout {
        /// Base at the hip.
        fn floating(model: &BipedModel) -> Self {
            let (lc, lt) = (model.leg_com, model.torso_com);
            Self {
                m: [model.hip_mass, model.leg_mass, model.leg_mass, model.torso_mass],
                a: [[0.0, 0.0, 0.0], [-lc, 0.0, 0.0], [0.0, -lc, 0.0], [0.0, 0.0, lt]],
            }
        }

        /// Base at the stance foot (hip = foot + l (sin q1, cos q1)).
        fn pinned(model: &BipedModel) -> Self {
            let (l, lc, lt) = (model.leg_length, model.leg_com, model.torso_com);
            Self {
                m: [model.hip_mass, model.leg_mass, model.leg_mass, model.torso_mass],
                a: [[l, 0.0, 0.0], [l - lc, 0.0, 0.0], [l, -lc, 0.0], [l, 0.0, lt]],
            }
        }

        /// `mbar_kj = sum_i m_i a_ik a_ij` and `ma_k = sum_i m_i a_ik`.
        fn moments(&self) -> (Matrix3<f64>, Vector3<f64>) {
            let mut mbar = [[0.0; 3]; 3];
            let mut ma = [0.0; 3];
            for (m, a) in self.m.iter().zip(&self.a) {
                for k in 0..3 {
                    let mik = m * a[k];
                    ma[k] += mik;
                    for j in 0..3 {
                        mbar[k][j] += mik * a[j];
                    }
                }
            }
            (Matrix3::from_fn(|k, j| mbar[k][j]), Vector3::from(ma))
        }
    }

    /// The inner loop's `sin_cos` agrees with libm's to a few 1e-16 over the joint angles' range
    /// and beyond, at the quadrant boundaries, and falls back to libm far out.
    #[test]
    fn fast_sin_cos_matches_libm() {
        let mut worst: f64 = 0.0;
        for k in -400_000..=400_000 {
            let x = k as f64 * 5e-5 + 1e-7;
            let ((s, c), (s_ref, c_ref)) = (sin_cos(x), x.sin_cos());
            worst = worst.max((s - s_ref).abs()).max((c - c_ref).abs());
        }
        for k in -8..=8 {
            let x = k as f64 * std::f64::consts::FRAC_PI_4;
            for x in [x, x.next_up(), x.next_down()] {
                let ((s, c), (s_ref, c_ref)) = (sin_cos(x), x.sin_cos());
                worst = worst.max((s - s_ref).abs()).max((c - c_ref).abs());
            }
        }
        assert!(worst <= 4.0 * f64::EPSILON, "largest difference {worst:e}");
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        assert_eq!(sin_cos(1e7), 1e7f64.sin_cos());
        assert!(sin_cos(f64::NAN).0.is_nan());
    }

    /// The closed-form moments equal the sums over the layouts, for a model with distinct values.
    #[test]
    fn closed_form_moments_match_the_layouts() {
        let model = BipedModel {
            hip_mass: 0.31,
            leg_mass: 0.07,
            torso_mass: 0.23,
            leg_length: 0.41,
            leg_com: 0.17,
            torso_com: 0.13,
            ..BipedModel::default()
        };
        let reference = [MassLayout::floating(&model).moments(), MassLayout::pinned(&model).moments()];
        for ((mbar, ma), (mbar_ref, ma_ref)) in [floating_moments(&model), pinned_moments(&model)].into_iter().zip(reference) {
            assert!((mbar - mbar_ref).amax() < 1e-15 && (ma - ma_ref).amax() < 1e-15);
        }
    }

    use super::*;

    /// The structured solve equals the generic one.
    #[test]
    fn floating_solver_matches_a_generic_solve() {
        let model = BipedModel::default();
        let qe = Vector5::new(0.2, -0.5, 0.3, 0.1, 0.6);
        let qde = Vector5::new(1.0, -2.0, 0.5, 0.3, -0.1);
        let d = floating_dynamics(&model, &qe, &qde).mass;
        let r = SMatrix::<f64, 5, 3>::from_fn(|i, j| (i as f64 + 1.0) * (j as f64 - 0.7));
        let x = FloatingSolver::new(&d).unwrap().solve(&r);
        assert!((d * x - r).amax() < 1e-12);
    }

    /// The suffix-sum shortcut is the congruence with `T` it replaces.
    #[test]
    fn suffix_sums_equal_the_products_with_t() {
        let m = Matrix3::new(1.0, 2.0, 3.0, 2.0, 5.0, -1.0, 3.0, -1.0, 7.0);
        assert!((suffix_congruence(&m) - T.transpose() * m * T).amax() < 1e-15);
        let v = Vector3::new(0.3, -2.0, 1.5);
        assert!((suffix_sum(&v) - T.transpose() * v).amax() < 1e-15);
    }
}
