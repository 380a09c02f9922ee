//! Walking tests of the default gait and the saved reference trajectory.
//!
//! `THRUSTER_BIPED_BLESS=1 cargo test --release -p thruster-biped-core --test gait_walk` rewrites
//! `tests/data/reference_trajectory.json` from the current model (do that only for an intended
//! change of the dynamics, and say so in the commit).

use nalgebra::{SVector, Vector3};
use thruster_biped_core::control::hzd::{feedback_linearizing_torque, hzd_target};
use thruster_biped_core::physics::dynamics::pinned_dynamics;
use thruster_biped_core::physics::impact::relabel_joints;
use thruster_biped_core::physics::kinematics::{foot_position, pinned_to_floating, Foot};
use thruster_biped_core::sim::integrate::rk4_step;
use thruster_biped_core::{
    perturbed_start, seeded_rng, simulate, Biped, BipedError, BipedState, ConstantThrust, ImpactKind, PhaseTag, SimulationResult,
    ThrustLaw, Trajectory, Vector5, VelocityRecoveryThrust, ZeroThrust,
};

fn run(sys: &Biped, start: &BipedState, steps: u32, law: &mut dyn ThrustLaw, record: bool) -> SimulationResult {
    simulate(sys, start, steps, law, record).expect("simulate returns Ok on valid input")
}

/// Checks every step's window of a rollout that must not have failed.
fn assert_clean_walk(sys: &Biped, result: &SimulationResult, steps: usize, label: &str) {
    assert_eq!(result.termination, None, "{label}: terminated");
    assert_eq!(result.completed_steps(), steps, "{label}: completed steps");
    assert_eq!(result.steps.len(), steps);
    let mu = sys.model().friction;
    for s in &result.steps {
        let w = &s.window;
        assert!(w.min_friction_margin >= 0.0, "{label} step {}: friction margin {}", s.index, w.min_friction_margin);
        assert!(w.min_stance_normal > 0.0, "{label} step {}: stance normal {}", s.index, w.min_stance_normal);
        assert!(w.max_friction_ratio <= mu, "{label} step {}: friction ratio {} > mu {mu}", s.index, w.max_friction_ratio);
        let ss = s.single_support.as_ref().expect("single support ran");
        assert!(ss.impact.is_some() && ss.termination.is_none(), "{label} step {}", s.index);
        assert!(ss.min_friction_margin >= 0.0, "{label} step {}: single-support friction margin {}", s.index, ss.min_friction_margin);
        // A real step, not the mid-stance scuff of rigid legs (physics-findings 7): close to the
        // nominal 2 l sin(alpha) = 0.251 m.
        let nominal_length = 2.0 * sys.model().leg_length * (0.5 * sys.gait().phase_span()).sin();
        assert!(
            (ss.step_length / nominal_length - 1.0).abs() < 0.05,
            "{label} step {}: step length {} vs nominal {nominal_length}",
            s.index,
            ss.step_length
        );
        let impact = ss.impact.as_ref().unwrap();
        assert_eq!(impact.kind, ImpactKind::SingleContact, "{label} step {}", s.index);
        assert!(impact.landing_impulse.normal > 0.0 && impact.in_friction_cone, "{label} step {}: impact {impact:?}", s.index);
    }
}

/// `q1'` at the end of each DS window (the last window sample before single support).
fn window_end_velocities(trajectory: &Trajectory) -> Vec<f64> {
    let s = &trajectory.samples;
    (1..s.len()).filter(|&i| s[i - 1].phase == PhaseTag::Window && s[i].phase == PhaseTag::SingleSupport).map(|i| s[i - 1].qde[0]).collect()
}

fn spread(v: &[f64]) -> f64 {
    v.iter().cloned().fold(f64::NEG_INFINITY, f64::max) - v.iter().cloned().fold(f64::INFINITY, f64::min)
}

// ---------------------------------------------------------------------------------------------
// 9. The default gait walks

