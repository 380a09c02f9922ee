//! The paper's Fig. 9 comparison: generous, moderate and conservative hip-torque limits, each run
//! 10 gait steps from the same seeded perturbed start under the default DS thrust law
//! (`VelocityRecoveryThrust`), with the explicit reference governor on and, for comparison, with
//! plain saturation.
//!
//! `cargo run --release --example erg_scenarios -- [seed] [scale] [both|ss]` (defaults: seed 0,
//! scale 0.5 rad/s, `both`). `both`: the presets limit the window too
//! (`studies::fig9::preset_system_both_phases`, the table of docs/MODEL.md §13); `ss`: single support
//! only (`studies::fig9::preset_system`, the window keeps the 5 N m actuator limit).

use thruster_biped_core::studies::fig9::{preset_system, preset_system_both_phases, run_scenario, scenario_start};
use thruster_biped_core::{simulate, Biped, PhaseTag, TorqueLimitPreset, VelocityRecoveryThrust};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args.get(1).map_or(0, |s| s.parse().expect("seed"));
    let scale: f64 = args.get(2).map_or(0.5, |s| s.parse().expect("scale [rad/s]"));
    let both = match args.get(3).map(String::as_str) {
        None | Some("both") => true,
        Some("ss") => false,
        Some(other) => panic!("third argument must be `both` or `ss`, got {other:?}"),
    };
    let steps = 10;
    let base = Biped::default();
    println!(
        "10 steps from scenario_start(seed {seed}, scale {scale} rad/s), default thrust law, presets limit {}",
        if both { "both phases" } else { "single support only (window: 5 N m)" }
    );
    println!("| preset | u_max [N m] | controller | peak SS |u| cmd [N m] | peak SS |u| applied [N m] | peak DS |u| [N m] | peak |y| [rad] | max |w - dh_d/dt| [rad/s] | V <= Gamma | survived | steps |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for preset in TorqueLimitPreset::ALL {
        for governed in [true, false] {
            let sys = if both { preset_system_both_phases(&base, preset, governed) } else { preset_system(&base, preset, governed) };
            let start = scenario_start(&sys, seed, scale).expect("the scenario start is regular");
            let f = run_scenario(&sys, &start, steps, &mut VelocityRecoveryThrust::default()).expect("simulation");
            let rec = simulate(&sys, &start, steps, &mut VelocityRecoveryThrust::default(), true).expect("simulation");
            let window_peak = rec
                .trajectory
                .as_ref()
                .map_or(0.0, |t| t.samples.iter().filter(|s| s.phase == PhaseTag::Window).fold(0.0_f64, |m, s| m.max(s.torque.amax())));
            let (gap, feasible) = if governed {
                (format!("{:.3}", f.max_reference_gap), format!("{:.0} %", 100.0 * f.feasible_fraction))
            } else {
                ("-".into(), "-".into())
            };
            println!(
                "| {} | {:.2} | {} | {:.3} | {:.3} | {:.3} | {:.4} | {} | {} | {} | {} |",
                preset.name(),
                preset.torque_limit(),
                if governed { "ERG" } else { "plain saturation" },
                f.peak_commanded_torque,
                f.peak_torque,
                window_peak,
                f.peak_output_error,
                gap,
                feasible,
                if f.survived(steps) { "yes" } else { "no" },
                f.completed_steps,
            );
        }
    }
}
