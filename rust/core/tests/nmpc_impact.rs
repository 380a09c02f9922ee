//! The NMPC that plans across the impact (`NmpcVariant::AcrossImpact`): its step-to-step model
//! agrees with the simulator, and it lowers the window-end invariance error without slowing down.

use nalgebra::SVector;
use rand::RngExt;
use thruster_biped_core::{
    decode_action, ds_interval, perturbed_start, seeded_rng, single_support, ActionMode, Biped, BipedError, BipedState, DsAction, Nmpc,
    NmpcParams, NmpcVariant, Phase,
};

fn reduced(s: &BipedState) -> SVector<f64, 6> {
    SVector::<f64, 6>::new(s.qe[0], s.qe[1], s.qe[2], s.qde[0], s.qde[1], s.qde[2])
}

/// The window from `start` under `actions` (normalised, one row per interval), simulated.
fn simulate_window(sys: &Biped, start: &BipedState, mode: ActionMode, actions: &[Vec<f64>]) -> BipedState {
    let mut s = start.clone();
    for a in actions {
        let d = decode_action(sys.model(), mode, a).unwrap();
        let out = ds_interval(sys, &s, &DsAction { thrust: &d.thrust, hip_torque: d.hip_torque }, None).unwrap();
        assert!(out.termination.is_none());
        s = out.state;
    }
    assert_eq!(s.phase, Phase::SingleSupport);
    s
}

/// Linearisation error relative to the deviation it has to explain: the linear prediction must
/// account for all but `TOLERANCE` of the simulated deviation from the orbit (second-order terms).
const TOLERANCE: f64 = 0.05;

fn relative_error(predicted: &SVector<f64, 6>, simulated: &SVector<f64, 6>, orbit: &SVector<f64, 6>) -> f64 {
    (predicted - simulated).norm() / (simulated - orbit).norm()
}

/// For seeded perturbed starts (joint-velocity noise 0.05, the benchmark's), in both action modes:
/// the model's next window-end state (the window under perturbed orbit actions) and its next
/// post-impact state (single support, impact and relabelling from that window's end) match the
/// simulated ones to `TOLERANCE` of their deviation from the orbit.
#[test]
fn step_to_step_model_predicts_the_simulator() {
    let sys = Biped::default();
    for mode in [ActionMode::Full, ActionMode::Thrust] {
        let nmpc = Nmpc::new(&sys, NmpcParams::across_impact(mode)).unwrap();
        let model = nmpc.step_to_step().expect("the across-impact NMPC has a step-to-step model");
        assert_eq!(model.orbit_actions.len(), sys.settings().window_intervals as usize);
        let mut rng = seeded_rng(12);
        for seed in 0..4 {
            let start = perturbed_start(&sys, &mut seeded_rng(2000 + seed), 0.05).unwrap();
            // Orbit actions moved by up to 0.05 per entry, so the input map is exercised as well.
            let actions: Vec<Vec<f64>> = model
                .orbit_actions
                .iter()
                .map(|a| a.iter().map(|v| (v + 0.05 * rng.random_range(-1.0..=1.0)).clamp(-1.0, 1.0)).collect())
                .collect();
            let end = simulate_window(&sys, &start, mode, &actions);
            let predicted_end = model.predict_window_end(&start, &actions).unwrap();
            let e_end = relative_error(&predicted_end, &reduced(&end), &reduced(&model.orbit_window_end));
            let ss = single_support(&sys, &end, None).unwrap();
            assert!(ss.termination.is_none() && ss.impact.is_some());
            let predicted_start = model.predict_window_start(&end);
            let e_start = relative_error(&predicted_start, &reduced(&ss.state), &reduced(&model.orbit_window_start));
            eprintln!("{mode:?} seed {seed}: window end {e_end:.4}, next window start {e_start:.4}");
            assert!(e_end < TOLERANCE, "{mode:?} seed {seed}: window-end prediction off by {e_end:.3} of the deviation");
            assert!(e_start < TOLERANCE, "{mode:?} seed {seed}: post-impact prediction off by {e_start:.3} of the deviation");
        }
        assert!(model.predict_window_end(&sys.nominal_start(), &model.orbit_actions[1..]).is_none(), "a short window is refused");
    }
}