#[test]
fn default_gait_walks_100_steps_from_nominal_and_perturbed_starts() {
    let sys = Biped::default();
    let start = sys.nominal_start();
    let result = run(&sys, &start, 100, &mut VelocityRecoveryThrust::default(), false);
    assert_clean_walk(&sys, &result, 100, "nominal");
    // It settles on a periodic orbit: the post-impact stance velocity of the last steps repeats.
    let post: Vec<f64> = result.steps.iter().map(|s| s.single_support.as_ref().unwrap().state.qde[0]).collect();
    assert!(spread(&post[50..]) < 1e-6, "post-impact q1' not periodic: spread {:e}", spread(&post[50..]));
    // 100 steps of about 0.25 m each.
    let x_final = result.final_state.stance_anchor;
    assert!((20.0..30.0).contains(&x_final), "walked {x_final} m in 100 steps");

    // Perturbed starts: +-5 % noise on the joint velocities, kept consistent with the feet in
    // contact (the crate's one perturbation routine, the env's reset noise).
    let mut rng = seeded_rng(0xBEEF_0009);
    for trial in 0..3 {
        let perturbed = perturbed_start(&sys, &mut rng, 0.05).unwrap();
        assert!((perturbed.qe - start.qe).amax() < 1e-12 && perturbed.qde != start.qde);
        let qd = perturbed.qd();
        let result = run(&sys, &perturbed, 100, &mut VelocityRecoveryThrust::default(), false);
        assert_clean_walk(&sys, &result, 100, &format!("perturbed #{trial} (qd {qd:?})"));
        let last = result.steps.last().unwrap().single_support.as_ref().unwrap().state.qde[0];
        assert!((last - post[99]).abs() < 1e-6, "perturbed #{trial} converges to {last}, nominal {}", post[99]);
    }
}

/// The hybrid glue: each window lasts exactly its 10 intervals, the stance foot stays at its anchor,
/// touchdown happens with the swing foot on the ground, and the relabelled post-impact state has its
/// new stance foot at rest at the new anchor and the rear foot where the old stance foot was.
#[test]
fn steps_are_glued_consistently() {
    let sys = Biped::default();
    let model = &sys.model();
    let start = sys.nominal_start();
    let result = run(&sys, &start, 5, &mut VelocityRecoveryThrust::default(), true);
    assert_clean_walk(&sys, &result, 5, "glue");
    let window = sys.settings().window_duration();
    let trajectory = result.trajectory.as_ref().unwrap();
    let mut anchor = start.stance_anchor;
    let mut worst_window_drift: f64 = 0.0;
    for (k, step) in result.steps.iter().enumerate() {
        let ss = step.single_support.as_ref().unwrap();
        let ss_start = ss.state.time - ss.duration;
        assert!((ss_start - step.start_time - window).abs() < 1e-12, "step {k}: window lasted {}", ss_start - step.start_time);
        // Samples of this step's window: the stance foot is held at (anchor, 0) by the contact law.
        for s in trajectory.samples.iter().filter(|s| s.phase == PhaseTag::Window && s.gait_step == step.index) {
            assert_eq!(s.stance_anchor, anchor);
            let p = foot_position(model, &s.qe, Foot::Stance);
            worst_window_drift = worst_window_drift.max((p - nalgebra::Vector2::new(anchor, 0.0)).amax());
        }
        // The last single-support sample is the pre-impact state: swing foot on the ground, ahead.
        let pre = trajectory
            .samples
            .iter()
            .rfind(|s| s.phase == PhaseTag::SingleSupport && s.gait_step == step.index)
            .expect("single-support samples");
        let swing = foot_position(model, &pre.qe, Foot::Swing);
        assert!(swing[1].abs() < 1e-9 && swing[1] <= 0.0, "step {k}: swing foot height at touchdown {}", swing[1]);
        assert!((swing[0] - anchor - ss.step_length).abs() < 1e-12, "step {k}: step length");
        // Post-impact, relabelled.
        let post = &ss.state;
        assert_eq!(post.gait_steps, step.index + 1);
        assert!(matches!(post.phase, thruster_biped_core::Phase::Window { interval: 0 }));
        assert!((post.stance_anchor - swing[0]).abs() < 1e-12);
        let new_stance = foot_position(model, &post.qe, Foot::Stance);
        assert!((new_stance - swing).amax() < 1e-12, "step {k}: new stance foot {new_stance:?} vs landing point {swing:?}");
        let v = thruster_biped_core::physics::kinematics::foot_velocity(model, &post.qe, &post.qde, Foot::Stance);
        assert!(v.amax() < 1e-12, "step {k}: new stance foot moves after impact: {v:?}");
        let rear = foot_position(model, &post.qe, Foot::Swing);
        assert!((rear - nalgebra::Vector2::new(anchor, 0.0)).amax() < 1e-9, "step {k}: rear foot {rear:?} vs old anchor {anchor}");
        assert!(post.rear_anchor.is_none(), "single-contact impact keeps only the landing foot");
        anchor = post.stance_anchor;
    }
    eprintln!("stance foot drift from its anchor in the windows: {worst_window_drift:e} m");
    assert!(worst_window_drift < 1e-8, "stance foot drifts {worst_window_drift} m in the window");
}

