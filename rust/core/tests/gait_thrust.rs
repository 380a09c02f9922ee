//! Thrust in single support (`thrust_phases="gait"`) and several thrusters: the energy balance with
//! the thrust's work, the ground force against the floating model's contact law, and the pieces of a
//! run adding up to the whole phase.

use nalgebra::{Vector2, Vector3};
use thruster_biped_core::env::{Env, ThrustPhases, ThrusterSet};
use thruster_biped_core::model::params::ThrusterPreset;
use thruster_biped_core::physics::contact::{constrained_dynamics, Anchors};
use thruster_biped_core::physics::dynamics::{actuation_floating, pinned_energy, thrust_load};
use thruster_biped_core::physics::kinematics::{foot_position, restrict_to_pinned, Foot};
use thruster_biped_core::sim::single_support::SsRun;
use thruster_biped_core::{
    ds_interval, single_support, Biped, BipedModel, BipedState, ContactState, DsAction, EnvConfig, GovernorParams, HipTorque, Phase,
    PhaseTag, SimSettings, TerminationReason, Trajectory,
};

/// The default system with the two-thruster preset.
fn pair_system(settings: SimSettings) -> Biped {
    let model = BipedModel { thrusters: ThrusterPreset::Pair.thrusters(60.0), ..BipedModel::default() };
    let base = Biped::default();
    Biped::with_parts(model, base.gait().clone(), *base.control(), settings, *base.governor()).unwrap()
}

/// The state at the end of the nominal start's window, thrusters off.
fn window_end(sys: &Biped) -> BipedState {
    let mut s = sys.nominal_start();
    let zero = vec![0.0; sys.model().thrusters.len()];
    while s.phase != Phase::SingleSupport {
        s = ds_interval(sys, &s, &DsAction { thrust: &zero, hip_torque: HipTorque::Builtin }, None).unwrap().state;
    }
    s
}

/// Runs a whole single support under a constant `thrust` [N], recorded.
fn run_with_thrust(sys: &Biped, thrust: &[f64]) -> (Trajectory, SsRun) {
    let mut rec = Trajectory::default();
    let mut run = SsRun::begin(sys, &window_end(sys), None, Some(&mut rec)).unwrap();
    run.set_thrust(sys, thrust, Some(&mut rec)).unwrap();
    run.advance(sys, u64::MAX, Some(&mut rec)).unwrap();
    (rec, run)
}

/// Largest relative mismatch of the energy balance `E(t) - E(0) = W_hip + W_thrust` over a single
/// support under constant thrust, the powers integrated by the trapezoidal rule over the samples.
fn energy_balance_error(sys: &Biped, thrust: &[f64]) -> (f64, f64) {
    let (rec, run) = run_with_thrust(sys, thrust);
    assert!(run.finished() && run.outcome().termination.is_none(), "{:?}", run.outcome().termination);
    let model = sys.model();
    let samples: Vec<_> = rec.samples.iter().filter(|s| s.phase == PhaseTag::SingleSupport).collect();
    assert!(samples.len() > 50);
    let energy = |s: &thruster_biped_core::Sample| {
        let (k, p) = pinned_energy(model, &s.qe.fixed_rows::<3>(0).into(), &s.qde.fixed_rows::<3>(0).into());
        k + p
    };
    let power = |s: &thruster_biped_core::Sample| {
        let qd = Vector3::new(s.qde[0], s.qde[1], s.qde[2]);
        let hip = s.torque[0] * qd[1] + s.torque[1] * qd[2];
        let q_thrust = restrict_to_pinned(model, s.qe[0], &thrust_load(model, &s.qe, thrust).generalized);
        (hip, q_thrust.dot(&qd))
    };
    let (mut hip_work, mut thrust_work, mut worst) = (0.0, 0.0, 0.0f64);
    let e0 = energy(samples[0]);
    for pair in samples.windows(2) {
        let dt = pair[1].time - pair[0].time;
        if dt == 0.0 {
            continue;
        }
        let (h0, t0) = power(pair[0]);
        let (h1, t1) = power(pair[1]);
        hip_work += 0.5 * dt * (h0 + h1);
        thrust_work += 0.5 * dt * (t0 + t1);
        let residual = energy(pair[1]) - e0 - hip_work - thrust_work;
        worst = worst.max(residual.abs());
    }
    (worst / thrust_work.abs().max(1e-12), thrust_work)
}

