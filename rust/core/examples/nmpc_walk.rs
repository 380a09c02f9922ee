//! Walks the default gait under the NMPC, the default thrust law and zero thrust, and prints the
//! mean invariance error at the window ends and the NMPC's decision times.
//! `cargo run --release --example nmpc_walk -- [steps] [thrust|full] [horizon|shrinking] [velocity scale]`

use thruster_biped_core::{
    decode_action, ds_interval, single_support, ActionMode, Biped, BipedError, BipedState, DsAction, Nmpc, NmpcDecision, NmpcParams, Phase,
    ThrustLaw, VelocityRecoveryThrust, ZeroThrust,
};

/// A policy's choice for one DS interval: thrust [N] and optional hip torques [N m].
type Choice = Result<(Vec<f64>, thruster_biped_core::HipTorque), BipedError>;

struct Walk {
    steps: u32,
    errors: Vec<[f64; 4]>,
    min_margin: f64,
}

/// Walks with `policy` deciding each DS interval's (thrust, torque).
fn walk(sys: &Biped, start: &BipedState, steps: u32, mut policy: impl FnMut(&BipedState) -> Choice) -> Walk {
    let mut s = start.clone();
    let mut w = Walk { steps: 0, errors: vec![], min_margin: f64::INFINITY };
    for step in 0..steps {
        w.steps = step;
        while let Phase::Window { .. } = s.phase {
            let (thrust, hip_torque) = policy(&s).unwrap();
            let out = ds_interval(sys, &s, &DsAction { thrust: &thrust, hip_torque }, None).unwrap();
            w.min_margin = w.min_margin.min(out.min_friction_margin);
            if out.termination.is_some() {
                return w;
            }
            s = out.state;
        }
        let ie = sys.invariance_error(&s);
        w.errors.push([ie.total, ie.output, ie.output_rate, ie.phase_velocity.abs()]);
        let ss = single_support(sys, &s, None).unwrap();
        if ss.termination.is_some() {
            return w;
        }
        s = ss.state;
    }
    w.steps = steps;
    w
}

fn law_policy<'a>(sys: &'a Biped, law: &'a mut dyn ThrustLaw) -> impl FnMut(&BipedState) -> Choice + 'a {
    move |s| {
        let mut thrust = vec![0.0; sys.model().thrusters.len()];
        law.window_thrust(sys, s, &mut thrust)?;
        Ok((thrust, thruster_biped_core::HipTorque::Builtin))
    }
}

fn report(name: &str, w: &Walk) {
    let n = w.errors.len().max(1) as f64;
    let m: Vec<f64> = (0..4).map(|i| w.errors.iter().map(|e| e[i]).sum::<f64>() / n).collect();
    println!(
        "{name:10}: steps {:3}, window-end invariance error {:.5} (|y| {:.4} rad, |y'| {:.4} rad/s, |dq1'| {:.4} rad/s), min friction margin {:.3} N",
        w.steps, m[0], m[1], m[2], m[3], w.min_margin
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let steps: u32 = args.get(1).map_or(20, |s| s.parse().unwrap());
    let mode = args.get(2).map_or(Ok(ActionMode::Thrust), |s| ActionMode::parse(s)).unwrap();
    let horizon = args.get(3).and_then(|s| s.parse::<usize>().ok());
    let sys = Biped::default();
    let mut start = sys.nominal_start();
    if let Some(scale) = args.get(4).map(|s| s.parse::<f64>().unwrap()) {
        start.qde *= scale;
    }
    let mut nmpc = Nmpc::new(&sys, NmpcParams { mode, horizon, ..NmpcParams::default() }).unwrap();
    let mut decisions: Vec<NmpcDecision> = vec![];
    let w = walk(&sys, &start, steps, |s| {
        let d = nmpc.decide(&sys, s)?;
        let decoded = decode_action(sys.model(), mode, &d.action)?;
        decisions.push(d);
        Ok((decoded.thrust, decoded.hip_torque))
    });
    report(&format!("nmpc {}", mode.as_str()), &w);
    let mut times: Vec<f64> = decisions.iter().map(|d| d.solve_time * 1e3).collect();
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let mut qp: Vec<f64> = decisions.iter().map(|d| d.qp_time * 1e3).collect();
    qp.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let iters: f64 = decisions.iter().map(|d| d.iterations as f64).sum::<f64>() / decisions.len() as f64;
    println!(
        "            QP solve alone: median {:.3} ms, p95 {:.3} ms, mean {iters:.1} iterations",
        qp[qp.len() / 2],
        qp[(qp.len() as f64 * 0.95) as usize]
    );
    let fallbacks = decisions.iter().filter(|d| d.fallback).count();
    let statuses: std::collections::BTreeSet<String> = decisions.iter().map(|d| d.status.clone()).collect();
    println!(
        "            decisions {}, time median {:.3} ms, p95 {:.3} ms; QP {} vars x {} rows at a window start; fallbacks {fallbacks}, statuses {statuses:?}",
        times.len(), times[times.len() / 2], times[(times.len() as f64 * 0.95) as usize], decisions[0].qp_variables, decisions[0].qp_constraints
    );
    let mut default_law = VelocityRecoveryThrust::default();
    report("default", &walk(&sys, &start, steps, law_policy(&sys, &mut default_law)));
    report("zero", &walk(&sys, &start, steps, law_policy(&sys, &mut ZeroThrust)));
}
