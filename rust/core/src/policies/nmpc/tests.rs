//! The NMPC with several thrusters: one decision variable per thruster, each within its own
//! range, and walks with the pair preset.

use super::*;
use crate::env::{Env, EnvConfig, ThrustPhases, ThrusterSet};
use crate::model::params::{BipedModel, Thruster, ThrusterPreset};
use crate::model::state::Phase;
use crate::policies::action::{decode_action, normalise_thrust, ActionMode};
use crate::sim::single_support::single_support;
use crate::sim::system::{Biped, SimSettings};
use crate::sim::window::{ds_interval, DsAction};
use crate::{ControlParams, Gait, GovernorParams};

/// The default system with `thrusters` in place of the paper's one.
fn system_with(thrusters: Vec<Thruster>) -> Biped {
    Biped::with_parts(
        BipedModel { thrusters, ..Default::default() },
        Gait::default_gait(),
        ControlParams::default(),
        SimSettings::default(),
        GovernorParams::default(),
    )
    .unwrap()
}

fn pair() -> Biped {
    system_with(ThrusterPreset::Pair.thrusters(60.0))
}

/// Per thruster, the largest thrust any decision applied, from a walk of `steps` gait steps
/// from the nominal start; every decision is checked to be finite, solved and within each
/// thruster's own range.
fn walk(sys: &Biped, mode: ActionMode, steps: u32) -> Vec<f64> {
    let n = sys.model().thrusters.len();
    let mut nmpc = Nmpc::new(sys, NmpcParams { mode, ..NmpcParams::default() }).unwrap();
    let mut peak = vec![0.0f64; n];
    let mut s = sys.nominal_start();
    for step in 0..steps {
        while let Phase::Window { .. } = s.phase {
            let d = nmpc.decide(sys, &s).unwrap();
            assert_eq!(d.action.len(), mode.dim(sys.model()));
            assert!(!d.fallback, "step {step}: {}", d.status);
            assert!(d.action.iter().all(|a| a.is_finite() && a.abs() <= 1.0), "{:?}", d.action);
            let decoded = decode_action(sys.model(), mode, &d.action).unwrap();
            for ((f, t), p) in decoded.thrust.iter().zip(&sys.model().thrusters).zip(peak.iter_mut()) {
                assert!((t.min_thrust()..=t.max_thrust).contains(f), "thrust {f} outside [{}, {}]", t.min_thrust(), t.max_thrust);
                *p = p.max(f.abs());
            }
            let out = ds_interval(sys, &s, &DsAction { thrust: &decoded.thrust, hip_torque: decoded.hip_torque }, None).unwrap();
            assert!(out.termination.is_none(), "step {step}: {:?}", out.termination);
            s = out.state;
        }
        let ss = single_support(sys, &s, None).unwrap();
        assert!(ss.termination.is_none() && ss.impact.is_some(), "step {step}: {:?}", ss.termination);
        s = ss.state;
    }
    peak
}

#[test]
fn the_pair_walks_the_nominal_start_with_both_thrusters_in_both_modes() {
    let sys = pair();
    for mode in ActionMode::ALL {
        let peak = walk(&sys, mode, 6);
        // Both thrusters carry the window's thrust (the default law's level needs about a third
        // of the pair's range at the nominal start).
        assert!(peak.iter().all(|p| *p > 5.0), "{mode:?}: peak thrusts {peak:?}");
    }
}

