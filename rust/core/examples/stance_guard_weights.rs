//! The stance guard's zero-dynamics weight (docs/MODEL.md §18):
//! `cargo run --release --example stance_guard_weights`
//!
//! The pair robot (`thrusters="pair"`, `thrust_phases="gait"`, full mode) under the full NMPC with
//! its stance guard, for `weight_zero_dynamics` 1 (the default), 0.01 and 0: episodes of 20 gait
//! steps from 30 seeds (10000–10029, reset noise 0.05), without pushes and with a push of up to
//! 0.06 N s in every single support. Prints the episodes that walk the 20 steps and the mean
//! speed of the completed gait steps [m/s].

use thruster_biped_core::policies::action::ActionMode;
use thruster_biped_core::{
    BipedError, Env, EnvConfig, NmpcOptions, SingleSupportLaw, StanceGuardParams, ThrustPhases, ThrusterPreset, ThrusterSet,
};

fn main() -> Result<(), BipedError> {
    for weight in [1.0, 0.01, 0.0] {
        let guard = SingleSupportLaw::Guard(StanceGuardParams { weight_zero_dynamics: weight, ..StanceGuardParams::default() });
        let options = NmpcOptions { single_support: guard, ..NmpcOptions::default() };
        for push in [0.0, 0.06] {
            let config = EnvConfig {
                thrusters: ThrusterSet::Preset(ThrusterPreset::Pair),
                thrust_phases: ThrustPhases::Gait,
                action_mode: ActionMode::Full,
                max_gait_steps: 20,
                reset_noise_scale: 0.05,
                push_probability: if push > 0.0 { 1.0 } else { 0.0 },
                push_impulse: push,
                ..EnvConfig::default()
            };
            let mut env = Env::new(config, 0)?;
            let mut obs = vec![0.0f32; env.spec().obs_dim()];
            let (mut walked, mut speeds) = (0, Vec::new());
            for seed in 10_000..10_030 {
                env.reset(Some(seed), &mut obs)?;
                loop {
                    let decision = env.nmpc_decision(&options)?;
                    let info = env.step(&decision.action, &mut obs)?;
                    if info.step_completed {
                        speeds.push(info.gait_step_speed);
                    }
                    if info.terminated || info.truncated {
                        walked += usize::from(!info.terminated);
                        break;
                    }
                }
            }
            let speed = speeds.iter().sum::<f64>() / speeds.len().max(1) as f64;
            println!("weight_zero_dynamics {weight:5}, pushes up to {push:.2} N s: {walked:2}/30 walk 20 steps, mean speed {speed:.3} m/s");
        }
    }
    Ok(())
}