/// The thrust's work (with the hip motors') is the energy change in single support, and the
/// mismatch is the trapezoidal rule's: it falls about fourfold when the step halves.
#[test]
fn thrust_work_equals_the_energy_change_in_single_support() {
    let thrust = [1.5, 0.5];
    let coarse = pair_system(SimSettings::default());
    let fine = pair_system(SimSettings { ss_step: 1e-3, ..SimSettings::default() });
    let (e_coarse, work) = energy_balance_error(&coarse, &thrust);
    let (e_fine, _) = energy_balance_error(&fine, &thrust);
    assert!(work.abs() > 0.01, "the thrust does work: {work} J");
    assert!(e_coarse < 2e-3, "relative energy mismatch {e_coarse:e}");
    assert!(e_fine < e_coarse / 3.0, "halving the step: {e_coarse:e} -> {e_fine:e}");
    // The same with the plain HZD law (governor off).
    let ungoverned = |s: &Biped| s.clone().with_governor(GovernorParams::disabled()).unwrap();
    let (e_coarse, _) = energy_balance_error(&ungoverned(&coarse), &thrust);
    let (e_fine, _) = energy_balance_error(&ungoverned(&fine), &thrust);
    assert!(e_coarse < 2e-3 && e_fine < e_coarse / 3.0, "governor off: {e_coarse:e} -> {e_fine:e}");
}

/// The stance force of single support with several thrusters is the floating model's contact
/// force with the stance foot held, under the same torques and thrust (so Newton's law on the
/// ground forces holds too: the floating model's is tested in physics.rs).
#[test]
fn single_support_ground_force_with_two_thrusters_is_the_contact_law() {
    let sys = pair_system(SimSettings::default());
    let thrust = [3.0, 1.0];
    let (rec, _) = run_with_thrust(&sys, &thrust);
    let model = sys.model();
    let mut checked = 0;
    for s in rec.samples.iter().filter(|s| s.phase == PhaseTag::SingleSupport).skip(1) {
        let load = thrust_load(model, &s.qe, &thrust);
        assert!((load.force - s.thrust_force).amax() < 1e-12);
        let generalized = actuation_floating() * s.torque + load.generalized;
        let anchors = Anchors { stance: foot_position(model, &s.qe, Foot::Stance)[0], swing: 0.0 };
        let motion = constrained_dynamics(model, &s.qe, &s.qde, &generalized, ContactState::STANCE, &anchors, 2e-3).unwrap();
        let (kkt, sim) = (motion.forces.stance.unwrap(), s.forces.stance.unwrap());
        let err = (Vector2::new(kkt.tangential - sim.tangential, kkt.normal - sim.normal)).amax();
        assert!(err < 1e-8 * (1.0 + kkt.normal.abs()), "KKT {kkt:?} against single support's {sim:?}");
        checked += 1;
    }
    assert!(checked > 50);
}

/// Thrusters off, a run advanced one control interval at a time is the whole-phase run, bit for
/// bit; with the thrust on, the path differs.
#[test]
fn a_run_in_pieces_is_the_whole_phase() {
    let sys = Biped::default();
    let start = window_end(&sys);
    let whole = single_support(&sys, &start, None).unwrap();
    let mut run = SsRun::begin(&sys, &start, None, None).unwrap();
    let mut pieces = 0;
    while !run.finished() {
        run.set_thrust(&sys, &[0.0], None).unwrap();
        run.advance(&sys, 1, None).unwrap();
        pieces += 1;
    }
    assert!(pieces > 50);
    assert_eq!(run.outcome().state, whole.state);
    assert_eq!(run.outcome().duration, whole.duration);
    let mut pushed = SsRun::begin(&sys, &start, None, None).unwrap();
    pushed.set_thrust(&sys, &[30.0], None).unwrap();
    pushed.advance(&sys, u64::MAX, None).unwrap();
    assert_ne!(pushed.outcome().state.qde, whole.state.qde);
}