// ---------------------------------------------------------------------------------------------
// 10. Thrust is needed, and it must be feedback

#[test]
fn without_thrust_the_robot_fails_within_three_steps() {
    let sys = Biped::default();
    let result = run(&sys, &sys.nominal_start(), 3, &mut ZeroThrust, false);
    eprintln!("zero thrust: {:?} after {} completed steps", result.termination, result.completed_steps());
    assert!(result.termination.is_some(), "the robot walked 3 steps without thrust");
    assert!(result.completed_steps() < 3);
    let reason = result.termination.unwrap();
    // Without thrust the robot does not reach the next impact: it stalls (falls back).
    assert_eq!(reason, thruster_biped_core::TerminationReason::Stalled, "termination {reason:?}");
}

#[test]
fn constant_thrust_drifts_while_the_recovery_law_holds_the_speed() {
    let sys = Biped::default();
    let start = sys.nominal_start();
    let level = VelocityRecoveryThrust::default().level(&sys, &start).expect("level");
    let thrust = level * sys.model().thrusters[0].max_thrust;
    eprintln!("recovery level at the nominal start: {level} ({thrust} N)");
    assert!(level > 0.05 && level < 0.95, "level {level} should be interior");

    let steps = 20;
    let feedback = run(&sys, &start, steps, &mut VelocityRecoveryThrust::default(), true);
    assert_clean_walk(&sys, &feedback, steps as usize, "recovery");
    let v_feedback = window_end_velocities(feedback.trajectory.as_ref().unwrap());
    assert_eq!(v_feedback.len(), steps as usize);

    let constant = run(&sys, &start, steps, &mut ConstantThrust(vec![thrust]), true);
    let v_constant = window_end_velocities(constant.trajectory.as_ref().unwrap());
    eprintln!(
        "window-end q1': recovery {:?} (spread {:e}); constant {thrust:.3} N: {:?}, termination {:?} after {} steps",
        v_feedback,
        spread(&v_feedback),
        v_constant,
        constant.termination,
        constant.completed_steps()
    );
    // Same first window: same thrust, same state.
    assert!((v_constant[0] - v_feedback[0]).abs() < 1e-9);
    // The feedback law holds the window-end speed: within 0.01 rad/s over all 20 steps (the first
    // steps settle from the nominal start), and exactly periodic once settled.
    assert!(spread(&v_feedback) < 1e-2, "recovery spread {:e}", spread(&v_feedback));
    assert!(spread(&v_feedback[8..]) < 1e-10, "recovery spread after settling {:e}", spread(&v_feedback[8..]));
    // The same thrust held constant lets the speed decay every step until the robot stalls
    // (observed: 1.896, 1.770, 1.630, 1.457, 1.230, 0.880 rad/s, then Stalled in step 6).
    assert!(constant.termination.is_some(), "constant thrust walked {} steps", constant.completed_steps());
    assert!(constant.completed_steps() < 10, "constant thrust lasted {} steps", constant.completed_steps());
    assert!(v_constant.windows(2).all(|w| w[1] < w[0] - 0.05), "constant-thrust speeds do not decay: {v_constant:?}");
    assert!(
        spread(&v_constant) > 100.0 * spread(&v_feedback),
        "constant spread {} vs recovery {}",
        spread(&v_constant),
        spread(&v_feedback)
    );
}

