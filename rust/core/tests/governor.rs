//! Explicit reference governor (issue 3): torque limits, agreement with the plain controller far
//! from the limits, the comparison with plain saturation, and the threshold `V <= Gamma`.

use thruster_biped_core::control::erg;
use thruster_biped_core::studies::fig9::{preset_system, preset_system_both_phases, run_scenario, scenario_start};
use thruster_biped_core::{simulate, single_support, Biped, GovernorParams, PhaseTag, TorqueLimitPreset, VelocityRecoveryThrust};

/// Perturbation of the scenarios' starts [rad/s] (see `studies::fig9::scenario_start`).
const SCALE: f64 = 0.5;

#[test]
fn governor_is_on_by_default_and_switchable() {
    let sys = Biped::default();
    assert!(sys.governor().enabled);
    let off = Biped::default().with_governor(GovernorParams::disabled()).unwrap();
    assert!(!off.governor().enabled);
    assert!(Biped::default().with_governor(GovernorParams { kappa: -1.0, ..GovernorParams::default() }).is_err());
}

/// With the ERG on, the commanded single-support torque stays within u_max for every preset over
/// many seeded perturbed starts. Tolerance 1e-9 N m: the governor bounds the reference
/// acceleration so that the commanded torque is inside the limit at every evaluation; the frozen
/// torque rows of the Lyapunov threshold alone would not guarantee it (docs/MODEL.md §13).
/// Both readings of the presets: single support only (`preset_system`) and both phases. Seeds 2
/// and 5 start outside the friction cone under the built-in window law and slip at t = 0, so 10 of
/// the 12 starts reach single support.
#[test]
fn commanded_torque_within_the_limit() {
    let base = Biped::default();
    for (preset, sys) in TorqueLimitPreset::ALL
        .into_iter()
        .flat_map(|p| [(p, preset_system(&base, p, true)), (p, preset_system_both_phases(&base, p, true))])
    {
        assert_eq!(sys.single_support_torque_limit(), preset.torque_limit());
        let mut ran = 0;
        for seed in 0..12 {
            let start = scenario_start(&sys, seed, SCALE).unwrap();
            let f = run_scenario(&sys, &start, 4, &mut VelocityRecoveryThrust::default()).unwrap();
            if f.completed_steps > 0 {
                ran += 1;
            }
            assert!(
                f.peak_commanded_torque <= preset.torque_limit() + 1e-9,
                "{preset:?} seed {seed}: commanded {} > u_max {}",
                f.peak_commanded_torque,
                preset.torque_limit()
            );
        }
        assert!(ran >= 10, "{preset:?}: only {ran} of 12 starts reached single support");
    }
}

/// Far from the limits the governed controller is the plain one: w tracks dh_d/dt and the motion
/// agrees with the ungoverned simulator.
#[test]
fn far_from_the_limits_matches_the_plain_controller() {
    let on = Biped::default();
    let off = Biped::default().with_governor(GovernorParams::disabled()).unwrap();
    // From the manifold, and from a perturbed window start over several steps.
    let mid = on.state_on_manifold(0.1, 1.9);
    let a = single_support(&on, &mid, None).unwrap();
    let b = single_support(&off, &mid, None).unwrap();
    assert!(a.impact.is_some() && b.impact.is_some());
    // Same law; the two runs differ by the RK4 error of the integrated w (r is evaluated), moved by
    // event location: measured 4.2e-6 rad/s at ss_step = 2 ms (1/16 of that at 1 ms).
    assert!((a.state.qe - b.state.qe).amax() < 1e-6, "{:?} vs {:?}", a.state.qe, b.state.qe);
    assert!((a.state.qde - b.state.qde).amax() < 1e-5, "{:e}", (a.state.qde - b.state.qde).amax());
    let g = a.governor.unwrap();
    // w is integrated, dh_d/dt evaluated: they differ by the RK4 error of w.
    assert!(g.max_reference_gap < 1e-4, "w - dh_d/dt = {}", g.max_reference_gap);
    assert!(g.max_lyapunov_excess < 0.0);

    let start = scenario_start(&on, 3, SCALE).unwrap();
    let ra = simulate(&on, &start, 5, &mut VelocityRecoveryThrust::default(), true).unwrap();
    let rb = simulate(&off, &start, 5, &mut VelocityRecoveryThrust::default(), false).unwrap();
    assert_eq!(ra.completed_steps(), 5);
    assert!((ra.final_state.qe - rb.final_state.qe).amax() < 1e-6);
    for s in ra.trajectory.unwrap().samples.iter().filter(|s| s.phase == PhaseTag::SingleSupport) {
        let g = s.governor.expect("governed samples carry the governor figures");
        assert!((g.w - g.eval.reference).amax() < 1e-4, "t = {}: w {:?} r {:?}", s.time, g.w, g.eval.reference);
        assert_eq!(g.eval.margins.len(), erg::N_CONSTRAINTS);
        assert!(g.eval.margins.iter().all(|&m| m > 0.0));
    }
}

