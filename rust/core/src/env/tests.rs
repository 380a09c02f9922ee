//! Tests of the env (`Env`), its residual actions and its NMPC baseline.

use super::*;
use crate::policies::nmpc::interval_margin;
use crate::policies::stance_guard::{self, StanceGuardParams};

fn core(config: EnvConfig, seed: u64) -> Env {
    Env::new(config, seed).unwrap()
}

/// Full mode: three action entries (thrust, two torques); the torques reach the simulator.
#[test]
fn full_mode_drives_the_hip_torques() {
    let full = EnvConfig { action_mode: ActionMode::Full, ..EnvConfig::default() };
    let (mut a, mut b) = (core(full.clone(), 1), core(full, 1));
    assert_eq!(a.spec().act_dim(), 3);
    let mut o = vec![0.0f32; a.spec().obs_dim()];
    a.reset(Some(1), &mut o).unwrap();
    b.reset(Some(1), &mut o).unwrap();
    a.step(&[0.0, 0.1, 0.1], &mut o).unwrap();
    b.step(&[0.0, -0.1, -0.1], &mut o).unwrap();
    assert!((a.state().qde - b.state().qde).norm() > 1e-3);
}

/// The pair robot with thrust through the gait, residual actions around the stance guard
/// (corrections of up to 5 N), shielded, under a push of up to `push_impulse` [N s] in every
/// single support.
fn shielded_around_the_guard(push_impulse: f64) -> EnvConfig {
    EnvConfig {
        thrusters: ThrusterSet::Preset(crate::model::params::ThrusterPreset::Pair),
        thrust_phases: ThrustPhases::Gait,
        residual: Some(ResidualConfig {
            single_support: SingleSupportLaw::guard(),
            shield: Some(ShieldConfig::default()),
            thrust_scale: 5.0,
            ..ResidualConfig::default()
        }),
        push_probability: 1.0,
        push_impulse,
        ..EnvConfig::default()
    }
}

/// The residual shield: under pushes, with corrections that take thrust away, a step the
/// shield overrides applies the guard's thrust (what a zero action applies, from the same
/// snapshot), and every correction it lets through keeps the guard's worst margin (at least
/// 0, or the guard's own); a zero action is never overridden.
#[test]
fn the_shield_keeps_the_guards_margins() {
    let mut env = core(shielded_around_the_guard(0.08), 5);
    let mut o = vec![0.0f32; env.spec().obs_dim()];
    env.reset(Some(5), &mut o).unwrap();
    let params = StanceGuardParams::default();
    let (mut overridden, mut passed) = (0, 0);
    for k in 0..600 {
        let action = if k % 3 == 0 { [-1.0, -1.0] } else { [0.6, -0.8] };
        let saved = env.snapshot();
        let before = env.state().clone();
        let zero = env.step(&[0.0, 0.0], &mut o).unwrap();
        assert!(!zero.shielded, "a zero action is the guard's thrust");
        env.restore(&saved).unwrap();
        let info = env.step(&action, &mut o).unwrap();
        if before.phase == Phase::SingleSupport {
            let sys = &env.spec().sys;
            if info.shielded {
                assert_eq!(info.thrust, zero.thrust);
                overridden += 1;
            } else {
                let kept = stance_guard::worst_margin(sys, &before, &params, &info.thrust).unwrap();
                let guard_kept = stance_guard::worst_margin(sys, &before, &params, &zero.thrust).unwrap();
                assert!(kept >= guard_kept.min(0.0), "step {k}: {kept} against {guard_kept}");
                passed += 1;
            }
        } else {
            assert!(!info.shielded, "the shield acts in single support only");
        }
        if info.terminated || info.truncated {
            env.reset(None, &mut o).unwrap();
        }
    }
    assert!(overridden > 10 && passed > 10, "both branches exercised: {overridden} overridden, {passed} passed");
}

