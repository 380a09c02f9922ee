//! Explicit reference governor (ERG) of the single-support controller (paper, "SS phase control",
//! after Garone and Nicotra 2015). Equations as implemented and every choice against the paper:
//! `docs/MODEL.md`, "Explicit reference governor".
//!
//! Instead of the designed velocity reference `r = d h_d / dt = h_d'(theta) theta'`, the joints
//! track a governed reference `w` (one entry per actuated joint, rad/s):
//!
//! - outputs `y = q_a - h_d(theta)`, `e = q_a' - w`, PD term `v = -K_P y - K_D e`;
//! - desired motion: the HZD target with `w` in the damping term plus the attraction,
//!   `q_a'' - (h_d' / span) q1'' = h_d'' theta'^2 + v + Delta rho`, whose torque on the partitioned
//!   pinned dynamics is the affine map `u_des = G (v + Delta rho) + u_0` ([`TorqueMap`]);
//! - the limit is imposed through the reference: `u = sat(u_des, u_max)`, `q_a'' = beta_1^-1 (u - beta_2)`,
//!   `w' = q_a'' - v`, so the law is the paper's `u = beta_1 (w' + v) + beta_2`
//!   ([`CollocatedDynamics`]; an [`OutputTarget`] with zero coupling). Unsaturated, `w' = r' + Delta rho`;
//! - Lyapunov function `V = (x_a - x_w)^T P (x_a - x_w)`, `x_a = (q_a, q_a')`, reference point
//!   `x_w = (h_d(theta), w)`, `P = diag(K_P / 2, 1 / 2)` per joint (the error energy);
//! - twelve linear constraints `c_i(x_a) = g_i . x_a + d_i >= 0` ([`CONSTRAINT_NAMES`]) from
//!   `|q_a| <= q_max`, `|q_a'| <= qd_max`, `|u| <= u_max`, the torque rows being the law with
//!   `Delta = 0` and the map frozen at the current state;
//! - threshold `Gamma(w) = (max(0, min_i c_i(x_w) / |g_i|_{P^-1}))^2`, the squared P-metric distance
//!   from the reference point to the nearest constraint boundary, so that `V <= Gamma` implies every
//!   `c_i(x_a) >= 0`;
//! - dynamic safety margin `Delta` ([`safety_margin`]) and smoothed attraction
//!   `rho = (r - w) / max(|r - w|, eta)` ([`attraction`]).
//!
//! Everything here is a pure function of immutable parameters and the state; nothing allocates.

use nalgebra::{Matrix2, SVector, Vector2, Vector3};

use crate::control::hzd::{ControlParams, OutputTarget};
use crate::error::{require_positive, BipedError};
use crate::model::gait::Gait;
use crate::physics::dynamics::PinnedDynamics;

/// `x_a = (q2, q3, q2', q3')`, the actuated state.
pub type Vector4 = SVector<f64, 4>;

/// Number of constraint rows.
pub const N_CONSTRAINTS: usize = 12;

/// Names of the constraint rows, in the order of [`GovernorEval::margins`]: each row is
/// `limit - (signed quantity) >= 0`.
pub const CONSTRAINT_NAMES: [&str; N_CONSTRAINTS] = [
    "q2 <= q_max",
    "q2 >= -q_max",
    "q3 <= q_max",
    "q3 >= -q_max",
    "q2' <= qd_max",
    "q2' >= -qd_max",
    "q3' <= qd_max",
    "q3' >= -qd_max",
    "u2 <= u_max",
    "u2 >= -u_max",
    "u3 <= u_max",
    "u3 >= -u_max",
];

/// Named single-support hip-torque limits for the paper's Fig. 9 comparison (generous, moderate,
/// conservative), scaled to this 0.7 kg robot: the paper's 30/15/10 N m would never bind here.
///
/// The paper limits "the joint control actions during the SS phase" (the ERG is a single-support
/// construct; the DS window's NMPC has its own input bound `eta_max`), so `studies::fig9::preset_system` sets
/// the preset as the single-support limit `ControlParams::single_support_torque_limit` and leaves
/// the actuator limit `BipedModel::torque_limit` (5 N m by default, the window's bound) alone: a
/// continuous rating for the ~0.23 s stance and a peak rating for the 20 ms window.
/// `studies::fig9::preset_system_both_phases` limits the window too (the earlier reading, kept for comparison).
///
/// Measured on the default gait (docs/MODEL.md §12 and §13): holding the nominal single-support
/// orbit needs 0.804 N m at the end of the step (so the conservative preset forces the state off
/// the orbit before every impact, the moderate one does not), the settled walk's window needs
/// 1.49 N m shortly after the impact (the scenario starts' first windows up to 1.75 N m), and from
/// the perturbed starts of the scenarios single support commands up to 0.75 N m with a generous
/// limit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TorqueLimitPreset {
    /// 5.0 N m: never binds (the model's default torque limit).
    Generous,
    /// 0.85 N m: binds in single support once the gait has been perturbed or slowed (the plain
    /// controller commands up to 0.94 N m in the scenarios with the window limited too); covers the
    /// nominal orbit (0.804 N m).
    Moderate,
    /// 0.75 N m: below the nominal orbit's 0.804 N m, so it binds at the end of every single
    /// support (the plain controller commands up to 1.175 N m in the scenarios with the window
    /// limited too).
    Conservative,
}

impl TorqueLimitPreset {
    /// The three presets, generous first.
    pub const ALL: [Self; 3] = [Self::Generous, Self::Moderate, Self::Conservative];

