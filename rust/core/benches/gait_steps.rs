//! Simulator throughput: gait steps per second on one core, and the time of one single-support
//! phase and one DS window, in a release build. `cargo bench -p thruster-biped-core --bench gait_steps`
//!
//! A gait step is a DS window (10 control intervals of 2 ms, the built-in joint controller running
//! continuously) plus the single support to the next impact. The thrust of each window is the
//! level the default law picked on a 100-step walk, replayed, so that the timing is of the
//! simulator, not of the law's root finding (timed separately below).

use std::hint::black_box;
use std::time::Instant;

use thruster_biped_core::{
    ds_interval, simulate, single_support, Biped, BipedState, DsAction, HipTorque, Phase, ThrustLaw, VelocityRecoveryThrust,
};

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    let sys = Biped::default();
    // Record the window-start states and thrust levels of a 100-step walk.
    let mut law = VelocityRecoveryThrust::default();
    let mut state = sys.nominal_start();
    let mut starts: Vec<(BipedState, Vec<f64>)> = Vec::new();
    let mut thrust = vec![0.0; sys.model().thrusters.len()];
    for _ in 0..100 {
        law.window_thrust(&sys, &state, &mut thrust).unwrap();
        starts.push((state.clone(), thrust.clone()));
        let r = simulate(&sys, &state, 1, &mut law, false).unwrap();
        assert!(r.termination.is_none(), "the default gait walks");
        state = r.final_state;
    }

    let window = |start: &BipedState, thrust: &[f64]| -> BipedState {
        let mut s = start.clone();
        while let Phase::Window { .. } = s.phase {
            s = ds_interval(&sys, &s, &DsAction { thrust, hip_torque: HipTorque::Builtin }, None).unwrap().state;
        }
        s
    };
    let ends: Vec<BipedState> = starts.iter().map(|(s, t)| window(s, t)).collect();

    let repeats = 15;
    let (mut step_rates, mut window_us, mut ss_us) = (vec![], vec![], vec![]);
    for _ in 0..repeats {
        let t0 = Instant::now();
        for ((s, t), _) in starts.iter().zip(&ends) {
            let after_window = window(s, t);
            black_box(single_support(&sys, &after_window, None).unwrap());
        }
        step_rates.push(starts.len() as f64 / t0.elapsed().as_secs_f64());
        let t0 = Instant::now();
        for (s, t) in &starts {
            black_box(window(s, t));
        }
        window_us.push(t0.elapsed().as_secs_f64() * 1e6 / starts.len() as f64);
        let t0 = Instant::now();
        for e in &ends {
            black_box(single_support(&sys, e, None).unwrap());
        }
        ss_us.push(t0.elapsed().as_secs_f64() * 1e6 / ends.len() as f64);
    }
    let mut law_us = vec![];
    for (s, _) in starts.iter().take(40) {
        let t0 = Instant::now();
        black_box(VelocityRecoveryThrust::default().level(&sys, s).unwrap());
        law_us.push(t0.elapsed().as_secs_f64() * 1e6);
    }
    let ss_steps: f64 = ends.iter().map(|e| single_support(&sys, e, None).unwrap().duration).sum::<f64>() / ends.len() as f64;
    println!("thruster-biped-core simulator benchmark ({} gait steps x {repeats} repeats, one thread)", starts.len());
    println!(
        "  settings: ss_step {} s, ds_interval {} s x {} substeps, window {} intervals; mean SS duration {:.3} s",
        sys.settings().ss_step,
        sys.settings().ds_interval,
        sys.settings().ds_substeps,
        sys.settings().window_intervals,
        ss_steps
    );
    println!(
        "  gait steps per second (median of repeats): {:.0}  [min {:.0}, max {:.0}]",
        median(&mut step_rates),
        step_rates.iter().cloned().fold(f64::INFINITY, f64::min),
        step_rates.iter().cloned().fold(0.0, f64::max)
    );
    println!("  one DS window (10 intervals):   median {:.1} us", median(&mut window_us));
    println!("  one single-support phase:        median {:.1} us", median(&mut ss_us));
    let plain = Biped::default().with_governor(thruster_biped_core::GovernorParams::disabled()).unwrap();
    let mut plain_us = vec![];
    for _ in 0..repeats {
        let t0 = Instant::now();
        for e in &ends {
            black_box(single_support(&plain, e, None).unwrap());
        }
        plain_us.push(t0.elapsed().as_secs_f64() * 1e6 / ends.len() as f64);
    }
    println!("  one single-support phase, governor off: median {:.1} us", median(&mut plain_us));
    println!(
        "  default thrust law, one window's root finding: median {:.0} us, p95 {:.0} us",
        median(&mut law_us.clone()),
        percentile(&mut law_us, 0.95)
    );
}
