//! Benchmark of the NMPC that plans across the impact (issue 12) against the window-only NMPC:
//! `starts` seeded perturbed starts (joint-velocity noise `noise`), `steps` gait steps each, both
//! action modes. Prints per controller: walks completed, mean window-end invariance error and its
//! parts, walking speed (distance over time of the completed walks), smallest friction margins, decision times, construction time.
//!
//! `cargo run --release --example nmpc_impact -- [starts=50] [steps=20] [noise=0.05] [modes=full,thrust] [weight_phase_velocity] [friction_reserve]`

use std::time::Instant;

use thruster_biped_core::{
    decode_action, ds_interval, perturbed_start, seeded_rng, single_support, ActionMode, Biped, BipedState, DsAction, Nmpc, NmpcParams,
    NmpcVariant, Phase, StepToStepModel,
};

#[derive(Default, Clone)]
struct Tally {
    walks_completed: usize,
    runs: usize,
    errors: Vec<[f64; 4]>,
    distance: f64,
    duration: f64,
    window_margin: f64,
    ss_margin: f64,
    decision_ms: Vec<f64>,
    iterations: Vec<f64>,
    fallbacks: usize,
}

/// A controller of the benchmark: an NMPC, or the event-based Poincaré-map LQR (its window's
/// actions decided at the window's start, applied open loop).
#[derive(Clone)]
enum Controller {
    Nmpc(Box<Nmpc>),
    PoincareLqr(Box<StepToStepModel>, Vec<Vec<f64>>),
}

