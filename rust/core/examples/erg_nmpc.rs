//! The paper's Fig. 9 claim: under each ERG torque-limit preset, the window-end invariance error of
//! 10 steps from the same perturbed start, with the NMPC (full mode) and with the default thrust law.
//! `cargo run --release --example erg_nmpc`

use thruster_biped_core::action::decode_action;
use thruster_biped_core::governor::{preset_system, scenario_start, TorqueLimitPreset};
use thruster_biped_core::simulation::{ds_interval, single_support, DsAction};
use thruster_biped_core::{invariance_error, ActionMode, Biped, BipedState, Nmpc, NmpcParams, Phase, ThrustLaw, VelocityRecoveryThrust};

/// Window-end invariance errors (one per step) and whether all steps were walked.
fn walk(sys: &Biped, start: &BipedState, steps: usize, mut nmpc: Option<Nmpc>) -> (Vec<f64>, bool) {
    let mut law = VelocityRecoveryThrust::default();
    let mut s = start.clone();
    let mut errors = vec![];
    for _ in 0..steps {
        while let Phase::Window { .. } = s.phase {
            let (thrust, torque) = match nmpc.as_mut() {
                Some(n) => {
                    let d = decode_action(&sys.model, ActionMode::Full, &n.decide(sys, &s).unwrap().action).unwrap();
                    (d.thrust, d.hip_torque)
                }
                None => {
                    let mut t = vec![0.0; sys.model.thrusters.len()];
                    law.window_thrust(sys, &s, &mut t).unwrap();
                    (t, None)
                }
            };
            let out = ds_interval(sys, &s, &DsAction { thrust: &thrust, hip_torque: torque }, None).unwrap();
            if let Some(t) = out.termination {
                eprintln!("  window ended the walk: {} at step {}", t.as_str(), errors.len());
                return (errors, false);
            }
            s = out.state;
        }
        errors.push(invariance_error(sys, &s).total);
        let ss = single_support(sys, &s, None).unwrap();
        if let Some(t) = ss.termination {
            eprintln!("  single support ended the walk: {} at step {}, window-end q1' {:.3} rad/s", t.as_str(), errors.len(), s.qd()[0]);
            return (errors, false);
        }
        s = ss.state;
    }
    (errors, true)
}

fn main() {
    println!("| preset | u_max [N m] | DS policy | window-end invariance error, steps 1 / 5 / 10 | mean | walked 10 |");
    println!("|---|---|---|---|---|---|");
    for preset in TorqueLimitPreset::ALL {
        let sys = preset_system(&Biped::default(), preset, true);
        let start = scenario_start(&sys, 0, 0.5);
        for (name, nmpc) in [("NMPC (full)", Some(Nmpc::new(&sys, NmpcParams { mode: ActionMode::Full, ..NmpcParams::default() }).unwrap())), ("default law", None)] {
            let (e, ok) = walk(&sys, &start, 10, nmpc);
            let at = |i: usize| e.get(i).map_or("-".to_string(), |v| format!("{v:.4}"));
            let mean = e.iter().sum::<f64>() / e.len().max(1) as f64;
            println!("| {preset:?} | {:.2} | {name} | {} / {} / {} | {mean:.4} | {} |", sys.model.torque_limit, at(0), at(4), at(9), if ok { "yes" } else { "no" });
        }
    }
}
