//! External pushes in single support.

use nalgebra::Vector2;
use thruster_biped_core::physics::dynamics::floating_energy;
use thruster_biped_core::physics::kinematics::{foot_position, Foot};
use thruster_biped_core::{
    ds_interval, single_support, single_support_with_push, Biped, BipedState, DsAction, EventKind, HipTorque, Phase, Push, Trajectory,
};

fn window_end(sys: &Biped) -> BipedState {
    let mut s = sys.nominal_start();
    while let Phase::Window { .. } = s.phase {
        s = ds_interval(sys, &s, &DsAction { thrust: &[27.0], hip_torque: HipTorque::Builtin }, None).unwrap().state;
    }
    s
}

/// The push happens once, at its phase; a zero impulse changes nothing; a forward push of 0.01 N s
/// makes the step faster and a backward one slower (0.05 N s already makes the stance foot slip:
/// the controller's reaction to the velocity jump loads the foot past the cone); the kinetic energy
/// rises for a forward push on the forward-moving hip.
#[test]
fn pushes_act_once_at_their_phase_and_in_their_direction() {
    let sys = Biped::default();
    let s = window_end(&sys);
    let plain = single_support(&sys, &s, None).unwrap();
    let zero = single_support_with_push(&sys, &s, Some(Push { theta: 0.5, impulse: Vector2::zeros() }), None).unwrap();
    // The step is split at the push's phase, so the motion agrees to the integrator's accuracy.
    assert!((plain.state.qe - zero.state.qe).amax() < 1e-7, "{:?} vs {:?}", plain.state.qe, zero.state.qe);
    let mut rec = Trajectory::default();
    let forward = single_support_with_push(&sys, &s, Some(Push { theta: 0.4, impulse: Vector2::new(0.01, 0.0) }), Some(&mut rec)).unwrap();
    let backward = single_support_with_push(&sys, &s, Some(Push { theta: 0.4, impulse: Vector2::new(-0.01, 0.0) }), None).unwrap();
    assert!(forward.duration < plain.duration && plain.duration < backward.duration);
    let pushes: Vec<_> = rec.events.iter().filter(|e| matches!(e.kind, EventKind::Push(_))).collect();
    assert_eq!(pushes.len(), 1);
    // At the push: two samples at its time, before and after the jump, at the push's phase.
    let t = pushes[0].time;
    let i = rec.samples.iter().rposition(|x| x.time == t).expect("a sample at the push");
    assert_eq!(rec.samples[i - 1].time, t);
    let theta = sys.gait().phase(rec.samples[i].qe[0]);
    assert!((theta - 0.4).abs() < 1e-6, "pushed at theta {theta}");
    // The impulse goes into the robot's linear momentum through the hip (the pinned stance foot takes
    // the rest): the energy rises for a forward push on a forward-moving hip.
    let (k_after, _) = floating_energy(sys.model(), &rec.samples[i].qe, &rec.samples[i].qde);
    let (k_before, _) = floating_energy(sys.model(), &rec.samples[i - 1].qe, &rec.samples[i - 1].qde);
    assert!(k_after > k_before, "{k_before} -> {k_after}");
    assert!((foot_position(sys.model(), &rec.samples[i].qe, Foot::Stance)[0] - s.stance_anchor).abs() < 1e-12);
}

#[test]
fn non_finite_pushes_are_refused() {
    let sys = Biped::default();
    let s = window_end(&sys);
    assert!(single_support_with_push(&sys, &s, Some(Push { theta: f64::NAN, impulse: Vector2::zeros() }), None).is_err());
    assert!(single_support_with_push(&sys, &s, Some(Push { theta: 0.5, impulse: Vector2::new(f64::INFINITY, 0.0) }), None).is_err());
}

/// The clock goes on from the push: a step cut short by a push is followed by full steps from the
/// push's time (no step of the record is longer than `ss_step`), so a zero push leaves the phase's
/// duration and hip work as they are, to the integrator's accuracy (the trapezoidal work on the
/// shifted grid differs at O(h^2); a push that stole `h - tau` from the clock would add ~1e-3).
#[test]
fn time_runs_on_from_the_push() {
    let sys = Biped::default();
    let s = window_end(&sys);
    let plain = single_support(&sys, &s, None).unwrap();
    let mut rec = Trajectory::default();
    let zero = single_support_with_push(&sys, &s, Some(Push { theta: 0.5, impulse: Vector2::zeros() }), Some(&mut rec)).unwrap();
    let h = sys.settings().ss_step;
    let longest = rec.samples.windows(2).map(|w| w[1].time - w[0].time).fold(0.0, f64::max);
    assert!(longest <= h * (1.0 + 1e-9), "a step of {longest} s");
    assert!((plain.duration - zero.duration).abs() < 1e-7, "{} vs {} s", plain.duration, zero.duration);
    assert!((plain.hip_work - zero.hip_work).abs() < 1e-4 * plain.hip_work, "{} vs {} J", plain.hip_work, zero.hip_work);
}

/// A push far beyond any the robot could survive ends the phase with finite figures: the phase's
/// hip work, duration and state stay finite whatever the impulse (an overflowing step ends the run
/// as `Numerical`, see `SsRun::step`).
#[test]
fn huge_pushes_end_the_phase_with_finite_figures() {
    let sys = Biped::default();
    let s = window_end(&sys);
    for magnitude in [1e2, 1e4, 1e6, 3.9e8, 1e10, 1e14] {
        for (dx, dz) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0), (0.7, -0.7)] {
            let push = Push { theta: 0.3, impulse: Vector2::new(dx * magnitude, dz * magnitude) };
            let out = single_support_with_push(&sys, &s, Some(push), None).unwrap();
            assert!(out.termination.is_some(), "survived a {magnitude} N s push");
            assert!(out.hip_work.is_finite() && out.duration.is_finite(), "{magnitude} N s: {out:?}");
            assert!(out.state.check_finite().is_ok(), "{magnitude} N s: {:?}", out.state);
            assert!(!out.min_friction_margin.is_nan(), "{magnitude} N s");
        }
    }
}