/// The shield on a backed-off cone (`ShieldConfig::friction_backoff`), around the guard and
/// the default window law, checked too (`ShieldConfig::check_default_law`): every correction it lets through keeps the reference's margins on
/// the cone `(1 - b) mu` (at least 0, or the reference input's own where that is below 0), in
/// single support the guard's, in the window the NMPC's interval margins of the corrected
/// input against the law's own; every step it overrides applies the reference's input (the
/// state a zero action reaches from the same snapshot); a zero action is never overridden.
#[test]
fn the_backed_off_shield_keeps_the_margins_of_a_lower_friction() {
    let backoff = 0.2;
    let mut config = EnvConfig { action_mode: ActionMode::Full, ..shielded_around_the_guard(0.04) };
    config.residual.as_mut().unwrap().shield = Some(ShieldConfig { friction_backoff: backoff, check_default_law: true });
    let mut env = core(config, 7);
    let mut o = vec![0.0f32; env.spec().obs_dim()];
    env.reset(Some(7), &mut o).unwrap();
    let sys = env.spec().sys.clone();
    let guard = StanceGuardParams { friction_backoff: backoff, ..StanceGuardParams::default() };
    let mut window = NmpcParams::for_system(&sys, ActionMode::Full);
    window.friction_backoff = backoff;
    let (mut overridden, mut passed) = ([0, 0], [0, 0]);
    for k in 0..900 {
        let action = match k % 3 {
            0 => [-1.0, 1.0, 1.0, -1.0],
            1 => [0.5, 0.8, -0.6, 0.9],
            _ => [0.2, -0.3, 0.1, 0.1],
        };
        let saved = env.snapshot();
        let before = env.state().clone();
        let zero = env.step(&[0.0; 4], &mut o).unwrap();
        let zero_state = env.state().clone();
        assert!(!zero.shielded, "a zero action is the reference");
        env.restore(&saved).unwrap();
        let info = env.step(&action, &mut o).unwrap();
        let in_window = usize::from(before.phase != Phase::SingleSupport);
        let seen = nominal_view(env.spec(), &before);
        if info.shielded {
            assert!(info.thrust == zero.thrust && env.state().qe == zero_state.qe && env.state().qde == zero_state.qde, "step {k}");
            overridden[in_window] += 1;
        } else if in_window == 0 {
            let kept = stance_guard::worst_margin(&sys, &seen, &guard, &info.thrust).unwrap();
            let guard_kept = stance_guard::worst_margin(&sys, &seen, &guard, &zero.thrust).unwrap();
            assert!(kept >= guard_kept.min(0.0), "step {k}: {kept} against {guard_kept}");
            passed[0] += 1;
        } else {
            let torque = HipTorque::BuiltinPlus(nalgebra::Vector2::new(action[2], action[3]));
            let kept = interval_margin(&window, &sys, &seen, &DsAction { thrust: &info.thrust, hip_torque: torque }).unwrap();
            let law = HipTorque::BuiltinPlus(nalgebra::Vector2::zeros());
            let law_kept = interval_margin(&window, &sys, &seen, &DsAction { thrust: &zero.thrust, hip_torque: law }).unwrap();
            match (kept, law_kept) {
                (Some(m), Some(m_law)) => assert!(m >= m_law.min(0.0), "step {k}: {m} against {m_law}"),
                (kept, law_kept) => assert!(kept.is_some() && law_kept.is_none(), "step {k}: {kept:?} against {law_kept:?}"),
            }
            passed[1] += 1;
        }
        if info.terminated || info.truncated {
            env.reset(None, &mut o).unwrap();
        }
    }
    // Both phases, both branches.
    assert!(overridden.iter().chain(&passed).all(|&n| n > 5), "overridden {overridden:?}, passed {passed:?}");
}

