//! The NMPC controller ([`Nmpc`]): its plan between decisions and the real-time iteration that
//! steps it, one condensed QP per DS control interval.

use std::time::Instant;

use clarabel::solver::SolverStatus;

use crate::error::BipedError;
use crate::model::state::{BipedState, Phase};
use crate::policies::action::{decode_action, normalise_thrust, ActionMode};
use crate::policies::baseline::VelocityRecoveryThrust;
use crate::sim::single_support::single_support;
use crate::sim::system::Biped;
use crate::sim::window::{ds_interval, window_forces, DsAction, HipTorque};

use super::condensing::Linearisation;
use super::decision::{LabelConvergence, NmpcDecision, NmpcLabel};
use super::params::{NmpcParams, NmpcVariant};
use super::prediction::{evaluate_interval, interval_jacobians, reduced, IntervalJacobians, Rollout, Vector6};
use super::qp::CondensedQp;
use super::reference::Reference;
use super::step_to_step::{not_walking, OrbitWindow, StepToStepModel};

/// The NMPC baseline policy. Holds the previous plan between calls (warm start of the
/// real-time iteration); everything else is in `&Biped`.
#[derive(Clone, Debug)]
pub struct Nmpc {
    /// Parameters.
    pub params: NmpcParams,
    /// Plan over the rest of the window (normalised actions, one row per interval).
    plan: Vec<Vec<f64>>,
    /// Window the plan belongs to: (gait step, window start in ns) and its post-impact state.
    window: Option<((u32, u64), Vector6)>,
    /// Last applied action, for the increment penalty.
    last_action: Vec<f64>,
    /// Plan used for the first interval of a window before any QP was solved.
    initial_guess: Vec<f64>,
    /// First action of the previous window: the warm start of the next window's plan.
    previous_window_first: Option<Vec<f64>>,
    /// Jacobians by absolute interval of the window, from the latest decision that computed them
    /// (the previous window's serve the next window's start: the gait is periodic).
    jacobian_cache: Vec<Option<IntervalJacobians>>,
    /// Adapted window-end phase-velocity offset `Delta` [rad/s] (see `speed_adaptation_gain`).
    speed_offset: f64,
    /// Stance velocity `q1'` of the nominal start, the post-impact speed the adaptation aims at [rad/s].
    nominal_post_impact_speed: f64,
    /// The step-to-step model of [`NmpcVariant::AcrossImpact`] (absent for the window-only NMPC).
    step_to_step: Option<Box<StepToStepModel>>,
}

impl Nmpc {
    /// Builds the NMPC for `sys`. The first window's plan starts from the default thrust law's
    /// level at the nominal start (then every window starts from the previous window's first action).
    /// [`NmpcVariant::AcrossImpact`] also walks the window-only NMPC onto its periodic orbit and
    /// linearises the step-to-step map about it ([`StepToStepModel`]); it fails if that walk does.
    pub fn new(sys: &Biped, params: NmpcParams) -> Result<Self, BipedError> {
        params.validate()?;
        let step_to_step = match params.variant {
            NmpcVariant::WindowOnly => None,
            NmpcVariant::AcrossImpact => {
                let mut helper = Self::new(sys, NmpcParams { variant: NmpcVariant::WindowOnly, ..params.clone() })?;
                let orbit = helper.walk_to_orbit(sys)?;
                Some(Box::new(StepToStepModel::build(sys, &params, orbit)?))
            }
        };
        let level = VelocityRecoveryThrust::default().level(sys, &sys.nominal_start())?;
        let thrust: Vec<f64> = sys.model().thrusters.iter().map(|t| level * t.max_thrust).collect();
        let m = params.mode.dim(sys.model());
        let mut guess = vec![0.0; m];
        for (i, g) in guess.iter_mut().enumerate().take(sys.model().thrusters.len()) {
            *g = normalise_thrust(sys.model(), i, thrust[i]);
        }
        Ok(Self {
            params,
            plan: Vec::new(),
            window: None,
            last_action: guess.clone(),
            initial_guess: guess,
            previous_window_first: None,
            jacobian_cache: Vec::new(),
            speed_offset: 0.0,
            nominal_post_impact_speed: sys.nominal_start().qde[0],
            step_to_step,
        })
    }

