//! A model-based thrust law for single support (`thrust_phases="gait"`): the NMPC baseline's
//! answer to pushes. A push on the hip changes the joint velocities at once, the single-support
//! controller answers at once, and the stance force jumps with it (docs/MODEL.md §14). At each
//! control interval this law chooses the least thrust that keeps the stance foot inside its cone,
//! with a reserve, in the motion as it is (which answers a push in the intervals after it) and,
//! within the push phases, right after a push of a design impulse either way (which holds the
//! pushes whose jump leaves the cone at once), and that leaves the zero dynamics' acceleration as
//! the thrusters off would (so the gait keeps its speed). docs/MODEL.md §18 has the problem as
//! solved.
//!
//! The problem is a small QP in the thrusts (and one slack), the closed loop's stance force and
//! `q1''` linearised by finite differences of [`stance_response`] and relinearised at the
//! solution (`iterations`), solved by Clarabel. When the thrusters off already keep every margin,
//! off is the optimum and no QP is solved.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use nalgebra::Vector2;

use crate::error::{require_non_negative, require_positive, BipedError};
use crate::model::state::BipedState;
use crate::physics::friction::{backed_off_friction, check_backoff};
use crate::sim::push::{PUSH_PHASE_SPAN, PUSH_PHASE_START};
use crate::sim::single_support::{stance_response, StanceResponse};
use crate::sim::system::Biped;

/// Parameters of [`stance_guard_thrust`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StanceGuardParams {
    /// Horizontal push on the hip the law guards against, either way [N s]; 0 guards the
    /// unpushed motion only. Default 0.04 N s: the bound the gait-thrust policies are trained
    /// under (`train/scenarios.py`, `hard-pushes`), so both are designed for the same disturbance.
    pub design_push: f64,
    /// Phases `theta` of single support at which a push is guarded against, `[start, end]`; before
    /// `start - phase_lead` and after `end` only the unpushed motion is. Default the env's push
    /// phases, [0.2, 0.8] (`sim::push::PUSH_PHASE_START`, `PUSH_PHASE_SPAN`): the disturbance
    /// model the learned policies train under, so both know where pushes come.
    pub design_push_phases: [f64; 2],
    /// How far before `design_push_phases[0]` the guard starts (a push may come within the
    /// interval the thrust is held for) \[phase\]. Default 0.02 (a few 2 ms intervals of the nominal
    /// gait).
    pub phase_lead: f64,
    /// Friction reserve kept in every case, `mu N - |T| >= reserve` \[N\]. Default 0.5 N: the
    /// force changes over the 2 ms interval the thrust is held for.
    pub friction_reserve: f64,
    /// The guard's friction reserve ([`crate::physics::friction`]): the relative backoff `b` of
    /// the friction coefficient the margins are taken on, `(1 - b) mu` with `mu` the planning
    /// model's, in `[0, 1)` \[1\]. Default 0 (the model's cone). A ground whose friction may be lower
    /// than the model's by up to a fraction `b` keeps every margin the backed-off cone keeps; the
    /// residual shield checks corrections on the reserve combined with its own
    /// (`residual=Residual(shield=Shield(friction_backoff=...))`, docs/MODEL.md §18).
    pub friction_backoff: f64,
    /// Smallest stance normal force kept in every case \[N\]. Default 1 N.
    pub min_normal: f64,
    /// Weight of each thrust squared [1/N^2]. Default 1e-3.
    pub weight_thrust: f64,
    /// Weight of the change of `q1''` from its value with the thrusters off, squared
    /// [(rad/s^2)^-2]. Default 1.
    pub weight_zero_dynamics: f64,
    /// Weight of the slack that makes the problem feasible when no thrust keeps every margin,
    /// linear [1/N]. Default 1e3.
    pub weight_slack: f64,
    /// Finite-difference step of the linearisation \[N\]. Default 0.5 N.
    pub fd_step: f64,
    /// Linearise-and-solve rounds (the last solution is the next round's linearisation point).
    /// Default 2.
    pub iterations: usize,
}