// ---------------------------------------------------------------------------------------------
// 11. Gait geometry and the nominal orbit

#[test]
fn gait_configuration_is_periodic_and_the_swing_foot_clears_the_ground() {
    let sys = Biped::default();
    let gait = &sys.gait();
    let start = gait.configuration(0.0);
    let end = gait.configuration(1.0);
    assert!((relabel_joints(&end) - start).amax() < 1e-12, "R q(1) = {:?} != q(0) = {start:?}", relabel_joints(&end));
    // Both feet on the ground at the ends of the step; the torso keeps its absolute angle.
    for theta in [0.0, 1.0] {
        let (qe, _) = pinned_to_floating(sys.model(), &gait.configuration(theta), &Vector3::zeros(), 0.0);
        assert!(foot_position(sys.model(), &qe, Foot::Swing)[1].abs() < 1e-12, "theta {theta}: swing foot height");
    }
    assert!((start.sum() - end.sum()).abs() < 1e-12);
    // Swing foot above ground in the second half, and ahead of the stance foot late in the step.
    let mut min_height = f64::INFINITY;
    for k in 1..100 {
        let theta = 0.5 + 0.5 * k as f64 / 100.0;
        let (qe, _) = pinned_to_floating(sys.model(), &gait.configuration(theta), &Vector3::zeros(), 0.0);
        let p = foot_position(sys.model(), &qe, Foot::Swing);
        assert!(p[1] > 0.0, "theta {theta}: swing foot at height {}", p[1]);
        min_height = min_height.min(p[1]);
        if theta > 0.6 {
            assert!(p[0] > 0.0, "theta {theta}: swing foot behind the stance foot");
        }
    }
    // The clearance must exceed the height that arms the touchdown guard, or no step would end.
    // (Rigid knee-less legs: the peak clearance of the default gait is only a few millimetres.)
    let max_height = (1..100)
        .map(|k| {
            let theta = 0.5 + 0.5 * k as f64 / 100.0;
            let (qe, _) = pinned_to_floating(sys.model(), &gait.configuration(theta), &Vector3::zeros(), 0.0);
            foot_position(sys.model(), &qe, Foot::Swing)[1]
        })
        .fold(f64::NEG_INFINITY, f64::max);
    eprintln!("swing clearance on (0.5, 1): max {max_height} m, min {min_height} m");
    assert!(max_height > 1.5 * sys.settings().touchdown_arm_height, "peak swing clearance {max_height} m");
}