    /// The step-to-step model of [`NmpcVariant::AcrossImpact`] (`None` for the window-only NMPC).
    pub fn step_to_step(&self) -> Option<&StepToStepModel> {
        self.step_to_step.as_deref()
    }

    /// Forgets the plan (call at episode start).
    pub fn reset(&mut self) {
        self.plan.clear();
        self.window = None;
        self.last_action = self.initial_guess.clone();
        self.previous_window_first = None;
        self.jacobian_cache.clear();
        self.speed_offset = 0.0;
    }

    /// Decides the normalised action for the DS interval starting at `state` (which must be in
    /// the window). Never fails on a solver problem: it falls back to the shifted previous plan.
    ///
    /// One real-time iteration: prepare the plan (a new window's warm start, else the shifted
    /// plan), roll it out with its Jacobians, condense the QP about it, solve, and step the plan.
    pub fn decide(&mut self, sys: &Biped, state: &BipedState) -> Result<NmpcDecision, BipedError> {
        let t0 = Instant::now();
        let Phase::Window { interval } = state.phase else {
            return Err(BipedError::WrongPhase("the NMPC acts inside the DS window".into()));
        };
        let k = interval as usize;
        let horizon = self.prepare_plan(sys, state, k)?;
        let rollout = self.roll_out_plan(sys, state, k, horizon)?;
        if rollout.values.is_empty() {
            return Ok(self.fallback("plan infeasible at the first interval", t0));
        }
        let qp = self.build_qp(sys, k, &rollout)?;
        let (solver, qp_time) = match qp.solve(&self.params)? {
            Ok(solved) => solved,
            Err(setup) => return Ok(self.fallback(&setup, t0)),
        };
        let solution = &solver.solution;
        if !matches!(solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved) || solution.x.iter().any(|v| !v.is_finite()) {
            let mut d = self.fallback(&format!("{:?}", solution.status), t0);
            d.qp_time = qp_time;
            d.qp_variables = qp.variables();
            d.qp_constraints = qp.constraints();
            d.iterations = solution.iterations;
            return Ok(d);
        }
        let action = self.step_plan(&solution.x, rollout.values.len(), self.params.mode.dim(sys.model()), k);
        Ok(NmpcDecision {
            action,
            status: format!("{:?}", solution.status),
            fallback: false,
            solve_time: t0.elapsed().as_secs_f64(),
            qp_time,
            qp_variables: qp.variables(),
            qp_constraints: qp.constraints(),
            iterations: solution.iterations,
        })
    }