/// Under `action_delay = 1` an action's hip-torque entries chosen in single support (where they
/// are ignored) never reach the hips: the walk is bit for bit the one with them at 0. Those
/// chosen in the window do act one interval late.
#[test]
fn a_delayed_single_support_action_commands_no_hip_torque() {
    let config = EnvConfig {
        action_mode: ActionMode::Full,
        thrusters: ThrusterSet::Preset(crate::model::params::ThrusterPreset::Pair),
        thrust_phases: ThrustPhases::Gait,
        residual: Some(ResidualConfig::default()),
        action_delay: 1,
        ..EnvConfig::default()
    };
    // The thrust entries leave the reference thrust as it is.
    let walk = |torque: &dyn Fn(usize, Phase) -> [f64; 2]| {
        let mut env = core(config.clone(), 3);
        let mut o = vec![0.0f32; env.spec().obs_dim()];
        env.reset(Some(3), &mut o).unwrap();
        let mut states = Vec::new();
        for k in 0..400 {
            let [a, b] = torque(k, env.state().phase);
            let info = env.step(&[0.0, 0.0, a, b], &mut o).unwrap();
            assert!(!info.terminated, "step {k}: {:?}", info.termination);
            states.push(env.state().clone());
        }
        states
    };
    let zero = walk(&|_, _| [0.0, 0.0]);
    let junk_in_single_support = walk(&|k, phase| if phase == Phase::SingleSupport { [1.0, -((k % 3) as f64)] } else { [0.0, 0.0] });
    let junk_in_window = walk(&|_, phase| if phase == Phase::SingleSupport { [0.0, 0.0] } else { [0.3, -0.3] });
    assert!(zero.last().unwrap().gait_steps >= 2, "the walk crosses impacts and windows");
    assert!(zero.iter().zip(&junk_in_single_support).all(|(a, b)| a.qe == b.qe && a.time == b.time));
    assert!(zero.iter().zip(&junk_in_window).any(|(a, b)| a.qe != b.qe), "window torques act");
}

/// The pair robot with thrust through the gait, residual actions around the NMPC baseline:
/// the guard in single support, the NMPC in the window.
fn around_the_baseline(shield: bool) -> EnvConfig {
    EnvConfig {
        action_mode: ActionMode::Full,
        thrusters: ThrusterSet::Preset(crate::model::params::ThrusterPreset::Pair),
        thrust_phases: ThrustPhases::Gait,
        residual: Some(ResidualConfig {
            window: WindowLaw::Nmpc,
            single_support: SingleSupportLaw::guard(),
            thrust_scale: 5.0,
            shield: shield.then(ShieldConfig::default),
            ..ResidualConfig::default()
        }),
        randomize_masses: 0.2,
        push_probability: 1.0,
        push_impulse: 0.04,
        ..EnvConfig::default()
    }
}

/// A zero residual action around the baseline walks bit for bit as the baseline itself (the
/// guarded window-only NMPC on the nominal model, in an env of absolute actions), with the
/// shield on or off, on a randomised plant under pushes.
#[test]
fn a_zero_residual_around_the_nmpc_is_the_nmpc() {
    let absolute = EnvConfig { residual: None, ..around_the_baseline(false) };
    let mut baseline = core(absolute, 4);
    let mut o = vec![0.0f32; baseline.spec().obs_dim()];
    baseline.reset(Some(4), &mut o).unwrap();
    let baseline_states: Vec<BipedState> = (0..300)
        .map(|_| {
            let d = baseline.nmpc_decision(&NmpcOptions::default()).unwrap();
            assert!(!baseline.step(&d.action, &mut o).unwrap().terminated);
            baseline.state().clone()
        })
        .collect();
    assert!(baseline.state().gait_steps >= 2, "windows and single supports");
    for shield in [false, true] {
        let mut residual = core(around_the_baseline(shield), 4);
        residual.reset(Some(4), &mut o).unwrap();
        for (k, expected) in baseline_states.iter().enumerate() {
            let info = residual.step(&[0.0; 4], &mut o).unwrap();
            assert!(!info.shielded);
            assert!(residual.state().qe == expected.qe && residual.state().qde == expected.qde, "step {k}");
        }
    }
}