/// Mean window-end invariance error and walking speed over `steps` gait steps from each start.
fn benchmark(sys: &Biped, starts: &[BipedState], steps: u32, params: NmpcParams) -> (f64, f64) {
    let mut nmpc = Nmpc::new(sys, params).unwrap();
    let (mut errors, mut distance, mut duration) = (Vec::new(), 0.0, 0.0);
    for start in starts {
        nmpc.reset();
        let mut s = start.clone();
        for _ in 0..steps {
            while let Phase::Window { .. } = s.phase {
                let d = nmpc.decide(sys, &s).unwrap();
                assert!(!d.fallback, "{}", d.status);
                let a = decode_action(sys.model(), nmpc.params.mode, &d.action).unwrap();
                let out = ds_interval(sys, &s, &DsAction { thrust: &a.thrust, hip_torque: a.hip_torque }, None).unwrap();
                assert!(out.termination.is_none());
                s = out.state;
            }
            errors.push(sys.invariance_error(&s).total);
            let ss = single_support(sys, &s, None).unwrap();
            assert!(ss.termination.is_none());
            s = ss.state;
        }
        distance += s.stance_anchor - start.stance_anchor;
        duration += s.time - start.time;
    }
    (errors.iter().sum::<f64>() / errors.len() as f64, distance / duration)
}

/// Full mode, a few seeded starts: the across-impact NMPC has a lower mean window-end invariance
/// error than the window-only one (below half of it), at a walking speed within 3 % of it.
#[test]
fn across_impact_lowers_the_window_end_error_at_the_same_speed() {
    let sys = Biped::default();
    let starts: Vec<BipedState> = (0..3).map(|seed| perturbed_start(&sys, &mut seeded_rng(3000 + seed), 0.05).unwrap()).collect();
    let (window_error, window_speed) = benchmark(&sys, &starts, 6, NmpcParams { mode: ActionMode::Full, ..NmpcParams::default() });
    let (impact_error, impact_speed) = benchmark(&sys, &starts, 6, NmpcParams::across_impact(ActionMode::Full));
    eprintln!("window-only {window_error:.5} at {window_speed:.4} m/s, across impact {impact_error:.5} at {impact_speed:.4} m/s");
    assert!(impact_error < 0.5 * window_error, "{impact_error} against {window_error}");
    assert!((impact_speed / window_speed - 1.0).abs() < 0.03, "{impact_speed} against {window_speed}");
}

/// The variant's names, its default and its parameter checks.
#[test]
fn variant_names_defaults_and_checks() {
    for v in [NmpcVariant::WindowOnly, NmpcVariant::AcrossImpact] {
        assert_eq!(NmpcVariant::parse(v.as_str()).unwrap(), v);
    }
    assert!(matches!(NmpcVariant::parse("impacts"), Err(BipedError::InvalidParameter { name: "variant", .. })));
    assert_eq!(NmpcParams::default().variant, NmpcVariant::WindowOnly);
    let sys = Biped::default();
    assert!(Nmpc::new(&sys, NmpcParams::default()).unwrap().step_to_step().is_none());
    for bad in [
        NmpcParams { impact_input_weight: 0.0, ..NmpcParams::across_impact(ActionMode::Full) },
        NmpcParams { impact_orbit_steps: 0, ..NmpcParams::across_impact(ActionMode::Full) },
        NmpcParams { friction_reserve: -1.0, ..NmpcParams::across_impact(ActionMode::Full) },
        NmpcParams { path_factor: f64::NAN, ..NmpcParams::default() },
    ] {
        assert!(matches!(Nmpc::new(&sys, bad), Err(BipedError::InvalidParameter { .. })));
    }
}