#[test]
fn nominal_orbit_has_positive_phase_velocity_and_matches_the_hzd_closed_loop() {
    let sys = Biped::default();
    let orbit = sys.orbit();
    assert!(orbit.reaches_impact());
    assert!(orbit.step_period.is_finite() && orbit.step_period > 0.05 && orbit.step_period < 2.0, "period {}", orbit.step_period);
    assert!((orbit.stance_velocity(0.0) - sys.gait().nominal_stance_velocity).abs() < 1e-12);
    for k in 0..=200 {
        let theta = k as f64 / 200.0;
        let v = orbit.stance_velocity(theta);
        assert!(v.is_finite() && v > 0.1, "theta {theta}: orbit q1' = {v}");
    }
    // Closed loop from the orbit's start, integrated here from the pinned dynamics and the HZD
    // feedback law (independent of the simulator and of any reference governor): the controller
    // keeps the state on the zero-dynamics manifold, so the stance velocity follows the tabulated
    // orbit and theta reaches 1 after the orbit's period.
    let (q0, qd0) = sys.gait().state_on_manifold(0.0, orbit.stance_velocity(0.0));
    let rhs = |x: &SVector<f64, 6>| -> Result<SVector<f64, 6>, BipedError> {
        let q = Vector3::new(x[0], x[1], x[2]);
        let qd = Vector3::new(x[3], x[4], x[5]);
        let pinned = pinned_dynamics(sys.model(), &q, &qd);
        let target = hzd_target(sys.gait(), sys.control(), &q, &qd);
        let u = feedback_linearizing_torque(&pinned, &Vector3::zeros(), &target)?;
        assert!(u.amax() < sys.model().torque_limit, "torque {u:?} would saturate");
        let qdd = pinned.mass.cholesky().expect("SPD").solve(&(Vector3::new(0.0, u[0], u[1]) - pinned.bias));
        Ok(SVector::<f64, 6>::new(qd[0], qd[1], qd[2], qdd[0], qdd[1], qdd[2]))
    };
    let h = 1e-3;
    let mut x = SVector::<f64, 6>::new(q0[0], q0[1], q0[2], qd0[0], qd0[1], qd0[2]);
    let mut t = 0.0;
    let mut worst: f64 = 0.0;
    let mut worst_surface: f64 = 0.0;
    loop {
        let next = rk4_step(&x, h, rhs).expect("closed loop");
        if next[0] >= sys.gait().q1_end {
            // Secant on the step length for q1(t + tau) = q1_end.
            let (mut a, mut b) = (0.0, h);
            let (mut fa, mut fb) = (x[0] - sys.gait().q1_end, next[0] - sys.gait().q1_end);
            for _ in 0..50 {
                let tau = b - fb * (b - a) / (fb - fa);
                let f = rk4_step(&x, tau, rhs).unwrap()[0] - sys.gait().q1_end;
                (a, fa, b, fb) = (b, fb, tau, f);
                if f.abs() < 1e-15 {
                    break;
                }
            }
            t += b;
            x = rk4_step(&x, b, rhs).unwrap();
            break;
        }
        x = next;
        t += h;
        let theta = sys.gait().phase(x[0]);
        worst = worst.max((x[3] - orbit.stance_velocity(theta)).abs());
        let q = Vector3::new(x[0], x[1], x[2]);
        worst_surface = worst_surface.max((q - sys.gait().configuration(theta)).amax());
        assert!(t < 2.0 * orbit.step_period, "the closed loop did not reach theta = 1");
    }
    let v_end = orbit.stance_velocity(1.0);
    eprintln!(
        "orbit vs closed loop: worst |dq1'| {worst:e}, off-surface {worst_surface:e}, q1' at impact {} vs {v_end}, time {t} vs period {}",
        x[3], orbit.step_period
    );
    assert!(worst_surface < 1e-9, "closed loop left the constraint surface by {worst_surface}");
    assert!(worst < 2e-5, "closed loop departs from the orbit by {worst} rad/s");
    assert!((x[3] - v_end).abs() < 2e-5, "q1' at theta = 1: {} vs orbit {v_end}", x[3]);
    assert!((t - orbit.step_period).abs() < 1e-5, "time to theta = 1: {t} vs period {}", orbit.step_period);
}

// ---------------------------------------------------------------------------------------------
// 12. Reference trajectory

const REFERENCE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/reference_trajectory.json");
const SPACING: f64 = 0.02;
const REFERENCE_STEPS: u32 = 3;