/// The shield in the window: a correction it lets through keeps the NMPC's force margins at
/// the interval's start and end (checked with an NMPC of its own, which plans afresh as the
/// env's does after a restore), one it overrides applies the NMPC's inputs (the state a zero
/// action reaches from the same snapshot).
#[test]
fn the_window_shield_keeps_the_nmpcs_margins() {
    // On a ground of low friction, where the margins bind.
    let mut env = core(EnvConfig { friction: 0.22, ..around_the_baseline(true) }, 6);
    let mut o = vec![0.0f32; env.spec().obs_dim()];
    env.reset(Some(6), &mut o).unwrap();
    let sys = env.spec().sys.clone();
    let params = NmpcParams::for_system(&sys, ActionMode::Full);
    let per_unit = [2.0 * 5.0 / 60.0, 2.0 * 5.0 / 60.0, 1.0 / sys.model().torque_limit, 1.0 / sys.model().torque_limit];
    let (mut overridden, mut passed) = (0, 0);
    for k in 0..900 {
        let action = if k % 2 == 0 { [-1.0, 1.0, 1.0, -1.0] } else { [0.3, -0.2, 0.1, 0.2] };
        let saved = env.snapshot();
        let before = env.state().clone();
        env.restore(&saved).unwrap();
        let zero = env.step(&[0.0; 4], &mut o).unwrap();
        let zero_state = env.state().clone();
        env.restore(&saved).unwrap();
        let info = env.step(&action, &mut o).unwrap();
        if before.phase != Phase::SingleSupport {
            assert!(!zero.shielded, "a zero action is the NMPC's");
            if info.shielded {
                assert!(info.thrust == zero.thrust && env.state().qe == zero_state.qe && env.state().qde == zero_state.qde);
                overridden += 1;
            } else {
                let seen = nominal_view(env.spec(), &before);
                let mut own = Nmpc::new(&sys, params.clone()).unwrap();
                let reference = own.decide(&sys, &seen).unwrap().action;
                let corrected: Vec<f64> = reference.iter().zip(&action).zip(&per_unit).map(|((r, a), u)| r + a * u).collect();
                let d = decode_action(sys.model(), ActionMode::Full, &corrected).unwrap();
                let input = DsAction { thrust: &d.thrust, hip_torque: d.hip_torque };
                let margin = interval_margin(&params, &sys, &seen, &input).unwrap();
                assert!(margin.is_some_and(|m| m >= 0.0), "step {k}: {margin:?}");
                passed += 1;
            }
        }
        if info.terminated || info.truncated {
            env.reset(None, &mut o).unwrap();
        }
    }
    assert!(overridden > 5 && passed > 5, "both branches exercised: {overridden} overridden, {passed} passed");
}

/// The window NMPC bound with a guard plans on at least the guard's friction reserve (the two
/// reserves combined); changing it rebuilds the NMPC.
#[test]
fn the_guards_friction_backoff_reaches_the_window_nmpc() {
    let mut a = core(EnvConfig::default(), 2);
    let mut o = vec![0.0f32; a.spec().obs_dim()];
    a.reset(Some(2), &mut o).unwrap();
    let own = NmpcParams::for_system(&a.spec.sys, ActionMode::Thrust).friction_backoff;
    assert!(own < 0.2);
    let guard = |b: f64| SingleSupportLaw::Guard(StanceGuardParams { friction_backoff: b, ..StanceGuardParams::default() });
    for (law, expected) in [(SingleSupportLaw::guard(), own), (guard(0.2), 0.2), (SingleSupportLaw::Off, own), (guard(own / 2.0), own)] {
        a.nmpc_decision(&NmpcOptions { single_support: law, ..NmpcOptions::default() }).unwrap();
        assert_eq!(a.nmpc.as_ref().expect("bound").0.params.friction_backoff, expected);
    }
    let bad = NmpcOptions { single_support: guard(1.0), ..NmpcOptions::default() };
    assert!(a.nmpc_decision(&bad).is_err());
}

