//! The NMPC baseline: walks inside the friction cone, beats the simple laws where it can, and
//! never fails on a solver problem.

use thruster_biped_core::studies::fig9::{preset_system, preset_system_both_phases, scenario_start};
use thruster_biped_core::{
    decode_action, ds_interval, perturbed_start, seeded_rng, single_support, ActionMode, Biped, BipedError, BipedState, ControlParams,
    DsAction, Nmpc, NmpcParams, Phase, PhaseTag, ThrustLaw, TorqueLimitPreset, Trajectory, VelocityRecoveryThrust, ZeroThrust,
};

/// Outcome of a walk: completed steps, window-end invariance errors, smallest window margins,
/// pre-impact invariance errors and the peak single-support torques.
struct Walk {
    steps: u32,
    terminated: bool,
    errors: Vec<f64>,
    min_friction_margin: f64,
    min_normal: f64,
    fallbacks: usize,
    /// Invariance error of each completed single support's pre-impact state.
    pre_impact: Vec<f64>,
    /// Largest commanded (= applied, under the governor) single-support hip torque [N m].
    peak_ss_torque: f64,
    /// Smallest single-support stance friction margin [N].
    min_ss_margin: f64,
}

enum Policy<'a> {
    Nmpc(&'a mut Nmpc),
    Law(&'a mut dyn ThrustLaw),
}

fn walk(sys: &Biped, start: &BipedState, steps: u32, mut policy: Policy) -> Walk {
    let mut w = Walk {
        steps: 0,
        terminated: false,
        errors: vec![],
        min_friction_margin: f64::INFINITY,
        min_normal: f64::INFINITY,
        fallbacks: 0,
        pre_impact: vec![],
        peak_ss_torque: 0.0,
        min_ss_margin: f64::INFINITY,
    };
    let mut s = start.clone();
    for _ in 0..steps {
        while let Phase::Window { .. } = s.phase {
            let (thrust, hip_torque) = match &mut policy {
                Policy::Nmpc(n) => {
                    let d = n.decide(sys, &s).unwrap();
                    assert!(d.action.iter().all(|a| a.is_finite() && a.abs() <= 1.0));
                    w.fallbacks += d.fallback as usize;
                    let dec = decode_action(sys.model(), n.params.mode, &d.action).unwrap();
                    (dec.thrust, dec.hip_torque)
                }
                Policy::Law(l) => {
                    let mut t = vec![0.0; sys.model().thrusters.len()];
                    l.window_thrust(sys, &s, &mut t).unwrap();
                    (t, thruster_biped_core::HipTorque::Builtin)
                }
            };
            let out = ds_interval(sys, &s, &DsAction { thrust: &thrust, hip_torque }, None).unwrap();
            w.min_friction_margin = w.min_friction_margin.min(out.min_friction_margin);
            w.min_normal = w.min_normal.min(out.min_stance_normal);
            if out.termination.is_some() {
                w.terminated = true;
                return w;
            }
            s = out.state;
        }
        w.errors.push(sys.invariance_error(&s).total);
        let mut traj = Trajectory::default();
        let ss = single_support(sys, &s, Some(&mut traj)).unwrap();
        w.peak_ss_torque = w.peak_ss_torque.max(ss.peak_commanded_torque).max(ss.peak_torque);
        w.min_ss_margin = w.min_ss_margin.min(ss.min_friction_margin);
        if ss.termination.is_some() {
            w.terminated = true;
            return w;
        }
        // The last single-support sample is the pre-impact state (recorded at the located event).
        let last = traj.samples.iter().rev().find(|x| x.phase == PhaseTag::SingleSupport).unwrap();
        let mut pre = s.clone();
        pre.qe = last.qe;
        pre.qde = last.qde;
        w.pre_impact.push(sys.invariance_error(&pre).total);
        s = ss.state;
        w.steps += 1;
    }
    w
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn starts(sys: &Biped) -> Vec<BipedState> {
    let mut v = vec![sys.nominal_start()];
    for seed in 0..3 {
        v.push(perturbed_start(sys, &mut seeded_rng(7 + seed), 0.05).unwrap());
    }
    v
}

/// With the hip torques as decision variables the NMPC drives the state to the nominal orbit in
/// the window: window-end invariance error well below the default law's and zero thrust's, with
/// the friction cone and the normal-force minimum held in every window.
#[test]
fn full_mode_walks_in_the_cone_and_beats_the_simple_laws() {
    let sys = Biped::default();
    let steps = 15;
    for start in starts(&sys) {
        let mut nmpc = Nmpc::new(&sys, NmpcParams { mode: ActionMode::Full, ..NmpcParams::default() }).unwrap();
        let n = walk(&sys, &start, steps, Policy::Nmpc(&mut nmpc));
        assert!(!n.terminated && n.steps == steps, "NMPC walked {} steps", n.steps);
        assert!(n.min_friction_margin >= 0.0 && n.min_normal > 0.0, "margin {} normal {}", n.min_friction_margin, n.min_normal);
        let d = walk(&sys, &start, steps, Policy::Law(&mut VelocityRecoveryThrust::default()));
        let z = walk(&sys, &start, steps, Policy::Law(&mut ZeroThrust));
        assert!(z.terminated, "zero thrust must fail");
        let (en, ed, ez) = (mean(&n.errors), mean(&d.errors), mean(&z.errors));
        assert!(en < 0.5 * ed, "nmpc {en} vs default {ed}");
        assert!(en < 0.5 * ez, "nmpc {en} vs zero {ez}");
    }
}

/// The acceptance run in full (`examples/nmpc_acceptance.rs` prints the same walks with
/// timings): the nominal start and 50 seeded perturbed starts (joint velocities x (1 +- 0.05), seeds
/// 1000-1049), 100 gait steps each. Both NMPC modes walk every start with no friction-cone or
/// normal-force violation and no solver fallback. Full mode's mean window-end invariance error is
/// far below the default law's and zero thrust's (measured 0.0227 / 0.0986 / 0.117,
/// docs/notebook.md); thrust only ties the default law, which is all thrust can do (docs/MODEL.md
/// §12). Zero thrust fails every start. Two threads over interleaved starts.
#[test]
fn acceptance_nominal_and_fifty_perturbed_starts_walk_a_hundred_steps() {
    let sys = Biped::default();
    let steps = 100;
    let mut inits = vec![sys.nominal_start()];
    for seed in 0..50 {
        inits.push(perturbed_start(&sys, &mut seeded_rng(1000 + seed), 0.05).unwrap());
    }
    // Per start: (full NMPC, thrust NMPC, default law, zero thrust).
    let walks: Vec<(Walk, Walk, Walk, Walk)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..2)
            .map(|t| {
                let (sys, inits) = (&sys, &inits);
                scope.spawn(move || {
                    let mut full = Nmpc::new(sys, NmpcParams { mode: ActionMode::Full, ..NmpcParams::default() }).unwrap();
                    let mut thrust = Nmpc::new(sys, NmpcParams::default()).unwrap();
                    let mut out = Vec::new();
                    for start in inits.iter().skip(t).step_by(2) {
                        full.reset();
                        thrust.reset();
                        out.push((
                            walk(sys, start, steps, Policy::Nmpc(&mut full)),
                            walk(sys, start, steps, Policy::Nmpc(&mut thrust)),
                            walk(sys, start, steps, Policy::Law(&mut VelocityRecoveryThrust::default())),
                            walk(sys, start, steps, Policy::Law(&mut ZeroThrust)),
                        ));
                    }
                    out
                })
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    assert_eq!(walks.len(), 51);
    let all = |pick: fn(&(Walk, Walk, Walk, Walk)) -> &Walk| -> Vec<f64> { walks.iter().flat_map(|w| pick(w).errors.clone()).collect() };
    for (k, (full, thrust, default, zero)) in walks.iter().enumerate() {
        for (name, w) in [("full", full), ("thrust", thrust), ("default law", default)] {
            assert!(!w.terminated && w.steps == steps, "start {k}, {name}: walked {} of {steps}", w.steps);
            assert!(
                w.min_friction_margin >= 0.0 && w.min_normal > 0.0,
                "start {k}, {name}: margin {} normal {}",
                w.min_friction_margin,
                w.min_normal
            );
        }
        assert_eq!(full.fallbacks + thrust.fallbacks, 0, "start {k}: solver fallbacks");
        assert!(zero.terminated, "start {k}: zero thrust walked {} steps", zero.steps);
    }
    let (full, thrust, default, zero) = (mean(&all(|w| &w.0)), mean(&all(|w| &w.1)), mean(&all(|w| &w.2)), mean(&all(|w| &w.3)));
    assert!(full < 0.3 * default && full < 0.3 * zero, "full {full} vs default {default}, zero {zero}");
    assert!((thrust - default).abs() < 0.01 * default && thrust < zero, "thrust {thrust} vs default {default}, zero {zero}");
}

/// Thrust only: the built-in controller linearises the joint outputs exactly, so y and y' in the
/// window do not depend on the thrust; the phase velocity is the one part of the invariance error
/// the thrust controls, and the default law zeroes it by construction. The NMPC must match it (to
/// 1%) and beat zero thrust, inside the cone.
#[test]
fn thrust_mode_matches_the_default_law_and_beats_zero_thrust() {
    let sys = Biped::default();
    let steps = 15;
    for start in starts(&sys).into_iter().take(2) {
        let mut nmpc = Nmpc::new(&sys, NmpcParams::default()).unwrap();
        let n = walk(&sys, &start, steps, Policy::Nmpc(&mut nmpc));
        assert!(!n.terminated && n.steps == steps);
        assert!(n.min_friction_margin >= 0.0 && n.min_normal > 0.0);
        assert_eq!(n.fallbacks, 0);
        let d = walk(&sys, &start, steps, Policy::Law(&mut VelocityRecoveryThrust::default()));
        let z = walk(&sys, &start, 3, Policy::Law(&mut ZeroThrust));
        let (en, ed, ez) = (mean(&n.errors), mean(&d.errors), mean(&z.errors));
        assert!((en - ed).abs() < 0.01 * ed, "nmpc {en} vs default {ed}");
        assert!(en < ez, "nmpc {en} vs zero {ez}");
    }
}

/// The ERG's conservative preset applied to BOTH phases (`preset_system_both_phases`: 0.75 N m in
/// the window too, the earlier reading of Fig. 9; docs/MODEL.md §12, "Both phases limited"): with
/// the torque-limited parameters (phase velocity weighted like the
/// outputs, window-end speed target adapted step to step) the full-mode NMPC walks 10 steps from
/// the scenario starts inside the cone, with a bounded window-end invariance error well below the
/// default law's. Measured (seeds 1, 2, 3, 4): mean 0.296 / 0.366 / 0.369 / 0.300, last step
/// 0.242 / 0.157 / 0.153 / 0.234; default law mean 0.470 / - / 0.566 / 0.479 (from seed 2 it slips
/// at t = 0: that start is outside the friction cone under the built-in window law). With the
/// default parameters it stalls in step 2-4. Not from seed 0: there the NMPC slips in the second
/// single support, with these parameters and with every phase-velocity weight from 10 up
/// (docs/MODEL.md §12), so the claim holds for four of the five seeds the docs measure.
#[test]
fn conservative_preset_full_mode_walks_with_bounded_error() {
    let sys = preset_system_both_phases(&Biped::default(), TorqueLimitPreset::Conservative, true);
    assert_eq!(sys.model().torque_limit, 0.75, "the window is limited too");
    let steps = 10;
    for seed in 1..=4 {
        let start = scenario_start(&sys, seed, 0.5).unwrap();
        let mut nmpc = Nmpc::new(&sys, NmpcParams::torque_limited(ActionMode::Full)).unwrap();
        let n = walk(&sys, &start, steps, Policy::Nmpc(&mut nmpc));
        assert!(!n.terminated && n.steps == steps, "seed {seed}: NMPC walked {} steps", n.steps);
        assert!(n.min_friction_margin >= 0.0 && n.min_normal > 0.0, "margin {} normal {}", n.min_friction_margin, n.min_normal);
        let (en, last) = (mean(&n.errors), *n.errors.last().unwrap());
        assert!(en < 0.40 && last < 0.32, "seed {seed}: mean {en}, last {last}");
        let d = walk(&sys, &start, steps, Policy::Law(&mut VelocityRecoveryThrust::default()));
        if d.errors.is_empty() {
            // The default law does not get through the first window: nothing to compare but that.
            assert!(d.terminated, "seed {seed}");
        } else {
            let ed = mean(&d.errors);
            assert!(en < 0.75 * ed, "seed {seed}: nmpc {en} vs default {ed}");
        }
    }
}

/// The paper's Fig. 9 claim, with the presets limiting single support as the paper says ("a
/// generous limit on the joint control actions during the SS phase ... a conservative
/// limitation"; `preset_system`, the window keeps the 5 N m actuator limit): under the
/// conservative preset the governed single support cannot follow the orbit (it needs 0.804 N m at
/// the end of the step), and the full-mode NMPC steers each post-impact state back so that every
/// window ends as close to the orbit as under the generous preset. Also at 0.60 N m, where single
/// support leaves the orbit much further. Measured (scenario starts 0-2 and the nominal start,
/// 20 steps; docs/MODEL.md §12, "ERG presets"):
///
/// | SS limit | pre-impact error, mean | window-end error, steps 2-20 | ratio to generous | SS peak torque |
/// |---|---|---|---|---|
/// | 5.00 (generous) | 0.00306 | 0.02268 | 1 | 0.80 N m |
/// | 0.75 (conservative) | 0.00835 | 0.02290 | 1.01 | 0.75 N m |
/// | 0.60 | 0.1107 | 0.03605 | 1.59 | 0.60 N m |
///
/// (means over the four starts, which agree to 0.0001 from step 3 on). So at 0.75 N m the window
/// removes 96 % of the extra deviation single support hands it (window-end excess over generous
/// 0.00022 against the pre-impact excess 0.00529), at 0.60 N m 88 % (0.0134 against 0.1077), and
/// at 0.60 the window-end error is a third of the pre-impact error.
#[test]
fn fig9_single_support_limit_nmpc_restores_the_orbit_each_window() {
    let steps = 20;
    let base = Biped::default();
    let generous = preset_system(&base, TorqueLimitPreset::Generous, true);
    let conservative = preset_system(&base, TorqueLimitPreset::Conservative, true);
    assert_eq!(conservative.model().torque_limit, base.model().torque_limit, "the window keeps the actuator limit");
    assert_eq!(conservative.single_support_torque_limit(), 0.75);
    let tight = base.clone().with_control(ControlParams { single_support_torque_limit: 0.60, ..*base.control() }).unwrap();
    let starts: Vec<BipedState> =
        (0..3).map(|seed| scenario_start(&base, seed, 0.5).unwrap()).chain(std::iter::once(base.nominal_start())).collect();
    let full = |sys: &Biped, start: &BipedState| {
        let mut nmpc = Nmpc::new(sys, NmpcParams::for_system(sys, ActionMode::Full)).unwrap();
        walk(sys, start, steps, Policy::Nmpc(&mut nmpc))
    };
    for (k, start) in starts.iter().enumerate() {
        let g = full(&generous, start);
        assert!(!g.terminated && g.steps == steps, "start {k}: generous walked {}", g.steps);
        // `pre_over_end`: how far the pre-impact error must exceed the window-end one (None at
        // 0.75 N m, where the window's 0.0227 floor is above the pre-impact error; docs/MODEL.md §12).
        for (sys, u_max, window_factor, removed, pre_over_end) in
            [(&conservative, 0.75, 1.05, 0.75, None), (&tight, 0.60, 1.8, 0.70, Some(2.0))]
        {
            let n = full(sys, start);
            let label = format!("start {k}, SS limit {u_max}");
            assert!(!n.terminated && n.steps == steps, "{label}: walked {}", n.steps);
            assert!(
                n.min_friction_margin >= 0.0 && n.min_normal > 0.0,
                "{label}: margin {} normal {}",
                n.min_friction_margin,
                n.min_normal
            );
            assert!(n.min_ss_margin >= 0.0, "{label}: single-support margin {}", n.min_ss_margin);
            // The limit holds in single support, and binds there (else nothing is tested).
            assert!(n.peak_ss_torque <= u_max + 1e-9, "{label}: SS torque {}", n.peak_ss_torque);
            assert!(n.peak_ss_torque >= u_max - 1e-9, "{label}: the SS limit never bound ({})", n.peak_ss_torque);
            // Single support leaves the orbit further than under the generous preset ...
            let (pre_n, pre_g) = (mean(&n.pre_impact), mean(&g.pre_impact));
            assert!(pre_n > 2.0 * pre_g, "{label}: pre-impact error {pre_n} vs generous {pre_g}");
            // ... and every window from the second on (the first follows the start's perturbation,
            // not a single support) ends within a factor of the generous preset's window-end error.
            for (i, (en, eg)) in n.errors.iter().zip(&g.errors).enumerate().skip(1) {
                assert!(*en <= window_factor * eg, "{label}, step {}: window-end error {en} vs generous {eg}", i + 1);
            }
            let (end_n, end_g) = (mean(&n.errors[1..]), mean(&g.errors[1..]));
            assert!(
                end_n - end_g < (1.0 - removed) * (pre_n - pre_g),
                "{label}: window-end excess {} vs pre-impact excess {}",
                end_n - end_g,
                pre_n - pre_g
            );
            if let Some(factor) = pre_over_end {
                assert!(pre_n > factor * end_n, "{label}: pre-impact {pre_n} vs window-end {end_n}");
            }
        }
    }
}

/// A solver that cannot finish in its budget gives the shifted plan, flagged, never an error.
#[test]
fn solver_failure_falls_back_to_the_plan() {
    let sys = Biped::default();
    let mut nmpc = Nmpc::new(&sys, NmpcParams { time_limit: 1e-12, ..NmpcParams::default() }).unwrap();
    let d = nmpc.decide(&sys, &sys.nominal_start()).unwrap();
    assert!(d.fallback, "status {}", d.status);
    assert_eq!(d.status, "MaxTime");
    assert_eq!(d.action.len(), 1);
    assert!(d.action[0].is_finite() && d.action[0].abs() <= 1.0);
}

/// The QP has one block of variables per remaining interval (shrinking horizon) or per horizon
/// step (fixed horizon).
#[test]
fn qp_size_follows_the_horizon() {
    let sys = Biped::default();
    let start = sys.nominal_start();
    let mut shrinking = Nmpc::new(&sys, NmpcParams { mode: ActionMode::Full, ..NmpcParams::default() }).unwrap();
    assert_eq!(shrinking.decide(&sys, &start).unwrap().qp_variables, 10 * 3);
    let mut fixed = Nmpc::new(&sys, NmpcParams { horizon: Some(4), ..NmpcParams::default() }).unwrap();
    assert_eq!(fixed.decide(&sys, &start).unwrap().qp_variables, 4);
}

#[test]
fn bad_input_is_a_typed_error() {
    let sys = Biped::default();
    let mut nmpc = Nmpc::new(&sys, NmpcParams::default()).unwrap();
    let mut ss = sys.nominal_start();
    ss.phase = Phase::SingleSupport;
    assert!(matches!(nmpc.decide(&sys, &ss), Err(BipedError::WrongPhase(_))));
    let mut nan = sys.nominal_start();
    nan.qde[0] = f64::NAN;
    assert!(nmpc.decide(&sys, &nan).is_err());
    assert!(matches!(
        Nmpc::new(&sys, NmpcParams { weight_output: -1.0, ..NmpcParams::default() }),
        Err(BipedError::InvalidParameter { .. })
    ));
    assert!(matches!(Nmpc::new(&sys, NmpcParams { horizon: Some(0), ..NmpcParams::default() }), Err(BipedError::InvalidParameter { .. })));
}