    /// Single-support hip-torque limit `u_max` of the preset [N m].
    pub fn torque_limit(self) -> f64 {
        match self {
            Self::Generous => 5.0,
            Self::Moderate => 0.85,
            Self::Conservative => 0.75,
        }
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Generous => "generous",
            Self::Moderate => "moderate",
            Self::Conservative => "conservative",
        }
    }
}

/// Parameters of the explicit reference governor. The torque limit `u_max` is not one of them: it
/// is the effective single-support limit `Biped::single_support_torque_limit`, one number for the
/// ERG and the saturation behind it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GovernorParams {
    /// Whether the single-support controller is governed (default: true). Off: the plain HZD law
    /// `y'' = -K_P y - K_D y'` with saturation, exactly as without the governor.
    pub enabled: bool,
    /// Gain `kappa` of the dynamic safety margin `kappa (Gamma - V)` [1/rad] (default: 2000).
    pub kappa: f64,
    /// Largest dynamic safety margin, the fastest rate at which the attraction closes the gap
    /// `w - r` [rad/s^2] (default: 150). Bounds the governor's own rate `max_margin / attraction_width`
    /// (500 1/s) for the fixed-step RK4 at 1 ms.
    pub max_margin: f64,
    /// Largest margin while `V > Gamma` (outside the threshold, e.g. right after an impact) [rad/s^2]
    /// (default: 30); see [`safety_margin`].
    pub recovery_margin: f64,
    /// Smoothing width `eta` of the attraction `rho = (r - w) / max(|r - w|, eta)` [rad/s]
    /// (default: 0.3). Replaces the paper's `sign(r - w)`, which chatters.
    pub attraction_width: f64,
    /// Joint-angle limit `|q2|, |q3| <= q_max` \[rad\] (default: 1.5).
    pub q_max: f64,
    /// Joint-velocity limit `|q2'|, |q3'| <= qd_max` [rad/s] (default: 12).
    pub qd_max: f64,
}

impl Default for GovernorParams {
    fn default() -> Self {
        Self { enabled: true, kappa: 2000.0, max_margin: 150.0, recovery_margin: 30.0, attraction_width: 0.3, q_max: 1.5, qd_max: 12.0 }
    }
}

impl GovernorParams {
    /// The governor switched off (plain HZD law with saturation).
    pub fn disabled() -> Self {
        Self { enabled: false, ..Self::default() }
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), BipedError> {
        require_positive(&[
            ("governor.kappa", self.kappa),
            ("governor.max_margin", self.max_margin),
            ("governor.recovery_margin", self.recovery_margin),
            ("governor.attraction_width", self.attraction_width),
            ("governor.q_max", self.q_max),
            ("governor.qd_max", self.qd_max),
        ])
    }
}

/// The pinned dynamics partitioned as in the paper, `[D1 D2; D3 D4] (q1'', q_a'') + (H1, H2) = (0, u)`,
/// solved for the torque that produces a given `q_a''`: `u = beta_1 q_a'' + beta_2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollocatedDynamics {
    /// `beta_1 = D4 - D3 D1^-1 D2` [kg m^2].
    pub beta1: Matrix2<f64>,
    /// `beta_2 = H2 - D3 D1^-1 H1` [N m]: the torque that holds `q_a'' = 0`.
    pub beta2: Vector2<f64>,
    /// `D1` [kg m^2].
    pub d1: f64,
    /// `D2` (the `q_a''` coefficients of the unactuated row) [kg m^2].
    pub d2: Vector2<f64>,
    /// `H1` [N m].
    pub h1: f64,
    /// `D2 / D1` [1] and `H1 / D1` [rad/s^2]: one division per partition instead of one per use
    /// (divisions are the slowest instructions of the inner loop).
    d2_over_d1: Vector2<f64>,
    h1_over_d1: f64,
}

/// The torque of a joint law as an affine map of its PD term: `u = gain v + offset` [N m].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TorqueMap {
    /// `d u / d v` [kg m^2].
    pub gain: Matrix2<f64>,
    /// Torque at `v = 0` [N m].
    pub offset: Vector2<f64>,
}

impl TorqueMap {
    /// `gain v + offset`.
    pub fn torque(&self, v: &Vector2<f64>) -> Vector2<f64> {
        self.gain * v + self.offset
    }
}

impl CollocatedDynamics {
    /// Partitions the pinned dynamics (`D1` is the scalar `D[0][0] > 0`).
    pub fn new(pinned: &PinnedDynamics) -> Result<Self, BipedError> {
        let d = &pinned.mass;
        let h = &pinned.bias;
        let d1 = d[(0, 0)];
        if !d1.is_finite() || d1 <= 0.0 {
            return Err(BipedError::Singular { what: "pinned mass matrix (D1)" });
        }
        let d2 = Vector2::new(d[(0, 1)], d[(0, 2)]); // row
        let d3 = Vector2::new(d[(1, 0)], d[(2, 0)]); // column
        let d4 = Matrix2::new(d[(1, 1)], d[(1, 2)], d[(2, 1)], d[(2, 2)]);
        let inv_d1 = 1.0 / d1;
        let d2_over_d1 = d2 * inv_d1;
        let h1_over_d1 = h[0] * inv_d1;
        let beta1 = d4 - d3 * d2_over_d1.transpose();
        let beta2 = Vector2::new(h[1], h[2]) - d3 * h1_over_d1;
        Ok(Self { beta1, beta2, d1, d2, h1: h[0], d2_over_d1, h1_over_d1 })
    }

    /// Torque producing the actuated acceleration `qa_dd` [N m].
    pub fn torque(&self, qa_dd: &Vector2<f64>) -> Vector2<f64> {
        self.beta1 * qa_dd + self.beta2
    }

