//! Designs a gait, walks it under the default thrust law, prints its figures and optionally writes
//! the gait file. This is the routine that produced `rust/core/data/default_gait.json`:
//!
//! ```text
//! cargo run --release --example design_gait -- --out rust/core/data/default_gait.json
//! cargo run --release --example design_gait -- --scan            # speed x lean table
//! cargo run --release --example design_gait -- --alpha 0.18 --lean -0.5 --speed 1.8
//! ```

use thruster_biped_core::studies::design::evaluate_design;
use thruster_biped_core::{BipedModel, ControlParams, GaitDesign, SimSettings};

fn main() {
    let mut design = GaitDesign::default();
    let mut out: Option<String> = None;
    let mut scan = false;
    let mut steps = 100;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().unwrap_or_else(|| panic!("{a} needs a value"));
        match a.as_str() {
            "--alpha" => design.step_half_angle = value().parse().expect("--alpha [rad]"),
            "--lean" => design.torso_lean = value().parse().expect("--lean [rad]"),
            "--clearance" => design.swing_clearance = value().parse().expect("--clearance [rad]"),
            "--degree" => design.degree = value().parse().expect("--degree"),
            "--speed" => design.nominal_stance_velocity = value().parse().expect("--speed [rad/s]"),
            "--steps" => steps = value().parse().expect("--steps"),
            "--out" => out = Some(value()),
            "--scan" => scan = true,
            other => panic!("unknown option {other}; options: --alpha --lean --clearance --degree --speed --steps --out --scan"),
        }
    }
    let model = BipedModel::default();
    let settings = SimSettings::default();
    println!("alpha   lean   speed0 | walked zero | len[m] T[s]  v[m/s] | peakF[N] impulse[Ns] N_max  N_min  ratio  | ss_margin ss_torque");
    let designs: Vec<GaitDesign> = if scan {
        let mut v = vec![];
        for lean in [-0.35, -0.45, -0.55] {
            for speed in [1.6, 1.8, 2.0, 2.2, 2.4] {
                v.push(GaitDesign { torso_lean: lean, nominal_stance_velocity: speed, ..design.clone() });
            }
        }
        v
    } else {
        vec![design.clone()]
    };
    for d in &designs {
        match evaluate_design(&model, d, ControlParams::default(), &settings, if scan { 30 } else { steps }) {
            Ok((gait, r)) => {
                println!(
                    "{:5.3} {:6.3} {:6.3} | {:4}{} {:4} | {:6.4} {:5.3} {:6.3} | {:7.2} {:10.4} {:6.2} {:6.2} {:6.4} | {:8.3} {:8.3}",
                    d.step_half_angle,
                    d.torso_lean,
                    d.nominal_stance_velocity,
                    r.steps_walked,
                    if r.windows_feasible { " " } else { "!" },
                    r.zero_thrust_steps,
                    r.step_length,
                    r.step_period,
                    r.speed,
                    r.peak_thrust,
                    r.thrust_impulse,
                    r.peak_normal_force,
                    r.min_normal_force,
                    r.peak_friction_ratio,
                    r.min_ss_friction_margin,
                    r.peak_ss_torque
                );
                if let Some(path) = &out {
                    let mut gait = gait;
                    gait.name = "default".into();
                    std::fs::write(path, gait.to_json() + "\n").expect("write the gait file");
                    println!("wrote {path}");
                }
            }
            Err(e) => println!("{:5.3} {:6.3} {:6.3} | {e}", d.step_half_angle, d.torso_lean, d.nominal_stance_velocity),
        }
    }
}