impl Default for StanceGuardParams {
    fn default() -> Self {
        Self {
            design_push: 0.04,
            design_push_phases: [PUSH_PHASE_START, PUSH_PHASE_START + PUSH_PHASE_SPAN],
            phase_lead: 0.02,
            friction_reserve: 0.5,
            friction_backoff: 0.0,
            min_normal: 1.0,
            weight_thrust: 1e-3,
            weight_zero_dynamics: 1.0,
            weight_slack: 1e3,
            fd_step: 0.5,
            iterations: 2,
        }
    }
}

impl StanceGuardParams {
    /// Refuses non-finite or out-of-range values.
    pub fn validate(&self) -> Result<(), BipedError> {
        require_non_negative(&[
            ("design_push", self.design_push),
            ("friction_reserve", self.friction_reserve),
            ("min_normal", self.min_normal),
            ("weight_thrust", self.weight_thrust),
            ("weight_zero_dynamics", self.weight_zero_dynamics),
            ("phase_lead", self.phase_lead),
        ])?;
        require_positive(&[("weight_slack", self.weight_slack), ("fd_step", self.fd_step)])?;
        check_backoff("friction_backoff", self.friction_backoff)?;
        let [start, end] = self.design_push_phases;
        if !(start.is_finite() && end.is_finite() && start <= end) {
            return Err(BipedError::InvalidParameter {
                name: "design_push_phases",
                reason: format!("must be finite with start <= end, got [{start}, {end}]"),
            });
        }
        if self.iterations == 0 {
            return Err(BipedError::InvalidParameter { name: "iterations", reason: "must be >= 1".into() });
        }
        Ok(())
    }
}

/// What [`stance_guard_thrust`] chose.
#[derive(Clone, Debug, PartialEq)]
pub struct StanceGuardDecision {
    /// Thrust of each thruster \[N\], within its range.
    pub thrust: Vec<f64>,
    /// Smallest margin over the cases, `min(mu N - |T| - friction_reserve, N - min_normal)` \[N\],
    /// of the closed loop at the chosen thrust (not its linearisation): `>= 0` when every margin
    /// holds.
    pub worst_margin: f64,
    /// Clarabel's status of the last round, `"thrusters off suffice"` when no QP was needed, why
    /// the first QP failed (the thrusters are then off), or that a later round failed (its
    /// previous round's solution is kept).
    pub status: String,
    /// QPs solved.
    pub qp_solves: usize,
}

/// The cases the thrust must hold at phase `theta`: no push, and within the push phases a push of
/// the design impulse either way.
fn cases(params: &StanceGuardParams, theta: f64) -> Vec<Option<Vector2<f64>>> {
    let mut cases = vec![None];
    let [start, end] = params.design_push_phases;
    if params.design_push > 0.0 && theta >= start - params.phase_lead && theta <= end {
        cases.push(Some(Vector2::new(params.design_push, 0.0)));
        cases.push(Some(Vector2::new(-params.design_push, 0.0)));
    }
    cases
}

/// The constraint margins of one response [N]: friction either way and the normal force, each
/// minus what the law keeps (`>= 0` holds).
fn margins(sys: &Biped, params: &StanceGuardParams, r: &StanceResponse) -> [f64; 3] {
    let mu = backed_off_friction(params.friction_backoff, sys.model().friction);
    let (t, n) = (r.force.tangential, r.force.normal);
    [mu * n - t - params.friction_reserve, mu * n + t - params.friction_reserve, n - params.min_normal]
}

