//! Kinematics and equations of motion `D(q) q'' + H(q, q') = B u + Q_thrust + J^T lambda`.
//!
//! All bodies are point masses, so every mass sits at `base + sum_k a_k (sin phi_k, cos phi_k)` with
//! `phi = T q` the absolute link angles. The Lagrangian then gives closed forms (docs/MODEL.md,
//! "Equations of motion"): `M_kj = mbar_kj cos(phi_k - phi_j)`, Coriolis `mbar_kj sin(phi_k - phi_j) phi_j'^2`,
//! gravity `-g ma_k sin(phi_k)`. The floating model uses the hip as base (coordinates
//! `q_e = (q1, q2, q3, x_hip, y_hip)`); the pinned single-support model is the same Lagrangian with
//! the base at the fixed stance foot, i.e. the restriction of the floating model to `p_stance = const`.

use nalgebra::{Matrix3, SMatrix, SVector, Vector2, Vector3};

use crate::model::BipedModel;

/// Floating-model coordinates or velocities `(q1, q2, q3, x_hip, y_hip)`.
pub type Vector5 = SVector<f64, 5>;
/// 5x5 matrix of the floating model.
pub type Matrix5 = SMatrix<f64, 5, 5>;
/// Jacobian of a point with respect to the floating coordinates.
pub type PointJacobian = SMatrix<f64, 2, 5>;

/// `phi = T q`: absolute angles (stance leg, swing leg, torso) from relative coordinates.
const T: Matrix3<f64> = Matrix3::new(1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0);

/// The two point feet, named by their role in the current gait step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Foot {
    /// Foot of the stance leg (`q1`), `p1` in the paper.
    Stance,
    /// Foot of the swing leg (`q1 + q2`), `p2` in the paper; the rear foot during the DS window.
    Swing,
}

/// Absolute angles `(phi_stance, phi_swing, phi_torso)` [rad].
pub fn absolute_angles(q: &Vector3<f64>) -> Vector3<f64> {
    T * q
}

/// The point masses (hip, stance leg, swing leg, torso) are written as
/// `p_i = base + sum_k a[i][k] (sin phi_k, cos phi_k)`, with the base at the hip (floating model)
/// or at the stance foot (pinned model; hip = foot + l (sin q1, cos q1)). The dynamics need only the
/// moments `mbar_kj = sum_i m_i a_ik a_ij` and `ma_k = sum_i m_i a_ik`; these are their closed forms
/// for the two layouts (checked against the sums in the tests; they run at every evaluation).
///
/// Floating layout: `a = [0, 0, 0; -lc, 0, 0; 0, -lc, 0; 0, 0, lt]`.
fn floating_moments(model: &BipedModel) -> (Matrix3<f64>, Vector3<f64>) {
    let (ml, mt, lc, lt) = (model.leg_mass, model.torso_mass, model.leg_com, model.torso_com);
    let leg = ml * lc * lc;
    (Matrix3::from_diagonal(&Vector3::new(leg, leg, mt * lt * lt)), Vector3::new(-ml * lc, -ml * lc, mt * lt))
}

/// Pinned layout: `a = [l, 0, 0; l - lc, 0, 0; l, -lc, 0; l, 0, lt]` (see [`floating_moments`]).
fn pinned_moments(model: &BipedModel) -> (Matrix3<f64>, Vector3<f64>) {
    let (l, lc, lt) = (model.leg_length, model.leg_com, model.torso_com);
    let (mh, ml, mt) = (model.hip_mass, model.leg_mass, model.torso_mass);
    let m00 = (mh + ml + mt) * l * l + ml * (l - lc) * (l - lc);
    let m01 = -ml * l * lc;
    let m02 = mt * l * lt;
    let mbar = Matrix3::new(m00, m01, m02, m01, ml * lc * lc, 0.0, m02, 0.0, mt * lt * lt);
    (mbar, Vector3::new((mh + ml + mt) * l + ml * (l - lc), -ml * lc, mt * lt))
}