fn run(sys: &Biped, start: &BipedState, steps: u32, controller: &mut Controller, tally: &mut Tally) {
    let mut s = start.clone();
    tally.runs += 1;
    if let Controller::Nmpc(n) = controller {
        n.reset();
    }
    let (x0, t0) = (s.stance_anchor, s.time);
    for _ in 0..steps {
        while let Phase::Window { .. } = s.phase {
            let clock = Instant::now();
            let (mode, action) = match controller {
                Controller::Nmpc(n) => {
                    let d = n.decide(sys, &s).expect("decision");
                    tally.fallbacks += d.fallback as usize;
                    tally.iterations.push(d.iterations as f64);
                    (n.params.mode, d.action)
                }
                Controller::PoincareLqr(model, plan) => {
                    let Phase::Window { interval } = s.phase else { unreachable!() };
                    if interval == 0 {
                        *plan = model.lqr_window_actions(&s).expect("lqr");
                    }
                    let mode = if plan[0].len() == sys.model().thrusters.len() { ActionMode::Thrust } else { ActionMode::Full };
                    (mode, plan[interval as usize].clone())
                }
            };
            tally.decision_ms.push(clock.elapsed().as_secs_f64() * 1e3);
            let dec = decode_action(sys.model(), mode, &action).expect("decode");
            let out = ds_interval(sys, &s, &DsAction { thrust: &dec.thrust, hip_torque: dec.hip_torque }, None).expect("interval");
            tally.window_margin = tally.window_margin.min(out.min_friction_margin);
            if out.termination.is_some() {
                return;
            }
            s = out.state;
        }
        let e = sys.invariance_error(&s);
        tally.errors.push([e.total, e.output, e.output_rate, e.phase_velocity.abs()]);
        let ss = single_support(sys, &s, None).expect("single support");
        tally.ss_margin = tally.ss_margin.min(ss.min_friction_margin);
        if ss.termination.is_some() {
            return;
        }
        s = ss.state;
    }
    tally.walks_completed += 1;
    tally.distance += s.stance_anchor - x0;
    tally.duration += s.time - t0;
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let starts: u64 = a.first().map_or(50, |s| s.parse().unwrap());
    let steps: u32 = a.get(1).map_or(20, |s| s.parse().unwrap());
    let noise: f64 = a.get(2).map_or(0.05, |s| s.parse().unwrap());
    let modes: Vec<ActionMode> = a.get(3).map_or("full,thrust", |s| s.as_str()).split(',').map(|m| ActionMode::parse(m).unwrap()).collect();
    let weight_phase_velocity: Option<f64> = a.get(4).and_then(|s| s.parse().ok());
    let friction_reserve: Option<f64> = a.get(5).and_then(|s| s.parse().ok());
    let sys = Biped::default();
    let inits: Vec<BipedState> = (0..starts).map(|seed| perturbed_start(&sys, &mut seeded_rng(1000 + seed), noise).unwrap()).collect();
    println!("{starts} seeded starts (joint-velocity noise {noise}), {steps} gait steps, weight_phase_velocity {weight_phase_velocity:?}, friction_reserve {friction_reserve:?} (across-impact rows; None: NmpcParams::across_impact)");
    println!(
        "{:7} {:9} {:>7} {:>9} {:>9} {:>9} {:>8} {:>8} {:>9} {:>8} {:>9} {:>7} {:>6} {:>8} {:>8}",
        "mode",
        "nmpc",
        "walks",
        "mean inv",
        "med inv",
        "|y|",
        "|y'|",
        "|dq1'|",
        "speed m/s",
        "min fm W",
        "min fm SS",
        "med ms",
        "med it",
        "fallback",
        "build ms"
    );
    for &mode in &modes {
        // The paper's window-only NMPC; the across-impact NMPC; and, to show what the step-to-step
        // value adds, the across-impact parameters with the value left out; and the event-based
        // Poincaré-map LQR on the across-impact NMPC's step-to-step model (the published method).
        let mut across = NmpcParams::across_impact(mode);
        if let Some(w) = weight_phase_velocity {
            across.weight_phase_velocity = w;
        }
        if let Some(r) = friction_reserve {
            across.friction_reserve = r;
        }
        let controllers = [
            ("window", NmpcParams { mode, ..NmpcParams::default() }),
            ("impact", across.clone()),
            ("no value", NmpcParams { variant: NmpcVariant::WindowOnly, ..across.clone() }),
            ("lqr", across),
        ];
        for (label, params) in controllers {
            let clock = Instant::now();
            let built = Nmpc::new(&sys, params).expect("nmpc");
            let nmpc = match label {
                "lqr" => Controller::PoincareLqr(Box::new(built.step_to_step().expect("across impact").clone()), Vec::new()),
                _ => Controller::Nmpc(Box::new(built)),
            };
            let build_ms = clock.elapsed().as_secs_f64() * 1e3;
            if let Controller::Nmpc(n) = &nmpc {
                if let Some(m) = n.step_to_step() {
                    println!("  ({} {label}: step-to-step value converged in {} Riccati iterations)", mode.as_str(), m.riccati_iterations);
                }
            }
            // Two threads, each with its own controller, over interleaved starts.
            let tallies: Vec<Tally> = std::thread::scope(|scope| {
                let handles: Vec<_> = (0..2)
                    .map(|t| {
                        let (sys, inits, mut nmpc) = (&sys, &inits, nmpc.clone());
                        scope.spawn(move || {
                            let mut tally = Tally { window_margin: f64::INFINITY, ss_margin: f64::INFINITY, ..Tally::default() };
                            for s in inits.iter().skip(t).step_by(2) {
                                run(sys, s, steps, &mut nmpc, &mut tally);
                            }
                            tally
                        })
                    })
                    .collect();
                handles.into_iter().map(|h| h.join().unwrap()).collect()
            });
            let mut t = Tally { window_margin: f64::INFINITY, ss_margin: f64::INFINITY, ..Tally::default() };
            for x in tallies {
                t.walks_completed += x.walks_completed;
                t.runs += x.runs;
                t.errors.extend(x.errors);
                t.distance += x.distance;
                t.duration += x.duration;
                t.window_margin = t.window_margin.min(x.window_margin);
                t.ss_margin = t.ss_margin.min(x.ss_margin);
                t.decision_ms.extend(x.decision_ms);
                t.iterations.extend(x.iterations);
                t.fallbacks += x.fallbacks;
            }
            let n = t.errors.len().max(1) as f64;
            let mean = |i: usize| t.errors.iter().map(|e| e[i]).sum::<f64>() / n;
            let mut totals: Vec<f64> = t.errors.iter().map(|e| e[0]).collect();
            println!(
                "{:7} {:9} {:>3}/{:<3} {:>9.5} {:>9.5} {:>9.5} {:>8.4} {:>8.4} {:>9.4} {:>8.2} {:>9.2} {:>7.3} {:>6} {:>8} {:>8.1}",
                mode.as_str(),
                label,
                t.walks_completed,
                t.runs,
                mean(0),
                median(&mut totals),
                mean(1),
                mean(2),
                mean(3),
                t.distance / t.duration,
                t.window_margin,
                t.ss_margin,
                median(&mut t.decision_ms),
                median(&mut t.iterations),
                t.fallbacks,
                build_ms
            );
        }
    }
}