    /// The torque realising the target `q_a'' - coupling q1'' = feedforward + v`, as a map of `v`:
    /// with `q1'' = -(D2 q_a'' + H1) / D1` the target reads `N q_a'' = feedforward + v - coupling H1 / D1`,
    /// `N = I + coupling D2^T / D1`, so `u = beta_1 N^-1 (feedforward + v - coupling H1 / D1) + beta_2`.
    ///
    /// `N = I + c v^T` (`v = D2 / D1`) is a rank-one update of the identity, inverted by
    /// Sherman-Morrison: `N^-1 = I - c v^T / (1 + v . c)`, singular where `1 + v . c = 0`.
    pub fn torque_map(&self, coupling: &Vector2<f64>, feedforward: &Vector2<f64>) -> Result<TorqueMap, BipedError> {
        let inv_det = 1.0 / self.decoupling_determinant(coupling)?;
        let beta1_c = self.beta1 * coupling * inv_det;
        let gain = self.beta1 - beta1_c * self.d2_over_d1.transpose();
        let offset = gain * (feedforward - coupling * self.h1_over_d1) + self.beta2;
        Ok(TorqueMap { gain, offset })
    }

    /// The actuated acceleration `q_a''` that meets the target `q_a'' - coupling q1'' = accel`
    /// (with `q1''` from the unactuated row): `N^-1 (accel - coupling H1 / D1)`, what the torque
    /// `torque_map(coupling, feedforward).torque(v)` produces for `accel = feedforward + v`.
    pub fn joint_acceleration(&self, coupling: &Vector2<f64>, accel: &Vector2<f64>) -> Result<Vector2<f64>, BipedError> {
        let det = self.decoupling_determinant(coupling)?;
        let rhs = accel - coupling * self.h1_over_d1;
        Ok(rhs - coupling * (self.d2_over_d1.dot(&rhs) / det))
    }

    /// Hip torques that realise `target` exactly (`q_a'' - coupling q1'' = accel`), before
    /// saturation [N m]: [`feedback_linearizing_torque`](crate::control::hzd::feedback_linearizing_torque)
    /// without factorising the mass matrix.
    pub fn torque_for(&self, target: &OutputTarget) -> Result<Vector2<f64>, BipedError> {
        Ok(self.torque(&self.joint_acceleration(&target.coupling, &target.accel)?))
    }

    /// `det N = 1 + D2 . coupling / D1`, checked: dimensionless, 1 without coupling; below 1e-9 in
    /// magnitude (rounding of an exactly singular `N`) the torque would be rounding noise times 1e9.
    fn decoupling_determinant(&self, coupling: &Vector2<f64>) -> Result<f64, BipedError> {
        let det = 1.0 + self.d2_over_d1.dot(coupling);
        if det.abs() < 1e-9 || !det.is_finite() {
            return Err(BipedError::Singular { what: "decoupling matrix LgLfh" });
        }
        Ok(det)
    }
}

/// Diagonal of `P` in the order of `x_a = (q2, q3, q2', q3')`: `(K_P/2, K_P/2, 1/2, 1/2)`.
pub fn lyapunov_weights(gains: &ControlParams) -> Vector4 {
    Vector4::new(0.5 * gains.kp, 0.5 * gains.kp, 0.5, 0.5)
}

/// `V = (x_a - x_w)^T P (x_a - x_w)` with diagonal `P` [rad^2/s^2].
pub fn lyapunov(p_diag: &Vector4, x_a: &Vector4, x_w: &Vector4) -> f64 {
    let e = x_a - x_w;
    e.component_mul(&e).dot(p_diag)
}

/// One linear constraint `c(x_a) = gradient . x_a + offset >= 0`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConstraintRow {
    /// `g` (units of the constrained quantity per unit of `x_a`).
    pub gradient: Vector4,
    /// `d`.
    pub offset: f64,
}

impl ConstraintRow {
    /// `c(x)`.
    pub fn value(&self, x: &Vector4) -> f64 {
        self.gradient.dot(x) + self.offset
    }

    /// P-metric distance from `x` to the boundary `c = 0`, signed (negative when violated):
    /// `c(x) / sqrt(g^T P^-1 g)` [rad/s, the unit of `sqrt(V)`].
    pub fn distance(&self, x: &Vector4, p_diag: &Vector4) -> f64 {
        let norm2: f64 = (0..4).map(|k| self.gradient[k] * self.gradient[k] / p_diag[k]).sum();
        if norm2 > 0.0 {
            self.value(x) / norm2.sqrt()
        } else if self.value(x) >= 0.0 {
            f64::INFINITY
        } else {
            f64::NEG_INFINITY
        }
    }
}

/// The constraint rows at the current state. The torque rows are the governed law
/// `u = gain (-K_P (q_a - h_d) - K_D (q_a' - w)) + offset` with the map frozen at the current state.
pub fn constraint_rows(
    params: &GovernorParams,
    gains: &ControlParams,
    u_max: f64,
    map: &TorqueMap,
    h_d: &Vector2<f64>,
    w: &Vector2<f64>,
) -> [ConstraintRow; N_CONSTRAINTS] {
    let zero = ConstraintRow { gradient: Vector4::zeros(), offset: 0.0 };
    let mut rows = [zero; N_CONSTRAINTS];
    for j in 0..2 {
        for (s, sign) in [1.0, -1.0].into_iter().enumerate() {
            // limit - sign * x >= 0
            let mut g = Vector4::zeros();
            g[j] = -sign;
            rows[2 * j + s] = ConstraintRow { gradient: g, offset: params.q_max };
            let mut g = Vector4::zeros();
            g[2 + j] = -sign;
            rows[4 + 2 * j + s] = ConstraintRow { gradient: g, offset: params.qd_max };
            // u_j = b . (-kp q_a - kd q_a') + b . (kp h_d + kd w) + offset_j, b = row j of the gain.
            let b = Vector2::new(map.gain[(j, 0)], map.gain[(j, 1)]);
            let g = Vector4::new(gains.kp * b[0], gains.kp * b[1], gains.kd * b[0], gains.kd * b[1]) * sign;
            let u_affine = b.dot(&(gains.kp * h_d + gains.kd * w)) + map.offset[j];
            rows[8 + 2 * j + s] = ConstraintRow { gradient: g, offset: u_max - sign * u_affine };
        }
    }
    rows
}

