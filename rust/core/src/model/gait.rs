//! The gait: virtual constraints `q_a = h_d(theta)` as Bezier polynomials in the normalised phase
//! `theta = (q1 - q1_start) / (q1_end - q1_start)`, and its design routine. The nominal orbit (the
//! zero dynamics through the gait's nominal start) is in `control::zero_dynamics`.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::error::BipedError;

/// Value and first two derivatives in `theta` of the two virtual constraints (q2, q3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConstraintEval {
    /// `h_d(theta)` \[rad\].
    pub value: [f64; 2],
    /// `d h_d / d theta` \[rad\].
    pub d1: [f64; 2],
    /// `d^2 h_d / d theta^2` \[rad\].
    pub d2: [f64; 2],
}

/// Parameters of the gait design routine [`GaitDesign::design`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GaitDesign {
    /// Half the inter-leg angle at impact: `q1` runs from `-alpha` to `alpha` \[rad\] (default: 0.2).
    pub step_half_angle: f64,
    /// Absolute torso angle held all step, forward lean positive \[rad\] (default: -0.45, leaning back).
    pub torso_lean: f64,
    /// Bezier control-point height of the swing-leg bump that lifts the foot \[rad\] (default: 0.08).
    pub swing_clearance: f64,
    /// Bezier degree, 4 to [`MAX_BEZIER_DEGREE`] (default: 6).
    pub degree: usize,
    /// Stance-leg velocity `q1'` at `theta = 0` on the nominal orbit [rad/s] (default: 2.0).
    pub nominal_stance_velocity: f64,
}

impl Default for GaitDesign {
    fn default() -> Self {
        Self { step_half_angle: 0.2, torso_lean: -0.45, swing_clearance: 0.08, degree: 6, nominal_stance_velocity: 2.0 }
    }
}

impl GaitDesign {
    /// Builds the virtual constraints.
    ///
    /// The swing leg mirrors the stance leg, `q2 = -2 q1`, plus a bump `-s(theta)` whose control
    /// points are `(0, -c, ..., -c, 0, c, ..., c, 0)`: antisymmetric about mid-step, so the swing foot
    /// is above ground in both halves, touches it only at mid-step (where both legs are vertical, an
    /// unavoidable scuff of rigid equal legs) and comes down with negative vertical velocity at
    /// `theta = 1`. The torso keeps the absolute angle `torso_lean`: `q3 = lean - q1 - q2`. With these,
    /// the configuration at `theta = 1`, relabelled, is exactly the one at `theta = 0`.
    pub fn design(&self) -> Result<Gait, BipedError> {
        if self.degree < 4 || self.degree > MAX_BEZIER_DEGREE {
            return Err(BipedError::InvalidParameter { name: "degree", reason: format!("from 4 to {MAX_BEZIER_DEGREE}") });
        }
        let finite = [self.step_half_angle, self.torso_lean, self.swing_clearance, self.nominal_stance_velocity];
        if finite.iter().any(|v| !v.is_finite()) || self.step_half_angle <= 0.0 || self.nominal_stance_velocity <= 0.0 {
            return Err(BipedError::InvalidParameter {
                name: "gait design",
                reason: "step_half_angle and nominal_stance_velocity must be finite and > 0".into(),
            });
        }
        let m = self.degree;
        let a = self.step_half_angle;
        let mut q2 = Vec::with_capacity(m + 1);
        let mut q3 = Vec::with_capacity(m + 1);
        for k in 0..=m {
            let q1k = -a + 2.0 * a * k as f64 / m as f64; // control points of the linear q1(theta)
            let bump = if k == 0 || k == m || 2 * k == m {
                0.0
            } else if 2 * k < m {
                -self.swing_clearance
            } else {
                self.swing_clearance
            };
            let q2k = -2.0 * q1k - bump;
            q2.push(q2k);
            q3.push(self.torso_lean - q1k - q2k);
        }
        let gait = Gait {
            name: "designed".into(),
            q1_start: -a,
            q1_end: a,
            q2_coefficients: q2,
            q3_coefficients: q3,
            nominal_stance_velocity: self.nominal_stance_velocity,
            design: Some(self.clone()),
            taylor: TaylorCache::default(),
        };
        gait.validate()?;
        Ok(gait)
    }
}