/// The bound NMPC decides inside the window and refuses before reset.
#[test]
fn nmpc_decisions_follow_the_episode() {
    let mut a = core(EnvConfig::default(), 2);
    assert!(a.nmpc_decision(&NmpcOptions::default()).is_err());
    let mut o = vec![0.0f32; a.spec().obs_dim()];
    a.reset(Some(2), &mut o).unwrap();
    for _ in 0..12 {
        let d = a.nmpc_decision(&NmpcOptions::default()).unwrap();
        assert!(!d.fallback && d.action.len() == 1);
        let info = a.step(&d.action, &mut o).unwrap();
        assert!(!info.terminated);
    }
    assert_eq!(a.state().gait_steps, 1);
}

#[test]
fn same_seed_same_episode_and_window_chaining() {
    let mut a = core(EnvConfig::default(), 3);
    let mut b = core(EnvConfig::default(), 99);
    let (mut oa, mut ob) = (vec![0.0f32; a.spec().obs_dim()], vec![0.0f32; b.spec().obs_dim()]);
    a.reset(Some(7), &mut oa).unwrap();
    b.reset(Some(7), &mut ob).unwrap();
    assert_eq!(oa, ob);
    for k in 1..=10 {
        let ia = a.step(&[0.0], &mut oa).unwrap();
        let ib = b.step(&[0.0], &mut ob).unwrap();
        assert_eq!(oa, ob);
        assert_eq!(ia, ib);
        assert_eq!(ia.window_end, k == 10);
    }
    assert_eq!(a.state().gait_steps, 1);
    assert_eq!(a.state().phase, Phase::Window { interval: 0 });
}

/// The recorded episode is the core simulator's own trajectory of the same actions.
#[test]
fn recording_matches_the_core_rollout() {
    let mut a = core(EnvConfig::default(), 4);
    a.set_recording(true);
    let mut o = vec![0.0f32; a.spec().obs_dim()];
    a.reset(Some(4), &mut o).unwrap();
    let start = a.state().clone();
    for _ in 0..20 {
        a.step(&[-0.1], &mut o).unwrap();
    }
    let recorded = a.trajectory().unwrap();
    let sys = &a.spec().sys;
    let thrust = [decode_action(sys.model(), ActionMode::Thrust, &[-0.1]).unwrap().thrust[0]];
    let mut reference = Trajectory::default();
    let mut s = start;
    while s.gait_steps < 2 {
        s = match s.phase {
            Phase::Window { .. } => {
                ds_interval(sys, &s, &DsAction { thrust: &thrust, hip_torque: HipTorque::Builtin }, Some(&mut reference)).unwrap().state
            }
            Phase::SingleSupport => single_support_with_push(sys, &s, None, Some(&mut reference)).unwrap().state,
        };
    }
    assert_eq!(recorded, &reference);
    assert!(recorded.samples.len() > 100);
    a.reset(Some(4), &mut o).unwrap();
    assert!(a.trajectory().unwrap().samples.is_empty(), "a reset starts a new recording");
}

#[test]
fn bad_actions_and_configs_are_refused() {
    let mut a = core(EnvConfig::default(), 0);
    let mut o = vec![0.0f32; a.spec().obs_dim()];
    assert!(matches!(a.step(&[0.0], &mut o), Err(BipedError::WrongPhase(_))));
    a.reset(None, &mut o).unwrap();
    assert!(matches!(a.step(&[f64::NAN], &mut o), Err(BipedError::NonFinite { .. })));
    assert!(matches!(a.step(&[0.0, 0.0], &mut o), Err(BipedError::WrongLength { .. })));
    let bad = EnvConfig { reset_noise_scale: -1.0, ..EnvConfig::default() };
    assert!(EnvSpec::new(Biped::default(), bad).is_err());
}