/// `Gamma = (max(0, min_i distance_i(x_w)))^2` [rad^2/s^2].
pub fn threshold(rows: &[ConstraintRow; N_CONSTRAINTS], p_diag: &Vector4, x_w: &Vector4) -> f64 {
    // Gamma = max(min_i d_i, 0)^2 with d_i = c_i / |g_i|_P^-1: the same number without square roots.
    let p_inv = p_diag.map(|p| 1.0 / p);
    let mut gamma = f64::INFINITY;
    for r in rows {
        let value = r.value(x_w);
        if value < 0.0 {
            return 0.0; // the reference point itself violates a row
        }
        let norm2: f64 = (0..4).map(|k| r.gradient[k] * r.gradient[k] * p_inv[k]).sum();
        if norm2 > 0.0 {
            gamma = gamma.min(value * value / norm2);
        }
    }
    gamma
}

/// [`threshold`] of the rows [`constraint_rows`] builds, in closed form (the integrator's stages
/// evaluate it four times per step, and building twelve rows was a fifth of single support). At the
/// reference point `x_w = (h_d, w)` the rows of each pair `+-` differ only in sign: the angle and
/// velocity rows read `q_max - |h_d,j|` and `qd_max - |w_j|` with `|g|^2_{P^-1} = 1 / P_jj`, and the
/// torque rows read `u_max - |offset_j|` (the torque at `x_a = x_w`) with
/// `|g|^2_{P^-1} = K_P^2 (b_1^2 / P_11 + b_2^2 / P_22) + K_D^2 (b_1^2 / P_33 + b_2^2 / P_44)`, `b` row `j`
/// of the map's gain. Equal to [`threshold`] up to rounding (tested).
#[inline(always)]
pub fn threshold_closed_form(
    params: &GovernorParams,
    gains: &ControlParams,
    u_max: f64,
    map: &TorqueMap,
    p_diag: &Vector4,
    x_w: &Vector4,
) -> f64 {
    // |g|^2 of a torque row is b_1^2 w_1 + b_2^2 w_2.
    let kp2 = gains.kp * gains.kp;
    let kd2 = gains.kd * gains.kd;
    let weights = [kp2 / p_diag[0] + kd2 / p_diag[2], kp2 / p_diag[1] + kd2 / p_diag[3]];
    let mut gamma = f64::INFINITY;
    for j in 0..2 {
        let angle = params.q_max - x_w[j].abs();
        let speed = params.qd_max - x_w[2 + j].abs();
        let torque = u_max - map.offset[j].abs();
        // NaN compares false: like `threshold`, a NaN row is passed over.
        if angle < 0.0 || speed < 0.0 || torque < 0.0 {
            return 0.0; // the reference point itself violates a row
        }
        gamma = gamma.min(angle * angle * p_diag[j]).min(speed * speed * p_diag[2 + j]);
        let (b1, b2) = (map.gain[(j, 0)], map.gain[(j, 1)]);
        let norm2 = b1 * b1 * weights[0] + b2 * b2 * weights[1];
        if norm2 > 0.0 {
            gamma = gamma.min(torque * torque / norm2);
        }
    }
    gamma
}

/// Smoothed attraction towards the designed reference: `rho = (r - w) / max(|r - w|, eta)`,
/// `|rho| <= 1`, linear within `eta` of `r`.
pub fn attraction(reference: &Vector2<f64>, w: &Vector2<f64>, eta: f64) -> Vector2<f64> {
    let d = reference - w;
    d * (1.0 / d.norm().max(eta))
}

/// Everything the governor computes at one state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GovernorEval {
    /// The joint target `q_a'' = w' + v` (zero coupling) [rad/s^2].
    pub target: OutputTarget,
    /// Commanded torque [N m]: `desired_torque` kept within `[-u_max, u_max]` through `w'`.
    pub torque: Vector2<f64>,
    /// Torque of the governed target before the limit is imposed through `w'` [N m].
    pub desired_torque: Vector2<f64>,
    /// Governor derivative `w'` [rad/s^2].
    pub w_dot: Vector2<f64>,
    /// Designed reference `r = d h_d / dt` [rad/s].
    pub reference: Vector2<f64>,
    /// Output error `y = q_a - h_d(theta)` \[rad\].
    pub y: Vector2<f64>,
    /// Threshold `Gamma(w)` [rad^2/s^2].
    pub gamma: f64,
    /// Lyapunov function `V` [rad^2/s^2].
    pub lyapunov: f64,
    /// Dynamic safety margin `Delta` actually applied [rad/s^2].
    pub margin: f64,
    /// `c_i(x_a)` of every row of [`CONSTRAINT_NAMES`] at the current state (rad, rad/s, N m).
    pub margins: [f64; N_CONSTRAINTS],
}

/// Governor entry of a trajectory sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GovernorSample {
    /// Governed reference `w` [rad/s].
    pub w: Vector2<f64>,
    /// The governor's figures at the sample (`Gamma`, `V`, margins, `w'`, ...).
    pub eval: GovernorEval,
}