/// Sines and cosines of the absolute angles (stance leg, swing leg, torso) of one configuration:
/// evaluated once and shared by every quantity of that configuration (the `*_at` functions), since
/// the trigonometry is a large part of an evaluation of the window dynamics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Angles {
    s: [f64; 3],
    c: [f64; 3],
    cos_diff: [[f64; 3]; 3],
    sin_diff: [[f64; 3]; 3],
}

/// Shorter name inside this module.
type Trig = Angles;

/// `(sin x, cos x)` of every angle of the model (one function, so that quantities computed along
/// different paths agree to the last bit), about three times faster than libm's
/// `sin_cos` (which was a sixth of a single-support evaluation) and within a few 1e-16 of it
/// (tested): the reduction to `[-pi/4, pi/4]` by `n pi/2` with pi/2 split in two parts
/// (Cody-Waite, exact for `|x| < 1e5`) and fdlibm's minimax kernels `__kernel_sin` and
/// `__kernel_cos`. Larger or non-finite arguments (never a joint angle) go to libm.
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    const PIO2_HI: f64 = 1.570_796_326_734_125_6; // the first 33 bits of pi/2: n PIO2_HI is exact
    const PIO2_LO: f64 = 6.077_100_506_506_192e-11; // pi/2 - PIO2_HI
    const ROUND: f64 = 6_755_399_441_055_744.0; // 1.5 * 2^52: adding and subtracting it rounds to an integer
    const S: [f64; 6] = [
        -1.666_666_666_666_663_2e-1,
        8.333_333_333_322_49e-3,
        -1.984_126_982_985_795e-4,
        2.755_731_370_707_006_8e-6,
        -2.505_076_025_340_686_3e-8,
        1.589_690_995_211_55e-10,
    ];
    const C: [f64; 6] = [
        4.166_666_666_666_66e-2,
        -1.388_888_888_887_411e-3,
        2.480_158_728_947_673e-5,
        -2.755_731_435_139_066_3e-7,
        2.087_572_321_298_175e-9,
        -1.135_964_755_778_819_5e-11,
    ];
    if x.is_nan() || x.abs() >= 1e5 {
        return x.sin_cos();
    }
    let n = (x * std::f64::consts::FRAC_2_PI + ROUND) - ROUND;
    let r = (x - n * PIO2_HI) - n * PIO2_LO;
    let z = r * r;
    let ps = S[0] + z * (S[1] + z * (S[2] + z * (S[3] + z * (S[4] + z * S[5]))));
    let pc = C[0] + z * (C[1] + z * (C[2] + z * (C[3] + z * (C[4] + z * C[5]))));
    let sin = r + r * z * ps;
    let cos = 1.0 - 0.5 * z + z * z * pc;
    match (n as i64) & 3 {
        0 => (sin, cos),
        1 => (cos, -sin),
        2 => (-sin, -cos),
        _ => (-cos, sin),
    }
}

impl Angles {
    /// The angles of the joint coordinates `q = (q1, q2, q3)`.
    pub fn of(q: &Vector3<f64>) -> Self {
        Self::new(&(T * q))
    }

    /// The angles of the floating coordinates `q_e`.
    pub fn of_floating(qe: &Vector5) -> Self {
        Self::of(&Vector3::new(qe[0], qe[1], qe[2]))
    }

    fn new(phi: &Vector3<f64>) -> Self {
        let (s0, c0) = sin_cos(phi[0]);
        let (s1, c1) = sin_cos(phi[1]);
        let (s2, c2) = sin_cos(phi[2]);
        let (s, c) = ([s0, s1, s2], [c0, c1, c2]);
        // The differences once per configuration: every mass-matrix and bias evaluation of it
        // (floating and pinned) reads all nine.
        let mut cos_diff = [[1.0; 3]; 3];
        let mut sin_diff = [[0.0; 3]; 3];
        for k in 0..3 {
            for j in 0..k {
                cos_diff[k][j] = c[k] * c[j] + s[k] * s[j];
                cos_diff[j][k] = cos_diff[k][j];
                sin_diff[k][j] = s[k] * c[j] - c[k] * s[j];
                sin_diff[j][k] = -sin_diff[k][j];
            }
        }
        Self { s, c, cos_diff, sin_diff }
    }