/// The thrust of the stance guard at `state` (in single support) on the system `sys` (the model the
/// controller plans on).
pub fn stance_guard_thrust(sys: &Biped, state: &BipedState, params: &StanceGuardParams) -> Result<StanceGuardDecision, BipedError> {
    params.validate()?;
    let thrusters = &sys.model().thrusters;
    let n = thrusters.len();
    let cases = cases(params, sys.gait().phase(state.qe[0]));
    let off = vec![0.0; n];
    let at_off: Vec<StanceResponse> = cases.iter().map(|c| stance_response(sys, state, &off, c.as_ref())).collect::<Result<_, _>>()?;
    let worst_off = worst_of(sys, params, &at_off);
    if worst_off >= 0.0 {
        return Ok(StanceGuardDecision { thrust: off, worst_margin: worst_off, status: "thrusters off suffice".into(), qp_solves: 0 });
    }
    let q1_accel_off = at_off[0].q1_accel;
    let (lo, hi): (Vec<f64>, Vec<f64>) = thrusters.iter().map(|t| (t.min_thrust(), t.max_thrust)).unzip();
    let mut point = off.clone();
    let mut status = String::new();
    let mut solves = 0;
    for _ in 0..params.iterations {
        let base: Vec<StanceResponse> = if solves == 0 {
            at_off.clone()
        } else {
            cases.iter().map(|c| stance_response(sys, state, &point, c.as_ref())).collect::<Result<_, _>>()?
        };
        // Forward differences, stepping back from the upper bound.
        let mut slopes = Vec::with_capacity(n);
        for i in 0..n {
            let step = if point[i] + params.fd_step <= hi[i] { params.fd_step } else { -params.fd_step };
            let mut probe = point.clone();
            probe[i] += step;
            let moved: Vec<StanceResponse> =
                cases.iter().map(|c| stance_response(sys, state, &probe, c.as_ref())).collect::<Result<_, _>>()?;
            slopes.push((step, moved));
        }
        let round = RoundProblem { point: &point, lo: &lo, hi: &hi, base: &base, slopes: &slopes, q1_accel_off };
        match solve_qp(sys, params, &round) {
            Ok((next, s)) => {
                point = next;
                status = s;
                solves += 1;
            }
            Err(why) if solves == 0 => {
                return Ok(StanceGuardDecision { thrust: off, worst_margin: worst_off, status: why, qp_solves: 0 });
            }
            Err(why) => {
                // A later round's failure keeps the last solution, which is no worse for it.
                status = format!("round {} failed ({why}), round {solves}'s solution kept", solves + 1);
                break;
            }
        }
    }
    // The solution is kept even where its closed-loop worst margin is below the thrusters off's:
    // falling back to off there walked fewer of the large pushes (docs/MODEL.md §18).
    Ok(StanceGuardDecision { worst_margin: worst_margin(sys, state, params, &point)?, thrust: point, status, qp_solves: solves })
}

/// The guard's worst margin at `thrust`, on the closed loop (not a linearisation): the smallest
/// of `(1 - friction_backoff) mu N - |T| - friction_reserve` and `N - min_normal` \[N\] over the cases the guard holds at
/// `state`'s phase (no push, and within the push phases the design push either way). `>= 0`
/// where `thrust` keeps every margin the guard keeps. Residual actions around the guard use it
/// as their shield (`residual.shield`, docs/MODEL.md §18).
pub fn worst_margin(sys: &Biped, state: &BipedState, params: &StanceGuardParams, thrust: &[f64]) -> Result<f64, BipedError> {
    let cases = cases(params, sys.gait().phase(state.qe[0]));
    let responses: Vec<StanceResponse> = cases.iter().map(|c| stance_response(sys, state, thrust, c.as_ref())).collect::<Result<_, _>>()?;
    Ok(worst_of(sys, params, &responses))
}

/// The smallest margin of `responses` [N] ([`margins`]).
fn worst_of(sys: &Biped, params: &StanceGuardParams, responses: &[StanceResponse]) -> f64 {
    responses.iter().flat_map(|r| margins(sys, params, r)).fold(f64::INFINITY, f64::min)
}

/// What one round's QP is posed on: the closed loop linearised at a thrust, and the thrust box.
struct RoundProblem<'a> {
    /// The thrust linearised about [N], one entry per thruster.
    point: &'a [f64],
    /// Each thruster's smallest thrust [N].
    lo: &'a [f64],
    /// Each thruster's largest thrust [N].
    hi: &'a [f64],
    /// Each case's response at `point`.
    base: &'a [StanceResponse],
    /// Per thruster: the difference step [N] and each case's response at `point` moved by it.
    slopes: &'a [(f64, Vec<StanceResponse>)],
    /// `q1''` with the thrusters off and no push [rad/s^2].
    q1_accel_off: f64,
}

