//! Step-size study (docs/MODEL.md §7): the post-impact state and impact time of one single-support
//! phase versus `ss_step`, and the window-end state and force versus `ds_substeps`, each against a
//! much finer reference run. RK4 should show errors shrinking ~16x per halving.
//! `cargo run --release --example step_size_study`

use thruster_biped_core::{ds_interval, single_support, Biped, DsAction, HipTorque, Phase, SimSettings, VelocityRecoveryThrust};

fn with(base: &Biped, f: impl Fn(&mut SimSettings)) -> Biped {
    let mut settings = base.settings().clone();
    f(&mut settings);
    Biped::new(base.model().clone(), base.gait().clone(), *base.control(), settings).unwrap()
}

fn main() {
    let base = Biped::default();
    let s0 = base.nominal_start();
    let level = VelocityRecoveryThrust::default().level(&base, &s0).unwrap();
    let thrust: Vec<f64> = base.model().thrusters.iter().map(|t| level * t.max_thrust).collect();
    let window = |sys: &Biped| {
        let mut s = s0.clone();
        let mut force = None;
        while let Phase::Window { .. } = s.phase {
            let o = ds_interval(sys, &s, &DsAction { thrust: &thrust, hip_torque: HipTorque::Builtin }, None).unwrap();
            s = o.state;
            force = o.forces.stance;
        }
        (s, force.unwrap())
    };
    let (after_window, _) = window(&base);

    println!("single support from the nominal window's end (default: ss_step = {} s)", base.settings().ss_step);
    let ss = |h: f64| single_support(&with(&base, |s| s.ss_step = h), &after_window, None).unwrap().state;
    let reference = ss(1.25e-4);
    for h in [4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4] {
        let s = ss(h);
        println!(
            "  ss_step {h:.1e} s: impact-time error {:.2e} s, |q - q_ref| {:.2e} rad, |q' - q'_ref| {:.2e} rad/s",
            (s.time - reference.time).abs(),
            (s.qe - reference.qe).norm(),
            (s.qde - reference.qde).norm()
        );
    }
    println!("DS window from the nominal start (default: ds_substeps = {})", base.settings().ds_substeps);
    let (ref_state, ref_force) = window(&with(&base, |s| s.ds_substeps = 64));
    for n in [1, 2, 4, 8, 16] {
        let (s, f) = window(&with(&base, |s| s.ds_substeps = n));
        println!(
            "  ds_substeps {n:2} ({:.3} ms): |q - q_ref| {:.2e} rad, |q' - q'_ref| {:.2e} rad/s, |lambda - lambda_ref| {:.2e} N",
            base.settings().ds_interval * 1e3 / n as f64,
            (s.qe - ref_state.qe).norm(),
            (s.qde - ref_state.qde).norm(),
            ((f.normal - ref_force.normal).powi(2) + (f.tangential - ref_force.tangential).powi(2)).sqrt()
        );
    }
}