/// The samples nearest to t = 0, 0.02, 0.04, ... (ties: the earlier sample).
fn reference_samples(trajectory: &Trajectory) -> Vec<(f64, Vector5, Vector5)> {
    let samples = &trajectory.samples;
    let t_last = samples.last().unwrap().time;
    let mut picked = Vec::new();
    let mut k = 0;
    while SPACING * k as f64 <= t_last {
        let t = SPACING * k as f64;
        let mut best = 0;
        for (i, s) in samples.iter().enumerate() {
            if (s.time - t).abs() < (samples[best].time - t).abs() {
                best = i;
            }
        }
        picked.push((samples[best].time, samples[best].qe, samples[best].qde));
        k += 1;
    }
    picked
}

#[test]
fn reference_trajectory_is_reproduced() {
    let sys = Biped::default();
    let result = run(&sys, &sys.nominal_start(), REFERENCE_STEPS, &mut VelocityRecoveryThrust::default(), true);
    assert_eq!(result.termination, None);
    assert_eq!(result.completed_steps(), REFERENCE_STEPS as usize);
    let picked = reference_samples(result.trajectory.as_ref().unwrap());
    assert!(picked.len() > 30, "only {} samples", picked.len());

    if std::env::var("THRUSTER_BIPED_BLESS").as_deref() == Ok("1") {
        let samples: Vec<serde_json::Value> =
            picked.iter().map(|(t, qe, qde)| serde_json::json!({ "time": t, "qe": qe.as_slice(), "qde": qde.as_slice() })).collect();
        let doc = serde_json::json!({
            "description": "simulate(Biped::default(), nominal_start, 3 steps, VelocityRecoveryThrust::default(), record): \
                the recorded samples nearest to t = 0, 0.02, 0.04, ... s. qe = (q1, q2, q3, x_hip, y_hip), qde its rate. \
                Regenerate with THRUSTER_BIPED_BLESS=1 cargo test --release -p thruster-biped-core --test gait_walk.",
            "gait_steps": REFERENCE_STEPS,
            "spacing": SPACING,
            "samples": samples,
        });
        std::fs::create_dir_all(std::path::Path::new(REFERENCE).parent().unwrap()).unwrap();
        std::fs::write(REFERENCE, serde_json::to_string_pretty(&doc).unwrap() + "\n").unwrap();
        eprintln!("blessed {} samples into {REFERENCE}", picked.len());
        return;
    }

    let text = std::fs::read_to_string(REFERENCE).unwrap_or_else(|e| panic!("{REFERENCE}: {e} (generate it with THRUSTER_BIPED_BLESS=1)"));
    let doc: serde_json::Value = serde_json::from_str(&text).expect("reference JSON");
    assert_eq!(doc["gait_steps"].as_u64(), Some(REFERENCE_STEPS as u64));
    assert_eq!(doc["spacing"].as_f64(), Some(SPACING));
    let stored = doc["samples"].as_array().expect("samples");
    assert_eq!(stored.len(), picked.len(), "number of reference samples");
    let vec5 = |v: &serde_json::Value| -> Vector5 {
        let a: Vec<f64> = v.as_array().expect("array").iter().map(|x| x.as_f64().expect("number")).collect();
        assert_eq!(a.len(), 5);
        Vector5::from_column_slice(&a)
    };
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
    for (k, (s, (t, qe, qde))) in stored.iter().zip(&picked).enumerate() {
        let t_ref = s["time"].as_f64().expect("time");
        let (qe_ref, qde_ref) = (vec5(&s["qe"]), vec5(&s["qde"]));
        assert!(close(*t, t_ref), "sample {k}: time {t} vs reference {t_ref}");
        for i in 0..5 {
            assert!(close(qe[i], qe_ref[i]), "sample {k} (t = {t_ref}): qe[{i}] = {} vs reference {}", qe[i], qe_ref[i]);
            assert!(close(qde[i], qde_ref[i]), "sample {k} (t = {t_ref}): qde[{i}] = {} vs reference {}", qde[i], qde_ref[i]);
        }
    }
}