/// One round's QP in `z = (F_1 … F_n, s)`: minimise `w_F |F|^2 + w_z (q1''(F) - q1''_off)^2 + w_s s`
/// subject to every case's margins `m(F) >= -s` (linearised at `point`), `lo <= F <= hi`, `s >= 0`.
fn solve_qp(sys: &Biped, params: &StanceGuardParams, round: &RoundProblem) -> Result<(Vec<f64>, String), String> {
    let RoundProblem { point, lo, hi, base, slopes, q1_accel_off } = *round;
    let n = point.len();
    let nz = n + 1;
    // Cost: 1/2 z^T P z + c^T z.
    let mut p = vec![vec![0.0; nz]; nz];
    let mut c = vec![0.0; nz];
    let grad_q1: Vec<f64> = slopes.iter().map(|(step, moved)| (moved[0].q1_accel - base[0].q1_accel) / step).collect();
    // q1''(F) = base + g (F - point): the residual at F = 0 of the affine model.
    let residual = base[0].q1_accel - q1_accel_off - grad_q1.iter().zip(point).map(|(g, x)| g * x).sum::<f64>();
    for i in 0..n {
        p[i][i] += 2.0 * params.weight_thrust;
        for j in i..n {
            p[i][j] += 2.0 * params.weight_zero_dynamics * grad_q1[i] * grad_q1[j];
        }
        c[i] += 2.0 * params.weight_zero_dynamics * residual * grad_q1[i];
    }
    c[n] = params.weight_slack;
    // Constraints G z <= h.
    let mut g_rows: Vec<Vec<f64>> = Vec::new();
    let mut h: Vec<f64> = Vec::new();
    for (k, b) in base.iter().enumerate() {
        let m0 = margins(sys, params, b);
        for (row, &m0_row) in m0.iter().enumerate() {
            // m(F) = m0 + dm (F - point) >= -s  <=>  -dm F - s <= m0 - dm point.
            let mut g = vec![0.0; nz];
            let mut rhs = m0_row;
            for (i, (step, moved)) in slopes.iter().enumerate() {
                let dm = (margins(sys, params, &moved[k])[row] - m0_row) / step;
                g[i] = -dm;
                rhs -= dm * point[i];
            }
            g[n] = -1.0;
            g_rows.push(g);
            h.push(rhs);
        }
    }
    for i in 0..n {
        let mut upper = vec![0.0; nz];
        upper[i] = 1.0;
        g_rows.push(upper);
        h.push(hi[i]);
        let mut lower = vec![0.0; nz];
        lower[i] = -1.0;
        g_rows.push(lower);
        h.push(-lo[i]);
    }
    let mut slack = vec![0.0; nz];
    slack[n] = -1.0;
    g_rows.push(slack);
    h.push(0.0);
    if g_rows.iter().flatten().chain(&h).chain(p.iter().flatten()).chain(&c).any(|v| !v.is_finite()) {
        return Err("non-finite linearisation".into());
    }
    let rows = g_rows.len();
    let settings =
        DefaultSettingsBuilder::default().verbose(false).max_iter(50).build().map_err(|e| format!("clarabel settings: {e:?}"))?;
    let mut solver = DefaultSolver::new(&CscMatrix::from(&p), &c, &CscMatrix::from(&g_rows), &h, &[NonnegativeConeT(rows)], settings)
        .map_err(|e| format!("clarabel setup: {e:?}"))?;
    solver.solve();
    let status = solver.solution.status;
    if !matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) || solver.solution.x.iter().any(|v| !v.is_finite()) {
        return Err(format!("{status:?}"));
    }
    let thrust = (0..n).map(|i| solver.solution.x[i].clamp(lo[i], hi[i])).collect();
    Ok((thrust, format!("{status:?}")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::params::{BipedModel, ThrusterPreset};
    use crate::model::state::Phase;
    use crate::sim::single_support::SsRun;
    use crate::sim::window::{ds_interval, DsAction, HipTorque};

    fn pair() -> Biped {
        let model = BipedModel { thrusters: ThrusterPreset::Pair.thrusters(60.0), ..BipedModel::default() };
        Biped::default().with_model(model).unwrap()
    }

    /// The state of the nominal start's first single support at phase `theta` or just past it
    /// (the window's thrusters at 10 N each, single support without thrust).
    fn single_support_at(sys: &Biped, theta: f64) -> BipedState {
        let mut state = sys.nominal_start();
        let thrust = vec![10.0; sys.model().thrusters.len()];
        while state.phase != Phase::SingleSupport {
            state = ds_interval(sys, &state, &DsAction { thrust: &thrust, hip_torque: HipTorque::Builtin }, None).unwrap().state;
        }
        let mut run = SsRun::begin(sys, &state, None, None).unwrap();
        while sys.gait().phase(run.state().qe[0]) < theta {
            run.advance(sys, 1, None).unwrap();
            assert!(!run.finished());
        }
        run.state().clone()
    }

    /// Mid single support, the unpushed motion keeps its margins without thrust; against a
    /// 0.06 N s push the thrusters off do not, and the guard's thrust does (the margin of its
    /// solution is re-evaluated on the closed loop, not the linearisation), within the ranges.
    #[test]
    fn the_guard_thrusts_only_when_a_push_needs_it() {
        let sys = pair();
        let state = single_support_at(&sys, 0.5);
        let calm = StanceGuardParams { design_push: 0.0, ..Default::default() };
        let decision = stance_guard_thrust(&sys, &state, &calm).unwrap();
        assert_eq!((decision.thrust.as_slice(), decision.qp_solves), (&[0.0, 0.0][..], 0));
        let pushed = StanceGuardParams { design_push: 0.06, ..Default::default() };
        assert!(worst_margin(&sys, &state, &pushed, &[0.0, 0.0]).unwrap() < 0.0, "the push must threaten the foot for this test");
        let guarded = stance_guard_thrust(&sys, &state, &pushed).unwrap();
        assert!(guarded.qp_solves > 0);
        assert!(guarded.worst_margin >= 0.0, "{guarded:?}");
        assert!((worst_margin(&sys, &state, &pushed, &guarded.thrust).unwrap() - guarded.worst_margin).abs() < 1e-12);
        for (f, t) in guarded.thrust.iter().zip(&sys.model().thrusters) {
            assert!(*f >= t.min_thrust() && *f <= t.max_thrust);
        }
        // Outside the push phases only the unpushed motion is guarded.
        let early = single_support_at(&sys, 0.05);
        let off_phase = stance_guard_thrust(&sys, &early, &pushed).unwrap();
        assert_eq!(off_phase, stance_guard_thrust(&sys, &early, &calm).unwrap());
    }

    /// Over single support and design pushes up to well past what the thrusters can hold, the
    /// guard answers within the thrusters' ranges and reports its margin on the closed loop (not the
    /// linearisation).
    #[test]
    fn the_guard_reports_its_closed_loop_margin() {
        let sys = pair();
        for theta in [0.1, 0.25, 0.4, 0.55, 0.7, 0.8] {
            let state = single_support_at(&sys, theta);
            for design_push in [0.0, 0.04, 0.1, 0.3] {
                let params = StanceGuardParams { design_push, ..Default::default() };
                let d = stance_guard_thrust(&sys, &state, &params).unwrap();
                let closed_loop = worst_margin(&sys, &state, &params, &d.thrust).unwrap();
                assert!((closed_loop - d.worst_margin).abs() < 1e-12, "theta {theta}, push {design_push}: {d:?}");
                for (f, t) in d.thrust.iter().zip(&sys.model().thrusters) {
                    assert!(*f >= t.min_thrust() && *f <= t.max_thrust);
                }
            }
        }
    }

    #[test]
    fn bad_parameters_are_refused() {
        let sys = Biped::default();
        let state = single_support_at(&sys, 0.3);
        for bad in [
            StanceGuardParams { design_push: f64::NAN, ..Default::default() },
            StanceGuardParams { fd_step: 0.0, ..Default::default() },
            StanceGuardParams { iterations: 0, ..Default::default() },
            StanceGuardParams { design_push_phases: [0.8, 0.2], ..Default::default() },
            StanceGuardParams { phase_lead: -0.1, ..Default::default() },
        ] {
            assert!(matches!(stance_guard_thrust(&sys, &state, &bad), Err(BipedError::InvalidParameter { .. })));
        }
    }
}