/// Virtual constraints and nominal speed of a gait (the data file the crate loads).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Gait {
    /// Name of the gait.
    pub name: String,
    /// `q1` at the start of a step, `theta = 0` \[rad\].
    pub q1_start: f64,
    /// `q1` at the end of a step, `theta = 1` \[rad\].
    pub q1_end: f64,
    /// Bezier coefficients of `h_d` for `q2` [rad] (read-only: the evaluator caches a form of them).
    q2_coefficients: Vec<f64>,
    /// Bezier coefficients of `h_d` for `q3` [rad] (read-only, as `q2_coefficients`).
    q3_coefficients: Vec<f64>,
    /// Stance-leg velocity `q1'` at `theta = 0` on the nominal orbit [rad/s].
    pub nominal_stance_velocity: f64,
    /// The design parameters that produced the gait, if it came from [`GaitDesign`].
    #[serde(default)]
    pub design: Option<GaitDesign>,
    /// The constraints in Taylor form, built on first use (see [`TaylorForm`]).
    #[serde(skip)]
    taylor: TaylorCache,
}

const DEFAULT_GAIT_JSON: &str = include_str!("../../data/default_gait.json");

impl Gait {
    /// The default gait shipped in `rust/core/data/default_gait.json`.
    pub fn default_gait() -> Self {
        Self::from_json(DEFAULT_GAIT_JSON).expect("the shipped default gait file is valid")
    }

    /// Reads a gait from JSON text.
    pub fn from_json(text: &str) -> Result<Self, BipedError> {
        let gait: Gait = serde_json::from_str(text).map_err(|e| BipedError::GaitFormat(e.to_string()))?;
        gait.validate()?;
        Ok(gait)
    }

    /// Writes the gait as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a gait serialises")
    }

    /// Checks the gait's fields.
    pub fn validate(&self) -> Result<(), BipedError> {
        let bad = |reason: &str| Err(BipedError::GaitFormat(reason.to_string()));
        let n = self.q2_coefficients.len();
        if !(2..=MAX_BEZIER_DEGREE + 1).contains(&n) || n != self.q3_coefficients.len() {
            return bad("q2 and q3 need the same number (2 to 17) of Bezier coefficients");
        }
        let values = [self.q1_start, self.q1_end, self.nominal_stance_velocity];
        if values.iter().chain(&self.q2_coefficients).chain(&self.q3_coefficients).any(|v| !v.is_finite()) {
            return bad("all gait numbers must be finite");
        }
        if self.q1_end <= self.q1_start {
            return bad("q1_end must exceed q1_start (the phase must increase)");
        }
        if self.nominal_stance_velocity <= 0.0 {
            return bad("nominal_stance_velocity must be > 0");
        }
        Ok(())
    }

    /// Bezier coefficients of `h_d` for `q2` \[rad\].
    pub fn q2_coefficients(&self) -> &[f64] {
        &self.q2_coefficients
    }

    /// Bezier coefficients of `h_d` for `q3` \[rad\].
    pub fn q3_coefficients(&self) -> &[f64] {
        &self.q3_coefficients
    }

    /// `q1_end - q1_start` \[rad\].
    pub fn phase_span(&self) -> f64 {
        self.q1_end - self.q1_start
    }

    /// Normalised phase of a stance-leg angle.
    pub fn phase(&self, q1: f64) -> f64 {
        // Times the reciprocal, as the controllers compute it (they reuse `1 / span`).
        (q1 - self.q1_start) * (1.0 / self.phase_span())
    }

    /// Evaluates `h_d` and its derivatives at `theta` (the polynomial extends past [0, 1]).
    pub fn constraints(&self, theta: f64) -> ConstraintEval {
        let (a, b) = (&self.q2_coefficients[..], &self.q3_coefficients[..]);
        // A gait with equal lengths in 2..=17 (every validated one) in Taylor form, unrolled for
        // its length; the coefficients are private, so the cached form cannot go stale.
        if let Some(taylor) = self.taylor.0.get_or_init(|| TaylorForm::of(a, b)) {
            macro_rules! fixed {
                ($($n:literal)*) => {
                    match taylor.len {
                        $($n => return taylor.evaluate::<$n>(theta),)*
                        _ => {}
                    }
                };
            }
            fixed!(2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17);
        }
        let (v2, d2a, d2b) = bezier(a, theta);
        let (v3, d3a, d3b) = bezier(b, theta);
        ConstraintEval { value: [v2, v3], d1: [d2a, d3a], d2: [d2b, d3b] }
    }

    /// The configuration on the constraint surface at phase `theta`.
    pub fn configuration(&self, theta: f64) -> Vector3<f64> {
        let h = self.constraints(theta);
        Vector3::new(self.q1_start + theta * self.phase_span(), h.value[0], h.value[1])
    }

    /// The state on the zero-dynamics manifold at phase `theta` with stance velocity `q1_dot`.
    pub fn state_on_manifold(&self, theta: f64, q1_dot: f64) -> (Vector3<f64>, Vector3<f64>) {
        let h = self.constraints(theta);
        let theta_dot = q1_dot / self.phase_span();
        (self.configuration(theta), Vector3::new(q1_dot, h.d1[0] * theta_dot, h.d1[1] * theta_dot))
    }
}

