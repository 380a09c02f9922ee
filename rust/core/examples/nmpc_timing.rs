//! Decision-time profile of the NMPC (one thread, so that the numbers are not shared with a second
//! rollout): from the nominal start and `starts` seeded perturbed starts, `steps` gait steps in the
//! given mode; prints median / p95 of the decision time, of the QP alone and of the rest
//! (linearisation and assembly), the QP size and the interior-point iterations.
//!
//! `cargo run --release --example nmpc_timing -- [full|thrust] [starts=5] [steps=30]`

use thruster_biped_core::{
    decode_action, ds_interval, perturbed_start, seeded_rng, single_support, ActionMode, Biped, DsAction, Nmpc, NmpcDecision, NmpcParams,
    Phase,
};

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let mode = match a.first().map(String::as_str) {
        Some("thrust") => ActionMode::Thrust,
        _ => ActionMode::Full,
    };
    let starts: u64 = a.get(1).map_or(5, |s| s.parse().unwrap());
    let steps: u32 = a.get(2).map_or(30, |s| s.parse().unwrap());
    let sys = Biped::default();
    let mut inits = vec![sys.nominal_start()];
    for seed in 0..starts {
        inits.push(perturbed_start(&sys, &mut seeded_rng(1000 + seed), 0.05).unwrap());
    }
    let mut nmpc = Nmpc::new(&sys, NmpcParams { mode, ..NmpcParams::default() }).unwrap();
    let mut decisions: Vec<NmpcDecision> = vec![];
    for start in &inits {
        nmpc.reset();
        let mut s = start.clone();
        'walk: for _ in 0..steps {
            while let Phase::Window { .. } = s.phase {
                let d = nmpc.decide(&sys, &s).unwrap();
                let dec = decode_action(sys.model(), mode, &d.action).unwrap();
                decisions.push(d);
                let out = ds_interval(&sys, &s, &DsAction { thrust: &dec.thrust, hip_torque: dec.hip_torque }, None).unwrap();
                if out.termination.is_some() {
                    break 'walk;
                }
                s = out.state;
            }
            let ss = single_support(&sys, &s, None).unwrap();
            if ss.termination.is_some() {
                break;
            }
            s = ss.state;
        }
    }
    let ms = |f: &dyn Fn(&NmpcDecision) -> f64| -> (f64, f64) {
        let mut v: Vec<f64> = decisions.iter().map(f).collect();
        (pct(&mut v, 0.5), pct(&mut v, 0.95))
    };
    let (dm, dp) = ms(&|d| d.solve_time * 1e3);
    let (qm, qp) = ms(&|d| d.qp_time * 1e3);
    let (rm, rp) = ms(&|d| (d.solve_time - d.qp_time) * 1e3);
    let (im, ip) = ms(&|d| d.iterations as f64);
    let first: Vec<&NmpcDecision> = decisions.iter().filter(|d| d.qp_variables == decisions[0].qp_variables).collect();
    let rows = first.iter().map(|d| d.qp_constraints as f64).sum::<f64>() / first.len() as f64;
    println!("{mode:?}: {} decisions, fallbacks {}", decisions.len(), decisions.iter().filter(|d| d.fallback).count());
    println!("decision ms  median {dm:.3}  p95 {dp:.3}");
    println!("QP ms        median {qm:.3}  p95 {qp:.3}");
    println!("rest ms      median {rm:.3}  p95 {rp:.3}");
    println!("iterations   median {im:.0}  p95 {ip:.0}");
    println!("QP at a window start: {} variables, {rows:.1} rows (mean)", decisions[0].qp_variables);
}