/// Dynamic safety margin `Delta` [rad/s^2]: `kappa (Gamma - V)` capped at `max_margin` while the
/// state is inside the threshold (`V <= Gamma`); outside it (an infeasible start, or the frozen-state
/// threshold moved), the recovery margin `min(recovery_margin, kappa (V - Gamma))`, continuous at
/// `V = Gamma`, so that the reference keeps converging instead of freezing an offset from `r`.
pub fn safety_margin(params: &GovernorParams, gamma: f64, lyapunov: f64) -> f64 {
    let excess = lyapunov - gamma;
    if excess <= 0.0 {
        (-params.kappa * excess).min(params.max_margin)
    } else {
        (params.kappa * excess).min(params.recovery_margin)
    }
}

/// The governed single-support controller: everything [`evaluate`] needs besides the state.
#[derive(Clone, Copy, Debug)]
pub struct GovernedLaw<'a> {
    /// The governor's parameters.
    pub governor: &'a GovernorParams,
    /// The HZD controller's gains.
    pub gains: &'a ControlParams,
    /// The gait whose virtual constraints the outputs are taken from.
    pub gait: &'a Gait,
    /// Hip-torque limit `u_max` the law keeps [N m].
    pub torque_limit: f64,
}

/// Evaluates the governed controller `law` at `(q, qd, w)` [rad, rad/s, rad/s] on the pinned
/// dynamics `pinned` at `(q, qd)`.
pub fn evaluate(
    law: &GovernedLaw,
    pinned: &PinnedDynamics,
    q: &Vector3<f64>,
    qd: &Vector3<f64>,
    w: &Vector2<f64>,
) -> Result<GovernorEval, BipedError> {
    let (params, gains, u_max) = (law.governor, law.gains, law.torque_limit);
    let (mut eval, map) = evaluate_law(law, pinned, q, qd, w)?;
    // The rows of `constraint_rows` at x_a, in closed form: the torque rows read `u_max -+ u_PD`
    // with `u_PD` the torque of the PD term alone (without the margin's pull); tested against the rows.
    let e = Vector2::new(qd[1] - w[0], qd[2] - w[1]);
    let u_pd = map.torque(&(-gains.kp * eval.y - gains.kd * e));
    for j in 0..2 {
        for (s, sign) in [1.0, -1.0].into_iter().enumerate() {
            eval.margins[2 * j + s] = params.q_max - sign * q[1 + j];
            eval.margins[4 + 2 * j + s] = params.qd_max - sign * qd[1 + j];
            eval.margins[8 + 2 * j + s] = u_max - sign * u_pd[j];
        }
    }
    Ok(eval)
}

/// [`evaluate`] without the margins `c_i(x_a)` (left NaN), and the torque map the margins are
/// computed from: the law alone is all the integrator's intermediate stages need.
#[inline(always)]
pub(crate) fn evaluate_law(
    law: &GovernedLaw,
    pinned: &PinnedDynamics,
    q: &Vector3<f64>,
    qd: &Vector3<f64>,
    w: &Vector2<f64>,
) -> Result<(GovernorEval, TorqueMap), BipedError> {
    let (params, gains, gait, u_max) = (law.governor, law.gains, law.gait, law.torque_limit);
    let part = CollocatedDynamics::new(pinned)?;
    // One division for the phase, its rate and the coupling.
    let inv_span = 1.0 / gait.phase_span();
    let theta = (q[0] - gait.q1_start) * inv_span;
    let theta_dot = qd[0] * inv_span;
    let h = gait.constraints(theta);
    let h_d = Vector2::new(h.value[0], h.value[1]);
    let coupling = Vector2::new(h.d1[0], h.d1[1]) * inv_span;
    let feedforward = Vector2::new(h.d2[0], h.d2[1]) * (theta_dot * theta_dot);
    let reference = Vector2::new(h.d1[0], h.d1[1]) * theta_dot;
    let map = part.torque_map(&coupling, &feedforward)?;
    let x_a = Vector4::new(q[1], q[2], qd[1], qd[2]);
    let x_w = Vector4::new(h_d[0], h_d[1], w[0], w[1]);
    let p = lyapunov_weights(gains);
    let gamma = threshold_closed_form(params, gains, u_max, &map, &p, &x_w);
    let v_lyap = lyapunov(&p, &x_a, &x_w);
    let y = Vector2::new(x_a[0] - h_d[0], x_a[1] - h_d[1]);
    let e = Vector2::new(x_a[2] - w[0], x_a[3] - w[1]);
    let pd = -gains.kp * y - gains.kd * e;
    let rho = attraction(&reference, w, params.attraction_width);
    let margin = safety_margin(params, gamma, v_lyap);
    // Desired: follow r (w' = r') and close the gap at the margin's rate, i.e. the HZD target
    // q_a'' - c q1'' = h_d'' theta'^2 + v + Delta rho; its torque, kept within the limit, then fixes
    // q_a'' and w' = q_a'' - v.
    let v = pd + margin * rho;
    let desired = map.torque(&v);
    let torque = crate::control::hzd::saturate(&desired, u_max);
    let qa_dd = if torque == desired {
        // Within the limit (the common case): the target's acceleration, without inverting beta_1.
        part.joint_acceleration(&coupling, &(feedforward + v))?
    } else {
        let beta1_inv = part.beta1.try_inverse().ok_or(BipedError::Singular { what: "beta_1" })?;
        beta1_inv * (torque - part.beta2)
    };
    let eval = GovernorEval {
        target: OutputTarget { coupling: Vector2::zeros(), accel: qa_dd },
        torque,
        desired_torque: desired,
        w_dot: qa_dd - pd,
        reference,
        y,
        gamma,
        lyapunov: v_lyap,
        margin,
        margins: [f64::NAN; N_CONSTRAINTS],
    };
    Ok((eval, map))
}