/// Largest Bezier degree the evaluator supports.
pub const MAX_BEZIER_DEGREE: usize = 16;

/// Binomial coefficients `C(n, k)` for `n <= MAX_BEZIER_DEGREE`, built at compile time.
const BINOMIAL: [[f64; MAX_BEZIER_DEGREE + 1]; MAX_BEZIER_DEGREE + 1] = {
    let mut table = [[0.0; MAX_BEZIER_DEGREE + 1]; MAX_BEZIER_DEGREE + 1];
    let mut n = 0;
    while n <= MAX_BEZIER_DEGREE {
        table[n][0] = 1.0;
        let mut k = 1;
        while k <= n {
            table[n][k] = table[n - 1][k - 1] + if k < n { table[n - 1][k] } else { 0.0 };
            k += 1;
        }
        n += 1;
    }
    table
};

/// Bezier polynomial value and first two derivatives at `s` (Bernstein form, degree `len - 1`),
/// from one table of powers and the binomial table: this sits in the controller's inner loop.
fn bezier(coeffs: &[f64], s: f64) -> (f64, f64, f64) {
    let m = coeffs.len() - 1;
    let mut pow_s = [1.0; MAX_BEZIER_DEGREE + 1];
    let mut pow_r = [1.0; MAX_BEZIER_DEGREE + 1];
    for k in 1..=m {
        pow_s[k] = pow_s[k - 1] * s;
        pow_r[k] = pow_r[k - 1] * (1.0 - s);
    }
    // Bernstein basis of degree n at k: C(n, k) s^k (1-s)^(n-k).
    let basis = |n: usize, k: usize| BINOMIAL[n][k] * pow_s[k] * pow_r[n - k];
    let mut value = 0.0;
    for (k, c) in coeffs.iter().enumerate() {
        value += c * basis(m, k);
    }
    let mut d1 = 0.0;
    for k in 0..m {
        d1 += (coeffs[k + 1] - coeffs[k]) * basis(m - 1, k);
    }
    let mut d2 = 0.0;
    for k in 0..m.saturating_sub(1) {
        d2 += (coeffs[k + 2] - 2.0 * coeffs[k + 1] + coeffs[k]) * basis(m - 2, k);
    }
    (value, m as f64 * d1, (m * m.saturating_sub(1)) as f64 * d2)
}

/// Both virtual constraints as polynomials in `u = theta - 1/2`, their Taylor expansions about the
/// middle of the step (exact: a polynomial is its own Taylor series), evaluated by Horner's rule
/// unrolled for the gait's length: about half the work of the Bernstein form for the value and two
/// derivatives of both outputs, and well conditioned over the step (`|u| <= 1/2`).
#[derive(Clone, Debug, PartialEq)]
struct TaylorForm {
    len: usize,
    /// `h^(k)(1/2) / k!` of each output, `k < len`.
    value: [[f64; MAX_BEZIER_DEGREE + 1]; 2],
    /// The same for `h'` (`len - 1` entries).
    first: [[f64; MAX_BEZIER_DEGREE + 1]; 2],
    /// The same for `h''` (`len - 2` entries).
    second: [[f64; MAX_BEZIER_DEGREE + 1]; 2],
}

impl TaylorForm {
    /// `None` unless both outputs have the same number (2 to 17) of coefficients.
    fn of(a: &[f64], b: &[f64]) -> Option<Self> {
        let len = a.len();
        if len != b.len() || !(2..=MAX_BEZIER_DEGREE + 1).contains(&len) {
            return None;
        }
        let m = len - 1;
        let mut form = Self {
            len,
            value: [[0.0; MAX_BEZIER_DEGREE + 1]; 2],
            first: [[0.0; MAX_BEZIER_DEGREE + 1]; 2],
            second: [[0.0; MAX_BEZIER_DEGREE + 1]; 2],
        };
        for (o, c) in [a, b].into_iter().enumerate() {
            // h^(k)(1/2) = m!/(m-k)! sum_i (Delta^k c)_i B_{m-k,i}(1/2), B_{n,i}(1/2) = C(n, i) / 2^n.
            let mut diff = [0.0; MAX_BEZIER_DEGREE + 1];
            diff[..len].copy_from_slice(c);
            let (mut falling, mut factorial) = (1.0, 1.0); // m!/(m-k)!, k!
            for k in 0..=m {
                let n = m - k;
                let at_half: f64 = (0..=n).map(|i| diff[i] * BINOMIAL[n][i]).sum::<f64>() / 2f64.powi(n as i32);
                form.value[o][k] = falling * at_half / factorial;
                for i in 0..n {
                    diff[i] = diff[i + 1] - diff[i];
                }
                falling *= n as f64;
                factorial *= (k + 1) as f64;
            }
            for k in 0..m {
                form.first[o][k] = (k + 1) as f64 * form.value[o][k + 1];
            }
            for k in 0..m.saturating_sub(1) {
                form.second[o][k] = (k + 1) as f64 * form.first[o][k + 1];
            }
        }
        Some(form)
    }