#[test]
fn each_thruster_has_its_own_variable_and_range_with_a_bidirectional_one() {
    // The paper's thruster plus a small bidirectional one along the forward normal, off the axis.
    let side = Thruster {
        mount_axial: 0.2,
        mount_normal: 0.05,
        direction: std::f64::consts::FRAC_PI_2,
        max_thrust: 10.0,
        bidirectional: true,
        ..Thruster::default()
    };
    let sys = system_with(vec![Thruster::default(), side]);
    let s = sys.nominal_start();
    for mode in ActionMode::ALL {
        let mut nmpc = Nmpc::new(&sys, NmpcParams { mode, ..NmpcParams::default() }).unwrap();
        let d = nmpc.decide(&sys, &s).unwrap();
        let window = sys.settings().window_intervals as usize;
        assert_eq!(d.qp_variables, window * mode.dim(sys.model()), "one variable per entry and interval");
        walk(&sys, mode, 4);
    }
    // A bidirectional thruster's normalised 0 is zero thrust, its range [-max, max].
    assert_eq!(normalise_thrust(sys.model(), 1, 0.0), 0.0);
    let decoded = decode_action(sys.model(), ActionMode::Thrust, &[-1.0, -1.0]).unwrap();
    assert_eq!(decoded.thrust, vec![0.0, -10.0]);
}

/// Two identical thrusters at one mount make the same net force in every split of the same
/// total: the state cost is flat along the split, and the effort and increment terms, symmetric
/// in the two, pick the even one. The allocation is finite, in range and solved.
#[test]
fn a_net_force_made_in_several_ways_is_allocated_finite_and_in_range() {
    let half = Thruster { max_thrust: 30.0, ..Thruster::default() };
    let sys = system_with(vec![half.clone(), half]);
    for mode in ActionMode::ALL {
        let mut nmpc = Nmpc::new(&sys, NmpcParams { mode, ..NmpcParams::default() }).unwrap();
        let mut s = sys.nominal_start();
        while let Phase::Window { .. } = s.phase {
            let d = nmpc.decide(&sys, &s).unwrap();
            assert!(!d.fallback, "{}", d.status);
            assert!(d.action.iter().all(|a| a.is_finite() && a.abs() <= 1.0), "{:?}", d.action);
            assert!((d.action[0] - d.action[1]).abs() < 1e-6, "uneven split {:?}", d.action);
            let decoded = decode_action(sys.model(), mode, &d.action).unwrap();
            s = ds_interval(&sys, &s, &DsAction { thrust: &decoded.thrust, hip_torque: decoded.hip_torque }, None).unwrap().state;
        }
    }
    // The pair too: in thrust mode the built-in torques cancel all the thrust does but along the
    // zero dynamics, so the state cost sees one combination of the two thrusts.
    let sys = pair();
    let mut nmpc = Nmpc::new(&sys, NmpcParams::default()).unwrap();
    let d = nmpc.decide(&sys, &sys.nominal_start()).unwrap();
    assert!(!d.fallback && d.action.iter().all(|a| a.is_finite() && a.abs() <= 1.0), "{d:?}");
}

/// With `thrust_phases="gait"` and its stance guard off the env's NMPC is a window
/// controller: zero thrust on every thruster in single support.
#[test]
fn in_single_support_the_env_nmpc_without_its_guard_leaves_every_thruster_off() {
    for mode in ActionMode::ALL {
        let config = EnvConfig {
            thrusters: ThrusterSet::Preset(ThrusterPreset::Pair),
            thrust_phases: ThrustPhases::Gait,
            action_mode: mode,
            ..Default::default()
        };
        let mut env = Env::new(config, 0).unwrap();
        let mut obs = vec![0.0f32; env.spec().obs_dim()];
        env.reset(Some(0), &mut obs).unwrap();
        let mut single_support_decisions = 0;
        for _ in 0..40 {
            let d = env.nmpc_decision(&crate::NmpcOptions { single_support: crate::SingleSupportLaw::Off, ..Default::default() }).unwrap();
            assert_eq!(d.action.len(), mode.dim(env.spec().sys.model()));
            if env.state().phase == Phase::SingleSupport {
                single_support_decisions += 1;
                let decoded = decode_action(env.spec().sys.model(), mode, &d.action).unwrap();
                assert_eq!(decoded.thrust, vec![0.0, 0.0]);
            }
            let info = env.step(&d.action, &mut obs).unwrap();
            assert!(info.termination.is_none(), "{:?}", info.termination);
        }
        assert!(single_support_decisions > 0);
    }
}