/// Conservative limit in both phases (`preset_system_both_phases`, the case of the scenario table
/// in docs/MODEL.md §13): plain saturation commands far more than u_max (the limit is violated by
/// the controller and clipped by the actuator); the ERG keeps the command inside, the governed
/// reference leaves dh_d/dt to do so, and the deviation from the zero-dynamics manifold stays that
/// of plain saturation within 2 % (the DS window, which the ERG does not govern, saturates first
/// and sets most of it). Both phases, because with the single-support-only preset and the default
/// thrust law the limit hardly binds (the settled walk commands 0.740 N m < 0.75). Seeds 0, 1 and
/// 4: the first three from which both controllers walk the 10 steps (from seed 2 both slip at
/// t = 0, the start being outside the friction cone; from seed 3 both slip in the 10th step, the
/// window's saturated torque having slowed the gait, docs/MODEL.md §13).
#[test]
fn conservative_limit_erg_against_plain_saturation() {
    let base = Biped::default();
    let preset = TorqueLimitPreset::Conservative;
    let u_max = preset.torque_limit();
    let erg = preset_system_both_phases(&base, preset, true);
    let plain = preset_system_both_phases(&base, preset, false);
    for seed in [0, 1, 4] {
        let start = scenario_start(&erg, seed, SCALE).unwrap();
        let fe = run_scenario(&erg, &start, 10, &mut VelocityRecoveryThrust::default()).unwrap();
        let fp = run_scenario(&plain, &start, 10, &mut VelocityRecoveryThrust::default()).unwrap();
        assert!(fe.survived(10) && fp.survived(10), "seed {seed}: {fe:?} {fp:?}");
        // Plain: commanded at least 30 % over the limit (measured 1.05 to 1.09 N m against 0.75).
        assert!(fp.peak_commanded_torque > 1.3 * u_max, "seed {seed}: plain commanded {}", fp.peak_commanded_torque);
        assert!(fp.peak_torque <= u_max + 1e-12);
        assert!(fe.peak_commanded_torque <= u_max + 1e-9);
        assert!(fe.peak_commanded_torque >= u_max - 1e-9, "the limit binds under the ERG too");
        assert!(fe.max_reference_gap > 0.05, "seed {seed}: the governor never moved w off dh_d/dt");
        // Output error: the same as plain saturation within 2 % (measured within 0.3 %).
        assert!(
            fe.peak_output_error <= 1.02 * fp.peak_output_error,
            "seed {seed}: ERG |y| {} > plain {}",
            fe.peak_output_error,
            fp.peak_output_error
        );
    }
}