    /// `(sin, cos)` of the absolute angle of a foot's leg.
    fn foot(&self, foot: Foot) -> (f64, f64) {
        let k = foot_index(foot);
        (self.s[k], self.c[k])
    }
    /// `cos(phi_k - phi_j)`.
    fn cos_diff(&self, k: usize, j: usize) -> f64 {
        self.cos_diff[k][j]
    }
    /// `sin(phi_k - phi_j)`.
    fn sin_diff(&self, k: usize, j: usize) -> f64 {
        self.sin_diff[k][j]
    }
}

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
pub fn floating_dynamics_at(model: &BipedModel, tr: &Angles, qde: &Vector5) -> FloatingDynamics {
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
    let coupling = SMatrix::<f64, 3, 2>::from_columns(&[
        suffix_sum(&m_ab.column(0).into_owned()),
        suffix_sum(&m_ab.column(1).into_owned()),
    ]);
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
pub struct FloatingSolver {
    schur: crate::linalg::Cholesky<3>,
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
        let schur = crate::linalg::Cholesky::new(&(a - coupling * coupling.transpose() * inv_total_mass))?;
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
pub fn pinned_dynamics_at(model: &BipedModel, tr: &Angles, qd: &Vector3<f64>) -> PinnedDynamics {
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

/// Position of a foot from the floating coordinates [m].
pub fn foot_position(model: &BipedModel, qe: &Vector5, foot: Foot) -> Vector2<f64> {
    foot_position_at(model, &Angles::of_floating(qe), qe, foot)
}

/// [`foot_position`] with the configuration's angles already evaluated.
pub fn foot_position_at(model: &BipedModel, tr: &Angles, qe: &Vector5, foot: Foot) -> Vector2<f64> {
    let (s, c) = tr.foot(foot);
    Vector2::new(qe[3] - model.leg_length * s, qe[4] - model.leg_length * c)
}

fn foot_index(foot: Foot) -> usize {
    match foot {
        Foot::Stance => 0,
        Foot::Swing => 1,
    }
}

/// Jacobian `d p_foot / d q_e`.
pub fn foot_jacobian(model: &BipedModel, qe: &Vector5, foot: Foot) -> PointJacobian {
    foot_jacobian_at(model, &Angles::of_floating(qe), foot)
}

/// [`foot_jacobian`] with the configuration's angles already evaluated.
pub fn foot_jacobian_at(model: &BipedModel, tr: &Angles, foot: Foot) -> PointJacobian {
    let (s, c) = tr.foot(foot);
    let l = model.leg_length;
    let mut j = PointJacobian::zeros();
    let cols: &[usize] = match foot {
        Foot::Stance => &[0],
        Foot::Swing => &[0, 1],
    };
    for &col in cols {
        j[(0, col)] = -l * c;
        j[(1, col)] = l * s;
    }
    j[(0, 3)] = 1.0;
    j[(1, 4)] = 1.0;
    j
}

/// `J'(q_e) q_e'` of a foot: the foot acceleration when `q_e'' = 0`.
pub fn foot_bias_acceleration(model: &BipedModel, qe: &Vector5, qde: &Vector5, foot: Foot) -> Vector2<f64> {
    foot_bias_acceleration_at(model, &Angles::of_floating(qe), qde, foot)
}

/// [`foot_bias_acceleration`] with the configuration's angles already evaluated.
pub fn foot_bias_acceleration_at(model: &BipedModel, tr: &Angles, qde: &Vector5, foot: Foot) -> Vector2<f64> {
    let dphi = match foot {
        Foot::Stance => qde[0],
        Foot::Swing => qde[0] + qde[1],
    };
    let (s, c) = tr.foot(foot);
    model.leg_length * dphi * dphi * Vector2::new(s, c)
}

/// Velocity of a foot [m/s].
pub fn foot_velocity(model: &BipedModel, qe: &Vector5, qde: &Vector5, foot: Foot) -> Vector2<f64> {
    foot_jacobian(model, qe, foot) * qde
}

/// Torso point mass position [m].
pub fn torso_position(model: &BipedModel, qe: &Vector5) -> Vector2<f64> {
    let phi = qe[0] + qe[1] + qe[2];
    {
        let (s, c) = sin_cos(phi);
        Vector2::new(qe[3] + model.torso_com * s, qe[4] + model.torso_com * c)
    }
}

/// Centre-of-mass position [m].
pub fn com_position(model: &BipedModel, qe: &Vector5) -> Vector2<f64> {
    let (_, ma) = floating_moments(model);
    let phi = absolute_angles(&qe.fixed_rows::<3>(0).into_owned());
    let mut p = Vector2::new(qe[3], qe[4]);
    for k in 0..3 {
        let (s, c) = sin_cos(phi[k]);
        p += ma[k] / model.total_mass() * Vector2::new(s, c);
    }
    p
}

/// Centre-of-mass acceleration for given floating accelerations [m/s^2].
pub fn com_acceleration(model: &BipedModel, qe: &Vector5, qde: &Vector5, qdde: &Vector5) -> Vector2<f64> {
    com_acceleration_at(model, &Angles::of_floating(qe), qde, qdde)
}

/// [`com_acceleration`] with the configuration's angles already evaluated.
pub fn com_acceleration_at(model: &BipedModel, tr: &Angles, qde: &Vector5, qdde: &Vector5) -> Vector2<f64> {
    let (_, ma) = floating_moments(model);
    let dphi = absolute_angles(&qde.fixed_rows::<3>(0).into_owned());
    let ddphi = absolute_angles(&qdde.fixed_rows::<3>(0).into_owned());
    let mut a = Vector2::new(qdde[3], qdde[4]);
    let inv_mass = 1.0 / model.total_mass();
    for k in 0..3 {
        let (s, c) = (tr.s[k], tr.c[k]);
        let w = ma[k] * inv_mass;
        a += w * (Vector2::new(c, -s) * ddphi[k] - Vector2::new(s, c) * dphi[k] * dphi[k]);
    }
    a
}

/// Kinetic and potential energy of the floating model [J]; potential is zero at `y = 0`.
pub fn floating_energy(model: &BipedModel, qe: &Vector5, qde: &Vector5) -> (f64, f64) {
    let dynamics = floating_dynamics(model, qe, qde);
    let kinetic = 0.5 * qde.dot(&(dynamics.mass * qde));
    let potential = model.total_mass() * model.gravity * com_position(model, qe)[1];
    (kinetic, potential)
}

/// Kinetic and potential energy of the pinned model, stance foot at `y = 0` [J].
pub fn pinned_energy(model: &BipedModel, q: &Vector3<f64>, qd: &Vector3<f64>) -> (f64, f64) {
    let dynamics = pinned_dynamics(model, q, qd);
    let kinetic = 0.5 * qd.dot(&(dynamics.mass * qd));
    let (_, ma) = pinned_moments(model);
    let phi = T * q;
    let potential = model.gravity * (0..3).map(|k| ma[k] * sin_cos(phi[k]).1).sum::<f64>();
    (kinetic, potential)
}

/// Floating coordinates and velocities of the pinned state with the stance foot at `(anchor_x, 0)`.
pub fn pinned_to_floating(model: &BipedModel, q: &Vector3<f64>, qd: &Vector3<f64>, anchor_x: f64) -> (Vector5, Vector5) {
    let (s, c) = sin_cos(q[0]);
    pinned_to_floating_with(model, s, c, q, qd, anchor_x)
}

/// [`pinned_to_floating`] with the configuration's angles already evaluated.
pub fn pinned_to_floating_at(model: &BipedModel, tr: &Angles, q: &Vector3<f64>, qd: &Vector3<f64>, anchor_x: f64) -> (Vector5, Vector5) {
    pinned_to_floating_with(model, tr.s[0], tr.c[0], q, qd, anchor_x)
}

fn pinned_to_floating_with(model: &BipedModel, s: f64, c: f64, q: &Vector3<f64>, qd: &Vector3<f64>, anchor_x: f64) -> (Vector5, Vector5) {
    let l = model.leg_length;
    let qe = Vector5::new(q[0], q[1], q[2], anchor_x + l * s, l * c);
    let qde = Vector5::new(qd[0], qd[1], qd[2], l * c * qd[0], -l * s * qd[0]);
    (qe, qde)
}

/// Pinned generalized force `E^T Q_e`, with `E = d q_e / d q` on the pinned manifold.
pub fn restrict_to_pinned(model: &BipedModel, q1: f64, generalized: &Vector5) -> Vector3<f64> {
    let (s, c) = sin_cos(q1);
    restrict_with(model, s, c, generalized)
}

/// [`restrict_to_pinned`] with the configuration's angles already evaluated.
pub fn restrict_to_pinned_at(model: &BipedModel, tr: &Angles, generalized: &Vector5) -> Vector3<f64> {
    restrict_with(model, tr.s[0], tr.c[0], generalized)
}

fn restrict_with(model: &BipedModel, s: f64, c: f64, generalized: &Vector5) -> Vector3<f64> {
    let l = model.leg_length;
    Vector3::new(generalized[0] + l * (c * generalized[3] - s * generalized[4]), generalized[1], generalized[2])
}

/// Floating accelerations of the pinned motion: `q_e'' = E q'' + E' q'`.
pub fn pinned_accel_to_floating(model: &BipedModel, q: &Vector3<f64>, qd: &Vector3<f64>, qdd: &Vector3<f64>) -> Vector5 {
    let (s, c) = sin_cos(q[0]);
    pinned_accel_to_floating_with(model, s, c, qd, qdd)
}

/// [`pinned_accel_to_floating`] with the configuration's angles already evaluated.
pub fn pinned_accel_to_floating_at(model: &BipedModel, tr: &Angles, qd: &Vector3<f64>, qdd: &Vector3<f64>) -> Vector5 {
    pinned_accel_to_floating_with(model, tr.s[0], tr.c[0], qd, qdd)
}

fn pinned_accel_to_floating_with(model: &BipedModel, s: f64, c: f64, qd: &Vector3<f64>, qdd: &Vector3<f64>) -> Vector5 {
    let l = model.leg_length;
    Vector5::new(
        qdd[0],
        qdd[1],
        qdd[2],
        l * (c * qdd[0] - s * qd[0] * qd[0]),
        -l * (s * qdd[0] + c * qd[0] * qd[0]),
    )
}

/// The net thrust acting on the robot: force and floating generalized force.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ThrustLoad {
    /// Sum of the thruster forces in the world frame [N].
    pub force: Vector2<f64>,
    /// `sum_i J_i^T F_i` over the thruster mount points.
    pub generalized: Vector5,
}

/// Thrust load of the given thruster magnitudes [N] (already saturated) at this configuration.
pub fn thrust_load(model: &BipedModel, qe: &Vector5, thrust: &[f64]) -> ThrustLoad {
    thrust_load_at(model, &Angles::of_floating(qe), thrust)
}

/// [`thrust_load`] with the configuration's angles already evaluated.
pub fn thrust_load_at(model: &BipedModel, tr: &Angles, thrust: &[f64]) -> ThrustLoad {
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
        let model = BipedModel { hip_mass: 0.31, leg_mass: 0.07, torso_mass: 0.23, leg_length: 0.41, leg_com: 0.17, torso_com: 0.13, ..BipedModel::default() };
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