/// Governor state at the start of a single support: the designed reference `r = h_d'(theta) theta'`
/// clipped to `[-qd_max, qd_max]`. The governed law then starts as the plain HZD law the DS window
/// ran (no torque jump at the window end, where the friction margin is smallest), and `w` leaves
/// `r` only when a limit forces it to.
pub fn initial_reference(params: &GovernorParams, gait: &Gait, q: &Vector3<f64>, qd: &Vector3<f64>) -> Vector2<f64> {
    let h = gait.constraints(gait.phase(q[0]));
    let theta_dot = qd[0] / gait.phase_span();
    Vector2::new(h.d1[0] * theta_dot, h.d1[1] * theta_dot).map(|v| v.clamp(-params.qd_max, params.qd_max))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::hzd::feedback_linearizing_torque;
    use crate::model::params::BipedModel;
    use crate::physics::dynamics::pinned_dynamics;
    use rand::RngExt;

    fn sample_state() -> (Vector3<f64>, Vector3<f64>) {
        (Vector3::new(-0.12, 0.31, -0.6), Vector3::new(1.7, -0.8, -1.9))
    }

    #[test]
    fn collocated_torque_matches_feedback_linearisation() {
        let model = BipedModel::default();
        let (q, qd) = sample_state();
        let pinned = pinned_dynamics(&model, &q, &qd);
        let part = CollocatedDynamics::new(&pinned).unwrap();
        let accel = Vector2::new(3.0, -7.0);
        let target = OutputTarget { coupling: Vector2::zeros(), accel };
        let reference = feedback_linearizing_torque(&pinned, &Vector3::zeros(), &target).unwrap();
        assert!((part.torque(&accel) - reference).amax() < 1e-12);
        // The torque indeed produces q_a'' = accel.
        let qdd = pinned.mass.lu().solve(&(Vector3::new(0.0, reference[0], reference[1]) - pinned.bias)).unwrap();
        assert!((Vector2::new(qdd[1], qdd[2]) - accel).amax() < 1e-10);
        // With a coupling, the torque map agrees with feedback_linearizing_torque too.
        let coupling = Vector2::new(-1.4, 0.6);
        let ff = Vector2::new(1.0, 2.0);
        let map = part.torque_map(&coupling, &ff).unwrap();
        let v = Vector2::new(-4.0, 5.0);
        let target = OutputTarget { coupling, accel: ff + v };
        let reference = feedback_linearizing_torque(&pinned, &Vector3::zeros(), &target).unwrap();
        assert!((map.torque(&v) - reference).amax() < 1e-12, "{:?} {:?}", map.torque(&v), reference);
        assert!((part.torque_for(&target).unwrap() - reference).amax() < 1e-12);
        // With an external force (the thrust) folded into the bias, as the DS window does.
        let external = Vector3::new(0.3, -0.2, 0.7);
        let with_thrust = CollocatedDynamics::new(&PinnedDynamics { mass: pinned.mass, bias: pinned.bias - external }).unwrap();
        let reference_thrust = feedback_linearizing_torque(&pinned, &external, &target).unwrap();
        assert!((with_thrust.torque_for(&target).unwrap() - reference_thrust).amax() < 1e-12);
        // And `joint_acceleration` is the q_a'' that torque produces, meeting the target.
        let qa_dd = part.joint_acceleration(&coupling, &(ff + v)).unwrap();
        let qdd = pinned.mass.lu().solve(&(Vector3::new(0.0, reference[0], reference[1]) - pinned.bias)).unwrap();
        assert!((Vector2::new(qdd[1], qdd[2]) - qa_dd).amax() < 1e-10);
        assert!((qa_dd - coupling * qdd[0] - (ff + v)).amax() < 1e-10);
        // The Sherman-Morrison gain is beta_1 N^-1 with N inverted directly.
        let n = Matrix2::identity() + coupling * part.d2.transpose() / part.d1;
        assert!((map.gain - part.beta1 * n.try_inverse().unwrap()).amax() < 1e-12);
        // A coupling that makes N singular is a typed error, not a NaN.
        let singular = Vector2::new(-part.d1 / part.d2[0], 0.0);
        assert!(matches!(part.torque_map(&singular, &ff), Err(BipedError::Singular { .. })));
    }

    #[test]
    fn governed_law_is_the_hzd_law_when_w_is_the_reference() {
        let model = BipedModel::default();
        let gait = Gait::default_gait();
        let gains = ControlParams::default();
        let (q, qd) = sample_state();
        let pinned = pinned_dynamics(&model, &q, &qd);
        let r = {
            let h = gait.constraints(gait.phase(q[0]));
            Vector2::new(h.d1[0], h.d1[1]) * qd[0] / gait.phase_span()
        };
        let ev = evaluate(
            &GovernedLaw { governor: &GovernorParams::default(), gains: &gains, gait: &gait, torque_limit: 5.0 },
            &pinned,
            &q,
            &qd,
            &r,
        )
        .unwrap();
        let plain = crate::control::hzd::hzd_target(&gait, &gains, &q, &qd);
        let u = feedback_linearizing_torque(&pinned, &Vector3::zeros(), &plain).unwrap();
        assert!((ev.torque - u).amax() < 1e-10, "{:?} vs {:?}", ev.torque, u);
        // The governed target q_a'' = w' + v is the same joint acceleration.
        let qdd = pinned.mass.lu().solve(&(Vector3::new(0.0, u[0], u[1]) - pinned.bias)).unwrap();
        assert!((Vector2::new(qdd[1], qdd[2]) - ev.target.accel).amax() < 1e-9);
        assert!(ev.target.coupling == Vector2::zeros());
    }

    #[test]
    fn threshold_is_the_p_metric_distance() {
        // One velocity row: qd_max - q2' >= 0 at x_w with q2' = w: distance (qd_max - w) / sqrt(2).
        let params = GovernorParams { q_max: 100.0, ..GovernorParams::default() };
        let gains = ControlParams::default();
        let map = TorqueMap { gain: Matrix2::identity() * 1e-9, offset: Vector2::zeros() };
        let w = Vector2::new(10.0, 0.0);
        let rows = constraint_rows(&params, &gains, 1.0, &map, &Vector2::zeros(), &w);
        let p = lyapunov_weights(&gains);
        let x_w = Vector4::new(0.0, 0.0, w[0], w[1]);
        let gamma = threshold(&rows, &p, &x_w);
        let expected = (params.qd_max - 10.0) / 2f64.sqrt();
        assert!((gamma - expected * expected).abs() < 1e-9, "{gamma}");
        // Every point of the sublevel set V <= Gamma satisfies every row; a point on its boundary
        // in the direction of the binding row touches it.
        let touching = Vector4::new(0.0, 0.0, params.qd_max, 0.0);
        assert!((lyapunov(&p, &touching, &x_w) - gamma).abs() < 1e-9);
        assert!(rows[4].value(&touching).abs() < 1e-9);
    }

    #[test]
    fn sublevel_set_inside_the_constraints() {
        let model = BipedModel::default();
        let gains = ControlParams::default();
        let params = GovernorParams::default();
        let (q, qd) = sample_state();
        let pinned = pinned_dynamics(&model, &q, &qd);
        let part = CollocatedDynamics::new(&pinned).unwrap();
        let map = part.torque_map(&Vector2::new(-1.5, 0.4), &Vector2::new(2.0, -3.0)).unwrap();
        let h_d = Vector2::new(0.3, -0.62);
        let w = Vector2::new(-0.7, -1.8);
        let u_max = 1.0;
        let rows = constraint_rows(&params, &gains, u_max, &map, &h_d, &w);
        let p = lyapunov_weights(&gains);
        let x_w = Vector4::new(h_d[0], h_d[1], w[0], w[1]);
        let gamma = threshold(&rows, &p, &x_w);
        assert!(gamma > 0.0);
        // Random points on the ellipsoid V = Gamma: every row >= 0, and the torque rows agree with
        // the PD torque computed directly.
        let mut rng = crate::seeded_rng(7);
        let mut uniform = || rng.random_range(-1.0..1.0);
        for _ in 0..2000 {
            let z = Vector4::new(uniform(), uniform(), uniform(), uniform());
            let scale = (gamma / lyapunov(&p, &z, &Vector4::zeros())).sqrt();
            let x = x_w + z * scale;
            for r in &rows {
                assert!(r.value(&x) >= -1e-9);
            }
            let y = Vector2::new(x[0] - h_d[0], x[1] - h_d[1]);
            let e = Vector2::new(x[2] - w[0], x[3] - w[1]);
            let u = map.torque(&(-gains.kp * y - gains.kd * e));
            assert!((rows[8].value(&x) - (u_max - u[0])).abs() < 1e-9);
            assert!((rows[11].value(&x) - (u_max + u[1])).abs() < 1e-9);
        }
    }

    /// The closed form agrees with the twelve rows over random maps and reference points, each of
    /// the three kinds of row binding, and returns 0 where the reference point violates a row.
    #[test]
    fn closed_form_threshold_matches_the_rows() {
        let params = GovernorParams::default();
        let gains = ControlParams::default();
        let p = lyapunov_weights(&gains);
        let mut rng = crate::seeded_rng(7);
        let mut uniform = || rng.random_range(-1.0..1.0);
        let mut binding = [0usize; 3];
        let mut violated = 0;
        for _ in 0..20_000 {
            let gain = Matrix2::new(uniform(), uniform(), uniform(), uniform()) * 0.02;
            let map = TorqueMap { gain, offset: Vector2::new(uniform(), uniform()) * 1.2 };
            let h_d = Vector2::new(uniform(), uniform()) * 1.6;
            let w = Vector2::new(uniform(), uniform()) * 13.0;
            let u_max = 1.0;
            let rows = constraint_rows(&params, &gains, u_max, &map, &h_d, &w);
            let x_w = Vector4::new(h_d[0], h_d[1], w[0], w[1]);
            let rows_gamma = threshold(&rows, &p, &x_w);
            let closed = threshold_closed_form(&params, &gains, u_max, &map, &p, &x_w);
            assert!((closed - rows_gamma).abs() <= 1e-12 * rows_gamma.max(1.0), "{closed} vs {rows_gamma}");
            if rows_gamma == 0.0 {
                violated += 1;
                assert_eq!(closed, 0.0);
                continue;
            }
            let tightest = (0..N_CONSTRAINTS).min_by(|&a, &b| rows[a].distance(&x_w, &p).total_cmp(&rows[b].distance(&x_w, &p))).unwrap();
            binding[tightest / 4] += 1;
        }
        assert!(violated > 100 && binding.iter().all(|&n| n > 100), "violated {violated}, binding {binding:?}");
    }

    /// `evaluate` reports the margins in closed form: they are the rows' values at `x_a`, for the
    /// torque rows too (far from and at the limit).
    #[test]
    fn margins_are_the_rows_at_the_state() {
        let model = BipedModel::default();
        let gait = Gait::default_gait();
        let gains = ControlParams::default();
        let params = GovernorParams::default();
        let (q, qd) = sample_state();
        let pinned = pinned_dynamics(&model, &q, &qd);
        for (w, u_max) in [(Vector2::new(0.5, -1.0), 5.0), (Vector2::new(4.0, -4.0), 0.3), (Vector2::new(-2.0, 1.0), 0.8)] {
            let law = GovernedLaw { governor: &params, gains: &gains, gait: &gait, torque_limit: u_max };
            let ev = evaluate(&law, &pinned, &q, &qd, &w).unwrap();
            let (_, map) = evaluate_law(&law, &pinned, &q, &qd, &w).unwrap();
            let h_d = Vector2::new(q[1] - ev.y[0], q[2] - ev.y[1]);
            let rows = constraint_rows(&params, &gains, u_max, &map, &h_d, &w);
            let x_a = Vector4::new(q[1], q[2], qd[1], qd[2]);
            for (i, r) in rows.iter().enumerate() {
                assert!((ev.margins[i] - r.value(&x_a)).abs() < 1e-9, "row {i}: {} vs {}", ev.margins[i], r.value(&x_a));
            }
        }
    }

    #[test]
    fn attraction_is_smooth_and_bounded() {
        let r = Vector2::new(1.0, 2.0);
        assert_eq!(attraction(&r, &r, 0.3), Vector2::zeros());
        let far = attraction(&r, &Vector2::new(-5.0, 2.0), 0.3);
        assert!((far - Vector2::new(1.0, 0.0)).amax() < 1e-12);
        let near = attraction(&r, &Vector2::new(0.9, 2.0), 0.3);
        assert!((near[0] - 0.1 / 0.3).abs() < 1e-12);
    }

    #[test]
    fn governor_on_the_reference_follows_it() {
        let model = BipedModel::default();
        let gait = Gait::default_gait();
        let gains = ControlParams::default();
        let params = GovernorParams::default();
        let (q, qd) = gait.state_on_manifold(0.3, 1.7);
        let pinned = pinned_dynamics(&model, &q, &qd);
        let w = Vector2::new(qd[1], qd[2]);
        let ev = evaluate(&GovernedLaw { governor: &params, gains: &gains, gait: &gait, torque_limit: 5.0 }, &pinned, &q, &qd, &w).unwrap();
        assert!(ev.lyapunov < 1e-20);
        // w' = r' = h_d'' theta'^2 + (h_d' / span) q1'': w stays on r.
        let qdd = pinned.mass.lu().solve(&(Vector3::new(0.0, ev.torque[0], ev.torque[1]) - pinned.bias)).unwrap();
        let h = gait.constraints(gait.phase(q[0]));
        let span = gait.phase_span();
        let td = qd[0] / span;
        let r_dot = Vector2::new(h.d2[0], h.d2[1]) * td * td + Vector2::new(h.d1[0], h.d1[1]) * qdd[0] / span;
        assert!((ev.w_dot - r_dot).amax() < 1e-9, "{:?} vs {:?}", ev.w_dot, r_dot);
        assert!(ev.y.amax() < 1e-12);
        assert!((ev.reference - w).amax() < 1e-12);
        assert!(ev.gamma > 0.0);
        assert!(ev.margins.iter().all(|&m| m > 0.0));
    }

    #[test]
    fn safety_margin_is_continuous_and_capped() {
        let p = GovernorParams::default();
        assert_eq!(safety_margin(&p, 1.0, 1.0), 0.0);
        assert!((safety_margin(&p, 1.0, 1.0 - 1e-6) - p.kappa * 1e-6).abs() < 1e-12);
        assert!((safety_margin(&p, 1.0, 1.0 + 1e-6) - p.kappa * 1e-6).abs() < 1e-12);
        assert_eq!(safety_margin(&p, 10.0, 0.0), p.max_margin);
        assert_eq!(safety_margin(&p, 0.0, 10.0), p.recovery_margin);
    }

    #[test]
    fn torque_backstop_realises_the_saturated_torque() {
        // Far outside the limit the commanded torque is the box projection, and w' + v is the joint
        // acceleration that torque produces.
        let model = BipedModel::default();
        let gait = Gait::default_gait();
        let gains = ControlParams::default();
        let (q, qd) = sample_state();
        let pinned = pinned_dynamics(&model, &q, &qd);
        let w = Vector2::new(4.0, -4.0); // far from r: a large PD torque
        let ev = evaluate(
            &GovernedLaw { governor: &GovernorParams::default(), gains: &gains, gait: &gait, torque_limit: 0.3 },
            &pinned,
            &q,
            &qd,
            &w,
        )
        .unwrap();
        assert!(ev.torque.amax() <= 0.3 + 1e-12);
        let qdd = pinned.mass.lu().solve(&(Vector3::new(0.0, ev.torque[0], ev.torque[1]) - pinned.bias)).unwrap();
        assert!((Vector2::new(qdd[1], qdd[2]) - ev.target.accel).amax() < 1e-9);
        let e = Vector2::new(qd[1] - w[0], qd[2] - w[1]);
        let v = -gains.kp * ev.y - gains.kd * e;
        assert!((ev.w_dot + v - ev.target.accel).amax() < 1e-9);
    }

    #[test]
    fn validation() {
        assert!(GovernorParams::default().validate().is_ok());
        for bad in [
            GovernorParams { kappa: 0.0, ..GovernorParams::default() },
            GovernorParams { attraction_width: f64::NAN, ..GovernorParams::default() },
            GovernorParams { qd_max: -1.0, ..GovernorParams::default() },
        ] {
            assert!(bad.validate().is_err());
        }
    }
}
