//! The paper's Fig. 9 claim: under each ERG torque-limit preset, the window-end invariance error of
//! `steps` gait steps from the scenario start, with the NMPC (full mode with the default parameters
//! and with [`NmpcParams::torque_limited`]; thrust-only with both) and with the default thrust law.
//! `cargo run --release --example erg_nmpc -- [steps=10] [seed=0]`

use thruster_biped_core::action::decode_action;
use thruster_biped_core::governor::{preset_system, scenario_start, TorqueLimitPreset};
use thruster_biped_core::simulation::{ds_interval, single_support, DsAction};
use thruster_biped_core::{invariance_error, ActionMode, Biped, BipedState, Nmpc, NmpcParams, Phase, ThrustLaw, VelocityRecoveryThrust};

/// A walk: window-end invariance errors (one per step), smallest window friction margin [N] and
/// stance normal force [N], and how it ended.
struct Walk {
    errors: Vec<f64>,
    min_margin: f64,
    min_normal: f64,
    end: String,
}

fn walk(sys: &Biped, start: &BipedState, steps: usize, mut nmpc: Option<Nmpc>) -> Walk {
    let mut law = VelocityRecoveryThrust::default();
    let mut s = start.clone();
    let mut w = Walk { errors: vec![], min_margin: f64::INFINITY, min_normal: f64::INFINITY, end: "walked".into() };
    for _ in 0..steps {
        while let Phase::Window { .. } = s.phase {
            let (thrust, torque) = match nmpc.as_mut() {
                Some(n) => {
                    let d = decode_action(&sys.model, n.params.mode, &n.decide(sys, &s).unwrap().action).unwrap();
                    (d.thrust, d.hip_torque)
                }
                None => {
                    let mut t = vec![0.0; sys.model.thrusters.len()];
                    law.window_thrust(sys, &s, &mut t).unwrap();
                    (t, None)
                }
            };
            let out = ds_interval(sys, &s, &DsAction { thrust: &thrust, hip_torque: torque }, None).unwrap();
            w.min_margin = w.min_margin.min(out.min_friction_margin);
            w.min_normal = w.min_normal.min(out.min_stance_normal);
            if let Some(t) = out.termination {
                w.end = format!("window: {} in step {}", t.as_str(), w.errors.len() + 1);
                return w;
            }
            s = out.state;
        }
        w.errors.push(invariance_error(sys, &s).total);
        let ss = single_support(sys, &s, None).unwrap();
        if let Some(t) = ss.termination {
            w.end = format!("SS: {} in step {} (window-end q1' {:.2} rad/s)", t.as_str(), w.errors.len(), s.qd()[0]);
            return w;
        }
        s = ss.state;
    }
    w
}

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let steps: usize = a.first().map_or(10, |s| s.parse().unwrap());
    let seed: u64 = a.get(1).map_or(0, |s| s.parse().unwrap());
    let (last, mid) = (steps - 1, steps / 2 - 1);
    println!("| preset | u_max [N m] | DS policy | window-end inv. error, steps 1 / {} / {steps} | mean | min margin / normal [N] | outcome |", mid + 1);
    println!("|---|---|---|---|---|---|---|");
    for preset in TorqueLimitPreset::ALL {
        let sys = preset_system(&Biped::default(), preset, true);
        let start = scenario_start(&sys, seed, 0.5);
        let nmpc = |p: NmpcParams| Some(Nmpc::new(&sys, p).unwrap());
        let policies = [
            ("NMPC full, default", nmpc(NmpcParams { mode: ActionMode::Full, ..NmpcParams::default() })),
            ("NMPC full, torque_limited", nmpc(NmpcParams::torque_limited(ActionMode::Full))),
            ("NMPC thrust, default", nmpc(NmpcParams::default())),
            ("NMPC thrust, torque_limited", nmpc(NmpcParams::torque_limited(ActionMode::Thrust))),
            ("default law", None),
        ];
        for (name, policy) in policies {
            let w = walk(&sys, &start, steps, policy);
            let at = |i: usize| w.errors.get(i).map_or("-".to_string(), |v| format!("{v:.4}"));
            let mean = w.errors.iter().sum::<f64>() / w.errors.len().max(1) as f64;
            println!(
                "| {} | {:.2} | {name} | {} / {} / {} | {mean:.4} | {:.2} / {:.2} | {} |",
                preset.name(),
                sys.model.torque_limit,
                at(0),
                at(mid),
                at(last),
                w.min_margin,
                w.min_normal,
                w.end
            );
        }
    }
}