    /// Value and derivatives at `theta`; `N` must be `self.len`.
    fn evaluate<const N: usize>(&self, theta: f64) -> ConstraintEval {
        let u = theta - 0.5;
        let horner = |t: &[f64; MAX_BEZIER_DEGREE + 1], terms: usize| (0..terms).rev().fold(0.0, |acc, k| acc * u + t[k]);
        ConstraintEval {
            value: [horner(&self.value[0], N), horner(&self.value[1], N)],
            d1: [horner(&self.first[0], N - 1), horner(&self.first[1], N - 1)],
            d2: [horner(&self.second[0], N.saturating_sub(2)), horner(&self.second[1], N.saturating_sub(2))],
        }
    }
}

/// [`Gait`]'s lazily built [`TaylorForm`] (`None` for an invalid gait); not part of a gait's
/// identity (always equal) nor of its JSON.
#[derive(Clone, Default)]
struct TaylorCache(std::sync::OnceLock<Option<TaylorForm>>);

impl PartialEq for TaylorCache {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl std::fmt::Debug for TaylorCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("TaylorCache")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The derivatives of the fast evaluator match central differences of its value.
    #[test]
    fn bezier_derivatives_match_finite_differences() {
        let c = [0.3, -0.2, 0.5, 0.1, -0.4, 0.25, 0.0, 0.7];
        for &s in &[-0.1, 0.0, 0.13, 0.5, 0.87, 1.0, 1.1] {
            let (_, d1, d2) = bezier(&c, s);
            let e = 1e-5;
            let (vp, d1p, _) = bezier(&c, s + e);
            let (vm, d1m, _) = bezier(&c, s - e);
            assert!((d1 - (vp - vm) / (2.0 * e)).abs() < 1e-7, "d1 at {s}");
            assert!((d2 - (d1p - d1m) / (2.0 * e)).abs() < 1e-6, "d2 at {s}");
        }
    }

    /// The Taylor form agrees with the Bernstein form.
    #[test]
    fn taylor_form_matches_bezier() {
        let gait = Gait::default_gait();
        for &s in &[-0.1, 0.0, 0.37, 0.5, 1.0, 1.2] {
            let h = gait.constraints(s);
            for (i, c) in [&gait.q2_coefficients, &gait.q3_coefficients].into_iter().enumerate() {
                let (v, d1, d2) = bezier(c, s);
                assert!((h.value[i] - v).abs() < 1e-14 && (h.d1[i] - d1).abs() < 1e-13 && (h.d2[i] - d2).abs() < 1e-12, "at {s}");
            }
        }
        assert_eq!(Gait::default_gait(), gait, "the cache does not take part in equality");
        let short = [0.3, -0.2];
        let form = TaylorForm::of(&short, &short).unwrap();
        let h = form.evaluate::<2>(0.8);
        assert!((h.value[0] - (0.3 - 0.5 * 0.8)).abs() < 1e-15 && (h.d1[0] + 0.5).abs() < 1e-15 && h.d2[0] == 0.0);
    }

    /// Endpoint interpolation, and a linear control polygon gives a straight line.
    #[test]
    fn bezier_endpoints_and_linear_precision() {
        let c = [0.3, -0.2, 0.5, 0.1, -0.4];
        assert!((bezier(&c, 0.0).0 - 0.3).abs() < 1e-15);
        assert!((bezier(&c, 1.0).0 + 0.4).abs() < 1e-15);
        let line: Vec<f64> = (0..=6).map(|k| 1.0 + 2.0 * k as f64 / 6.0).collect();
        for &s in &[0.0, 0.2, 0.77, 1.0] {
            let (v, d1, d2) = bezier(&line, s);
            assert!((v - (1.0 + 2.0 * s)).abs() < 1e-14 && (d1 - 2.0).abs() < 1e-13 && d2.abs() < 1e-12);
        }
    }
}
