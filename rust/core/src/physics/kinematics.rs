//! Kinematics of the planar three-link biped: absolute angles, positions, velocities and
//! Jacobians of the feet, the torso and the centre of mass, and the maps between the pinned
//! (stance foot fixed) and the floating (hip as base) coordinates.
//!
//! Every mass sits at `base + sum_k a_k (sin phi_k, cos phi_k)` with `phi = T q` the absolute link
//! angles (docs/MODEL.md, "Equations of motion").

use nalgebra::{Matrix3, SMatrix, Vector2, Vector3};

use crate::model::params::BipedModel;
pub use crate::model::state::Vector5;

/// 5x5 matrix of the floating model.
pub type Matrix5 = SMatrix<f64, 5, 5>;
/// Jacobian of a point with respect to the floating coordinates.
pub type PointJacobian = SMatrix<f64, 2, 5>;

/// `phi = T q`: absolute angles (stance leg, swing leg, torso) from relative coordinates.
pub(crate) const T: Matrix3<f64> = Matrix3::new(1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0);

/// The two point feet, named by their role in the current gait step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Foot {
    /// Foot of the stance leg (`q1`), `p1` in the paper.
    Stance,
    /// Foot of the swing leg (`q1 + q2`), `p2` in the paper; the rear foot during the DS window.
    Swing,
}

/// Absolute angles `(phi_stance, phi_swing, phi_torso)` \[rad\].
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
pub(crate) fn floating_moments(model: &BipedModel) -> (Matrix3<f64>, Vector3<f64>) {
    let (ml, mt, lc, lt) = (model.leg_mass, model.torso_mass, model.leg_com, model.torso_com);
    let leg = ml * lc * lc;
    (Matrix3::from_diagonal(&Vector3::new(leg, leg, mt * lt * lt)), Vector3::new(-ml * lc, -ml * lc, mt * lt))
}

/// Pinned layout: `a = [l, 0, 0; l - lc, 0, 0; l, -lc, 0; l, 0, lt]` (see [`floating_moments`]).
pub(crate) fn pinned_moments(model: &BipedModel) -> (Matrix3<f64>, Vector3<f64>) {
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
pub(crate) struct Angles {
    pub(crate) s: [f64; 3],
    pub(crate) c: [f64; 3],
    cos_diff: [[f64; 3]; 3],
    sin_diff: [[f64; 3]; 3],
}

/// Shorter name inside this module.
pub(crate) type Trig = Angles;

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
    pub(crate) fn foot(&self, foot: Foot) -> (f64, f64) {
        let k = foot_index(foot);
        (self.s[k], self.c[k])
    }
    /// `cos(phi_k - phi_j)`.
    pub(crate) fn cos_diff(&self, k: usize, j: usize) -> f64 {
        self.cos_diff[k][j]
    }
    /// `sin(phi_k - phi_j)`.
    pub(crate) fn sin_diff(&self, k: usize, j: usize) -> f64 {
        self.sin_diff[k][j]
    }
}

/// Position of a foot from the floating coordinates \[m\].
pub fn foot_position(model: &BipedModel, qe: &Vector5, foot: Foot) -> Vector2<f64> {
    foot_position_at(model, &Angles::of_floating(qe), qe, foot)
}

/// [`foot_position`] with the configuration's angles already evaluated.
pub(crate) fn foot_position_at(model: &BipedModel, tr: &Angles, qe: &Vector5, foot: Foot) -> Vector2<f64> {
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
pub(crate) fn foot_jacobian_at(model: &BipedModel, tr: &Angles, foot: Foot) -> PointJacobian {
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
pub(crate) fn foot_bias_acceleration_at(model: &BipedModel, tr: &Angles, qde: &Vector5, foot: Foot) -> Vector2<f64> {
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

/// Torso point mass position \[m\].
pub fn torso_position(model: &BipedModel, qe: &Vector5) -> Vector2<f64> {
    let phi = qe[0] + qe[1] + qe[2];
    {
        let (s, c) = sin_cos(phi);
        Vector2::new(qe[3] + model.torso_com * s, qe[4] + model.torso_com * c)
    }
}

/// Centre-of-mass position \[m\].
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
pub(crate) fn com_acceleration_at(model: &BipedModel, tr: &Angles, qde: &Vector5, qdde: &Vector5) -> Vector2<f64> {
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

/// Floating coordinates and velocities of the pinned state with the stance foot at `(anchor_x, 0)`.
pub fn pinned_to_floating(model: &BipedModel, q: &Vector3<f64>, qd: &Vector3<f64>, anchor_x: f64) -> (Vector5, Vector5) {
    let (s, c) = sin_cos(q[0]);
    pinned_to_floating_with(model, s, c, q, qd, anchor_x)
}

/// [`pinned_to_floating`] with the configuration's angles already evaluated.
pub(crate) fn pinned_to_floating_at(
    model: &BipedModel,
    tr: &Angles,
    q: &Vector3<f64>,
    qd: &Vector3<f64>,
    anchor_x: f64,
) -> (Vector5, Vector5) {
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
pub(crate) fn restrict_to_pinned_at(model: &BipedModel, tr: &Angles, generalized: &Vector5) -> Vector3<f64> {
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
pub(crate) fn pinned_accel_to_floating_at(model: &BipedModel, tr: &Angles, qd: &Vector3<f64>, qdd: &Vector3<f64>) -> Vector5 {
    pinned_accel_to_floating_with(model, tr.s[0], tr.c[0], qd, qdd)
}

fn pinned_accel_to_floating_with(model: &BipedModel, s: f64, c: f64, qd: &Vector3<f64>, qdd: &Vector3<f64>) -> Vector5 {
    let l = model.leg_length;
    Vector5::new(qdd[0], qdd[1], qdd[2], l * (c * qdd[0] - s * qd[0] * qd[0]), -l * (s * qdd[0] + c * qd[0] * qd[0]))
}