    /// The label of `state` (inside the window) independent of any history: this NMPC's problem
    /// posed at `state` alone and solved to convergence. Call on a fresh or [`Nmpc::reset`] NMPC:
    /// the window starts at `state` (the reference anchored there, no speed offset adapted), the
    /// plan cold-starts from the initial guess, the increment cost is taken about
    /// `previous_action` (the env's last applied action), and the QP step is repeated at `state`,
    /// each about the plan the previous one left, with fresh Jacobians, until the plan moves by at
    /// most `convergence.tolerance`.
    pub fn converged_label(
        &mut self,
        sys: &Biped,
        state: &BipedState,
        previous_action: &[f64],
        convergence: &LabelConvergence,
    ) -> Result<NmpcLabel, BipedError> {
        let Phase::Window { interval } = state.phase else {
            return Err(BipedError::WrongPhase("the NMPC acts inside the DS window".into()));
        };
        let m = self.params.mode.dim(sys.model());
        if previous_action.len() != m {
            return Err(BipedError::WrongLength { what: "previous action", expected: m, got: previous_action.len() });
        }
        let k = interval as usize;
        let horizon = self.prepare_plan(sys, state, k)?;
        let total = sys.settings().window_intervals as usize;
        let mut label = NmpcLabel { action: self.plan[0].clone(), iterations: 0, converged: false, last_change: f64::INFINITY };
        while label.iterations < convergence.max_iterations {
            self.last_action = previous_action.to_vec();
            self.jacobian_cache = vec![None; total];
            let rollout = self.roll_out_plan(sys, state, k, horizon)?;
            if rollout.values.is_empty() {
                break;
            }
            let qp = self.build_qp(sys, k, &rollout)?;
            let Ok((solver, _)) = qp.solve(&self.params)? else { break };
            let solution = &solver.solution;
            if !matches!(solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved) || solution.x.iter().any(|v| !v.is_finite()) {
                break;
            }
            let before = self.plan.clone();
            label.action = self.step_plan(&solution.x, rollout.values.len(), m, k);
            label.iterations += 1;
            label.last_change =
                self.plan.iter().zip(&before).flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs())).fold(0.0, f64::max);
            if label.last_change <= convergence.tolerance {
                label.converged = true;
                break;
            }
        }
        Ok(label)
    }

    /// Makes the plan cover the horizon from interval `k` of the window `state` is in: a new
    /// window anchors a fresh plan ([`Self::start_window`]), otherwise the plan drops its head (the
    /// interval just applied); the tail is padded with its last action. Returns the horizon
    /// [intervals].
    fn prepare_plan(&mut self, sys: &Biped, state: &BipedState, k: usize) -> Result<usize, BipedError> {
        let total = sys.settings().window_intervals as usize;
        let remaining = total - k;
        let horizon = self.params.horizon.map_or(remaining, |h| h.min(remaining));
        let key = state.window_key(sys.settings().ds_interval).expect("inside the window");
        if self.window.map(|w| w.0) != Some(key) {
            self.start_window(sys, state, key, remaining)?;
        } else if !self.plan.is_empty() {
            // Shift: the head was applied in the previous interval.
            self.plan.remove(0);
        }
        self.jacobian_cache.resize(total, None);
        while self.plan.len() < horizon {
            let last = self.plan.last().cloned().unwrap_or_else(|| self.initial_guess.clone());
            self.plan.push(last);
        }
        Ok(horizon)
    }

    /// A new window (`key`) starts at `state`: the window-end speed offset adapts to the
    /// post-impact speed (after the first window), the post-impact state anchors the reference,
    /// and the `remaining` intervals start from the previous window's first action (the first
    /// window: the initial guess, with the built-in law's hip torques in full mode).
    fn start_window(&mut self, sys: &Biped, state: &BipedState, key: (u32, u64), remaining: usize) -> Result<(), BipedError> {
        // The post-impact state anchors the reference; warm start from the previous window.
        if self.window.is_some() {
            let deficit = self.nominal_post_impact_speed - state.qde[0];
            let bound = self.params.max_speed_offset;
            self.speed_offset = (self.speed_offset + self.params.speed_adaptation_gain * deficit).clamp(-bound, bound);
        }
        self.window = Some((key, reduced(state)));
        let mut guess = self.previous_window_first.clone().unwrap_or_else(|| self.initial_guess.clone());
        if self.params.mode == ActionMode::Full && self.previous_window_first.is_none() {
            let thrust = decode_action(sys.model(), ActionMode::Thrust, &guess[..sys.model().thrusters.len()])?.thrust;
            let (_, torque) = window_forces(sys, state, &DsAction { thrust: &thrust, hip_torque: HipTorque::Builtin })?;
            let n = sys.model().thrusters.len();
            guess[n] = (torque[0] / sys.model().torque_limit).clamp(-1.0, 1.0);
            guess[n + 1] = (torque[1] / sys.model().torque_limit).clamp(-1.0, 1.0);
        }
        self.plan = vec![guess; remaining];
        Ok(())
    }

    /// The nominal rollout along the plan from `state` (interval `k`) over `horizon` intervals:
    /// each interval's values and Jacobians, fresh for the first `fresh_jacobians` intervals and
    /// cached by absolute interval behind them. Stops before the first interval that (or whose
    /// perturbed rollout) terminates.
    fn roll_out_plan(&mut self, sys: &Biped, state: &BipedState, k: usize, horizon: usize) -> Result<Rollout, BipedError> {
        let mut values = Vec::with_capacity(horizon);
        let mut jacobians: Vec<IntervalJacobians> = Vec::with_capacity(horizon);
        let mut s = state.clone();
        for j in 0..horizon {
            let Some(v) = evaluate_interval(&self.params, sys, &s, &self.plan[j])? else { break };
            let cached = self.jacobian_cache[k + j]
                .as_ref()
                .filter(|c| j >= self.params.fresh_jacobians && c.end_x.len() == v.end.len() && c.start_x.len() == v.start.len());
            let jac = match cached {
                Some(c) => c.clone(),
                None => match interval_jacobians(&self.params, sys, &s, &self.plan[j], &v)? {
                    Some(jac) => {
                        self.jacobian_cache[k + j] = Some(jac.clone());
                        jac
                    }
                    None => break,
                },
            };
            s = v.next.clone();
            values.push(v);
            jacobians.push(jac);
        }
        Ok(Rollout { values, jacobians })
    }

    /// The decision without a QP step: the plan's head (the shifted previous plan), flagged, with
    /// `status` saying why.
    fn fallback(&mut self, status: &str, t0: Instant) -> NmpcDecision {
        let action = self.plan.first().cloned().unwrap_or_else(|| self.initial_guess.clone());
        self.last_action = action.clone();
        NmpcDecision {
            action,
            status: status.into(),
            fallback: true,
            solve_time: t0.elapsed().as_secs_f64(),
            qp_time: 0.0,
            qp_variables: 0,
            qp_constraints: 0,
            iterations: 0,
        }
    }

    /// The condensed QP about the plan from interval `k` on and `rollout` along it.
    fn build_qp(&self, sys: &Biped, k: usize, rollout: &Rollout) -> Result<CondensedQp, BipedError> {
        let lin = Linearisation::new(sys, &self.params, k, &self.plan, &self.last_action, rollout);
        let reference = Reference { window_start: self.window.expect("set by prepare_plan").1, speed_offset: self.speed_offset };
        CondensedQp::build(&lin, &reference, self.step_to_step.as_deref())
    }

    /// Steps the plan's first `n` intervals (`m` actions each) by the QP solution `z` (clipped to
    /// the box) and returns its head, the action to apply (kept for the increment cost; the warm
    /// start of the next window when `k == 0`).
    fn step_plan(&mut self, z: &[f64], n: usize, m: usize, k: usize) -> Vec<f64> {
        for j in 0..n {
            for c in 0..m {
                self.plan[j][c] = (self.plan[j][c] + z[j * m + c]).clamp(-1.0, 1.0);
            }
        }
        let action = self.plan[0].clone();
        self.last_action = action.clone();
        if k == 0 {
            self.previous_window_first = Some(action.clone());
        }
        action
    }

    /// The last window of `impact_orbit_steps` gait steps of this (window-only) NMPC from the
    /// nominal start: each interval's start state and action, the window-end state and the speed
    /// offset adapted by then.
    fn walk_to_orbit(&mut self, sys: &Biped) -> Result<OrbitWindow, BipedError> {
        let (mode, steps) = (self.params.mode, self.params.impact_orbit_steps);
        let mut s = sys.nominal_start();
        let mut window: Vec<(BipedState, Vec<f64>)> = Vec::new();
        for _ in 0..steps {
            window.clear();
            while let Phase::Window { .. } = s.phase {
                let action = self.decide(sys, &s)?.action;
                let d = decode_action(sys.model(), mode, &action)?;
                let out = ds_interval(sys, &s, &DsAction { thrust: &d.thrust, hip_torque: d.hip_torque }, None)?;
                if out.termination.is_some() {
                    return Err(not_walking("a window terminated"));
                }
                window.push((s, action));
                s = out.state;
            }
            let ss = single_support(sys, &s, None)?;
            if ss.termination.is_some() {
                return Err(not_walking("a single support terminated"));
            }
            if window.len() == sys.settings().window_intervals as usize {
                // Keep the window-end state of the last window: `s` becomes the next window's start.
                window.push((s.clone(), Vec::new()));
            }
            s = ss.state;
        }
        let (orbit_window_end, _) = window.pop().ok_or_else(|| not_walking("no window recorded"))?;
        if window.is_empty() {
            return Err(not_walking("no window recorded"));
        }
        Ok(OrbitWindow { intervals: window, end: orbit_window_end, speed_offset: self.speed_offset })
    }
}