/// V <= Gamma along governed single-support trajectories that start feasible (on the manifold,
/// V = 0 < Gamma). With the generous and moderate limits it holds all step. With the conservative
/// one the designed motion itself needs more than u_max at the end of the step (the reference
/// point violates a torque row, Gamma = 0): the frozen-state threshold then cannot hold, and the
/// test asserts that this is the only place where V > Gamma.
#[test]
fn lyapunov_below_threshold_once_feasible() {
    for preset in TorqueLimitPreset::ALL {
        let sys = preset_system(&Biped::default(), preset, true);
        for (theta, q1d) in [(0.05, 1.9), (0.1, 1.8), (0.2, 1.7), (0.3, 1.6)] {
            let start = sys.state_on_manifold(theta, q1d);
            let mut traj = thruster_biped_core::Trajectory::default();
            let ss = single_support(&sys, &start, Some(&mut traj)).unwrap();
            assert!(ss.impact.is_some());
            let samples: Vec<_> = traj.samples.iter().filter_map(|s| s.governor).collect();
            assert!(samples.len() > 50);
            assert!(samples[0].eval.lyapunov < samples[0].eval.gamma, "{preset:?}: the start is feasible");
            let mut reference_infeasible = 0; // points where the designed motion needs > u_max
            let mut lost = false;
            for g in &samples {
                if g.eval.gamma == 0.0 {
                    reference_infeasible += 1;
                    lost = true;
                    continue;
                }
                if lost {
                    // Once the threshold was lost it need not be regained at once: stop here.
                    break;
                }
                assert!(
                    g.eval.lyapunov <= g.eval.gamma + 1e-12,
                    "{preset:?} theta {theta}: V {} > Gamma {}",
                    g.eval.lyapunov,
                    g.eval.gamma
                );
                // The point of the threshold: inside it every constraint row holds at the state, so
                // the torque of the law (before the limit is imposed through w') is inside too.
                assert!(g.eval.margins.iter().all(|&m| m >= -1e-9), "{:?}", g.eval.margins);
                assert!(g.eval.desired_torque.amax() <= preset.torque_limit() + 1e-9);
            }
            if preset != TorqueLimitPreset::Conservative {
                assert_eq!(reference_infeasible, 0, "{preset:?} theta {theta}");
                assert!(ss.governor.unwrap().max_lyapunov_excess <= 1e-12);
            }
        }
    }
}

/// Along the perturbed scenarios, wherever V <= Gamma holds, every constraint row holds at the
/// state (the implication the ERG rests on); the threshold is a conservative bound. Presets in
/// both phases (the §13 scenario table's case): with the single-support-only presets the default
/// law leaves an output error at each window's end that keeps `V` above the small `Gamma` of the
/// torque rows (moderate: no sample inside), and the implication would not be exercised. Seed 0,
/// the seed of the scenario table in docs/MODEL.md §13.
#[test]
fn threshold_implies_constraints_along_scenarios() {
    for preset in TorqueLimitPreset::ALL {
        let sys = preset_system_both_phases(&Biped::default(), preset, true);
        let start = scenario_start(&sys, 0, SCALE).unwrap();
        let r = simulate(&sys, &start, 3, &mut VelocityRecoveryThrust::default(), true).unwrap();
        let (mut inside, mut total) = (0, 0);
        for g in r.trajectory.unwrap().samples.iter().filter_map(|s| s.governor) {
            total += 1;
            if g.eval.lyapunov <= g.eval.gamma && g.eval.gamma > 0.0 {
                inside += 1;
                assert!(g.eval.margins.iter().all(|&m| m >= -1e-9), "{preset:?}: {:?}", g.eval.margins);
            }
        }
        // Enough points inside for the implication to be exercised (measured: moderate 50 of 432,
        // conservative 31 of 451).
        assert!(inside >= 20, "{preset:?}: only {inside} of {total} samples inside the threshold");
    }
}

/// Why the NMPC cannot restore the nominal orbit under the conservative preset (docs/MODEL.md
/// §12, "ERG presets"): holding the outputs on the default gait's nominal single-support orbit
/// (`y = 0` at the orbit's phase velocity) needs a hip torque `|u2|` above 0.75 N m near the end
/// of the step, while the moderate preset's 0.85 N m covers the whole orbit.
#[test]
fn nominal_orbit_torque_lies_between_the_conservative_and_moderate_limits() {
    use nalgebra::Vector3;
    use thruster_biped_core::control::hzd::{feedback_linearizing_torque, hzd_target};
    use thruster_biped_core::physics::dynamics::pinned_dynamics;

    let sys = Biped::default();
    let (mut peak, mut at) = (0.0f64, 0.0);
    for k in 0..=1000 {
        let theta = k as f64 / 1000.0;
        let (q, qd) = sys.gait().state_on_manifold(theta, sys.orbit().stance_velocity(theta));
        let pinned = pinned_dynamics(sys.model(), &q, &qd);
        let u = feedback_linearizing_torque(&pinned, &Vector3::zeros(), &hzd_target(sys.gait(), sys.control(), &q, &qd)).unwrap();
        if u.amax() > peak {
            (peak, at) = (u.amax(), theta);
        }
    }
    assert!(
        peak > TorqueLimitPreset::Conservative.torque_limit() && peak < TorqueLimitPreset::Moderate.torque_limit(),
        "peak {peak} at {at}"
    );
    assert!(at > 0.9, "the peak is at the end of the step, theta {at}");
}
