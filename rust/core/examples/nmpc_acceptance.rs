//! Acceptance run of the NMPC baseline (issue: reference NMPC): from the nominal start and from
//! `starts` seeded perturbed starts, `steps` gait steps under the NMPC (thrust and full modes),
//! the default thrust law and zero thrust. Prints per policy: walks completed, windows with a
//! friction-cone or normal-force violation, mean window-end invariance error, decision times.
//!
//! `cargo run --release --example nmpc_acceptance -- [starts=50] [steps=100] [noise=0.05] [horizon] [weight_output]`

use std::time::Instant;

use thruster_biped_core::{
    decode_action, ds_interval, perturbed_start, seeded_rng, single_support, ActionMode, Biped, BipedState, DsAction, Nmpc, NmpcParams,
    Phase, ThrustLaw, VelocityRecoveryThrust, ZeroThrust,
};

#[derive(Default, Clone)]
struct Tally {
    walks_completed: usize,
    runs: usize,
    windows: usize,
    violating_windows: usize,
    errors: Vec<f64>,
    decision_ms: Vec<f64>,
    fallbacks: usize,
}

enum Policy {
    Nmpc(Box<Nmpc>),
    Law(Box<dyn ThrustLaw + Send>),
}

fn run(sys: &Biped, start: &BipedState, steps: u32, policy: &mut Policy, tally: &mut Tally) {
    let mut s = start.clone();
    tally.runs += 1;
    if let Policy::Nmpc(n) = policy {
        n.reset();
    }
    for _ in 0..steps {
        let mut window_margin = f64::INFINITY;
        while let Phase::Window { .. } = s.phase {
            let (thrust, torque) = match policy {
                Policy::Nmpc(n) => {
                    let t0 = Instant::now();
                    let d = n.decide(sys, &s).expect("decision");
                    tally.decision_ms.push(t0.elapsed().as_secs_f64() * 1e3);
                    tally.fallbacks += d.fallback as usize;
                    let dec = decode_action(sys.model(), n.params.mode, &d.action).expect("decode");
                    (dec.thrust, dec.hip_torque)
                }
                Policy::Law(l) => {
                    let mut t = vec![0.0; sys.model().thrusters.len()];
                    l.window_thrust(sys, &s, &mut t).expect("law");
                    (t, thruster_biped_core::HipTorque::Builtin)
                }
            };
            let out = ds_interval(sys, &s, &DsAction { thrust: &thrust, hip_torque: torque }, None).expect("interval");
            window_margin = window_margin.min(out.min_friction_margin).min(out.min_stance_normal);
            if out.termination.is_some() {
                tally.windows += 1;
                tally.violating_windows += 1;
                return;
            }
            s = out.state;
        }
        tally.windows += 1;
        tally.violating_windows += (window_margin < 0.0) as usize;
        tally.errors.push(sys.invariance_error(&s).total);
        let ss = single_support(sys, &s, None).expect("single support");
        if ss.termination.is_some() {
            return;
        }
        s = ss.state;
    }
    tally.walks_completed += 1;
}

fn pct(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let starts: u64 = a.first().map_or(50, |s| s.parse().unwrap());
    let steps: u32 = a.get(1).map_or(100, |s| s.parse().unwrap());
    let noise: f64 = a.get(2).map_or(0.05, |s| s.parse().unwrap());
    let horizon: Option<usize> = a.get(3).and_then(|s| s.parse().ok());
    let weight_output: Option<f64> = a.get(4).and_then(|s| s.parse().ok());
    let sys = Biped::default();
    let mut inits = vec![sys.nominal_start()];
    for seed in 0..starts {
        inits.push(perturbed_start(&sys, &mut seeded_rng(1000 + seed), noise).unwrap());
    }
    let params = |mode| {
        let mut p = NmpcParams { mode, horizon, ..NmpcParams::default() };
        if let Some(w) = weight_output {
            p.weight_output = w;
        }
        p
    };
    let names = ["nmpc (full)", "nmpc (thrust)", "default law", "zero thrust"];
    let make = |i: usize| -> Policy {
        match i {
            0 => Policy::Nmpc(Box::new(Nmpc::new(&sys, params(ActionMode::Full)).unwrap())),
            1 => Policy::Nmpc(Box::new(Nmpc::new(&sys, params(ActionMode::Thrust)).unwrap())),
            2 => Policy::Law(Box::new(VelocityRecoveryThrust::default())),
            _ => Policy::Law(Box::new(ZeroThrust)),
        }
    };
    println!("{} starts (nominal + {starts} seeded, joint-velocity noise {noise}), {steps} gait steps, horizon {horizon:?}", inits.len());
    println!(
        "{:14} {:>9} {:>10} {:>12} {:>12} {:>11} {:>11} {:>9}",
        "policy", "walks", "violating", "mean inv.", "p95 inv.", "median ms", "p95 ms", "fallback"
    );
    for (i, name) in names.iter().enumerate() {
        // Two threads, each with its own policy instance, over interleaved starts.
        let tallies: Vec<Tally> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..2)
                .map(|t| {
                    let (sys, inits) = (&sys, &inits);
                    scope.spawn(move || {
                        let mut policy = make(i);
                        let mut tally = Tally::default();
                        for s in inits.iter().skip(t).step_by(2) {
                            run(sys, s, steps, &mut policy, &mut tally);
                        }
                        tally
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let mut t = Tally::default();
        for x in tallies {
            t.walks_completed += x.walks_completed;
            t.runs += x.runs;
            t.windows += x.windows;
            t.violating_windows += x.violating_windows;
            t.errors.extend(x.errors);
            t.decision_ms.extend(x.decision_ms);
            t.fallbacks += x.fallbacks;
        }
        let mean = t.errors.iter().sum::<f64>() / t.errors.len().max(1) as f64;
        let (med, p95) = (pct(&mut t.decision_ms.clone(), 0.5), pct(&mut t.decision_ms, 0.95));
        println!(
            "{name:14} {:>4}/{:<4} {:>10} {:>12.5} {:>12.5} {:>11.3} {:>11.3} {:>9}",
            t.walks_completed,
            t.runs,
            t.violating_windows,
            mean,
            pct(&mut t.errors, 0.95),
            med,
            p95,
            t.fallbacks
        );
    }
}