/// A thrust that pulls the stance foot off the ground ends the run at once, as a lift-off.
#[test]
fn a_thrust_that_lifts_the_stance_foot_ends_the_run() {
    let model =
        BipedModel { thrusters: vec![thruster_biped_core::Thruster { direction: 0.0, ..Default::default() }], ..Default::default() };
    let base = Biped::default();
    let sys = Biped::with_parts(model, base.gait().clone(), *base.control(), SimSettings::default(), *base.governor()).unwrap();
    let mut run = SsRun::begin(&sys, &window_end(&sys), None, None).unwrap();
    run.set_thrust(&sys, &[60.0], None).unwrap();
    assert!(run.finished());
    assert_eq!(run.outcome().termination, Some(TerminationReason::StanceLiftoff));
    assert!(run.set_thrust(&sys, &[f64::NAN], None).is_err());
}

/// The env in `"gait"` mode with the thrusters off in single support walks the window env's gait
/// bit for bit, one env step per control interval; a snapshot taken inside single support
/// continues exactly.
#[test]
fn gait_mode_with_the_thrusters_off_walks_the_window_gait() {
    let window = EnvConfig::default();
    let gait = EnvConfig { thrust_phases: ThrustPhases::Gait, ..EnvConfig::default() };
    let (mut a, mut b) = (Env::new(window, 5).unwrap(), Env::new(gait, 5).unwrap());
    let mut o = vec![0.0f32; a.spec().obs_dim()];
    a.reset(Some(5), &mut o).unwrap();
    b.reset(Some(5), &mut o).unwrap();
    let mut gait_steps = 0;
    let mut snapshot = None;
    let mut b_steps = 0;
    for _ in 0..30 {
        a.step(&[-0.2], &mut o).unwrap();
        loop {
            let action = if b.state().phase == Phase::SingleSupport { -1.0 } else { -0.2 };
            b.step(&[action], &mut o).unwrap();
            b_steps += 1;
            if b_steps == 150 {
                snapshot = Some(b.snapshot());
            }
            // One window interval, and through single support when it ended the window.
            if b.state().phase != Phase::SingleSupport {
                break;
            }
        }
        assert_eq!(a.state().qe, b.state().qe);
        assert_eq!(a.state().qde, b.state().qde);
        gait_steps = a.state().gait_steps;
    }
    assert!(gait_steps >= 2 && b_steps > 300, "{gait_steps} gait steps in {b_steps} env steps");
    // Restore the snapshot taken in single support into a fresh env and replay.
    let mut c = Env::new(EnvConfig { thrust_phases: ThrustPhases::Gait, ..EnvConfig::default() }, 0).unwrap();
    c.restore(&snapshot.unwrap()).unwrap();
    assert_eq!(c.state().phase, Phase::SingleSupport);
    let mut d = Env::new(EnvConfig { thrust_phases: ThrustPhases::Gait, ..EnvConfig::default() }, 0).unwrap();
    d.restore(&c.snapshot()).unwrap();
    for _ in 0..200 {
        let action = if c.state().phase == Phase::SingleSupport { 0.3 } else { -0.2 };
        let (ic, id) = (c.step(&[action], &mut o).unwrap(), d.step(&[action], &mut o).unwrap());
        assert_eq!(ic, id);
        if ic.terminated || ic.truncated {
            break;
        }
    }
    assert_eq!(c.state(), d.state());
}

/// The pair preset gives two action entries, and its thrust reaches single support.
#[test]
fn pair_preset_in_gait_mode_thrusts_in_single_support() {
    let cfg = EnvConfig { thrust_phases: ThrustPhases::Gait, thrusters: ThrusterSet::Preset(ThrusterPreset::Pair), ..EnvConfig::default() };
    let mut env = Env::new(cfg, 1).unwrap();
    assert_eq!(env.spec().act_dim(), 2);
    let mut o = vec![0.0f32; env.spec().obs_dim()];
    env.reset(Some(1), &mut o).unwrap();
    let mut ss_energy = 0.0;
    for _ in 0..400 {
        let in_ss = env.state().phase == Phase::SingleSupport;
        let info = env.step(&[-0.6, -0.8], &mut o).unwrap();
        if in_ss {
            assert!(info.thrust[0] > info.thrust[1] && info.thrust[1] > 0.0, "{:?}", info.thrust);
            ss_energy += info.thrust_energy;
        }
        if info.terminated {
            break;
        }
    }
    assert!(ss_energy > 0.0);
}
