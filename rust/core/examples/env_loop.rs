//! The env loop in Rust, without Python: `cargo run --release --example env_loop`
//!
//! 1. The single env in thrust mode under the default thrust law.
//! 2. The single env with residual actions under an `MlpPolicy`: here a one-layer network, written
//!    by hand, that corrects the default law's thrust against the observed phase-velocity error
//!    (observation entry 14); a policy exported from Stable-Baselines3 has the same type.
//! 3. The vector env, 8 sub-environments with autoreset, under the default law.

use nalgebra::{DMatrix, DVector};
use thruster_biped_core::env::OBS_NAMES;
use thruster_biped_core::{Activation, BipedError, DenseLayer, Env, EnvConfig, MlpPolicy, OutputMap, ResidualConfig, VecEnv};

/// Runs one episode from `seed`; returns (return, completed gait steps, termination).
fn episode(
    env: &mut Env,
    seed: u64,
    mut policy: impl FnMut(&mut Env, &[f32]) -> Result<Vec<f64>, BipedError>,
) -> Result<(f64, u32, String), BipedError> {
    let mut obs = vec![0.0f32; env.spec().obs_dim()];
    env.reset(Some(seed), &mut obs)?;
    let mut total = 0.0;
    loop {
        let action = policy(env, &obs)?;
        let info = env.step(&action, &mut obs)?;
        total += info.reward;
        if info.terminated || info.truncated {
            let end = info.termination.map_or("truncated".to_string(), |r| r.as_str().to_string());
            return Ok((total, info.gait_steps, end));
        }
    }
}

fn main() -> Result<(), BipedError> {
    // 1. The default law.
    let mut env = Env::new(EnvConfig::default(), 0)?;
    for seed in 0..3 {
        let (ret, steps, end) = episode(&mut env, seed, |env, _| env.default_law_action())?;
        println!("default law, seed {seed}: return {ret:8.3}, {steps} gait steps, {end}");
    }

    // 2. An MlpPolicy on residual actions: a = clip(-k * e_phase), k [1 per rad/s].
    let config = EnvConfig { residual: Some(ResidualConfig::default()), ..EnvConfig::default() };
    let mut env = Env::new(config, 0)?;
    let dim = env.spec().obs_dim();
    let phase_error = OBS_NAMES.iter().position(|n| *n == "phase_velocity_error").expect("an observation entry");
    let mut weight = DMatrix::zeros(1, dim);
    weight[(0, phase_error)] = -2.0;
    let layer = DenseLayer { weight, bias: DVector::zeros(1), activation: Activation::Identity };
    let mlp = MlpPolicy::new(None, vec![layer], OutputMap::Clip, vec![-1.0], vec![1.0])?;
    for seed in 0..3 {
        let (ret, steps, end) = episode(&mut env, seed, |_, obs| {
            let x: Vec<f64> = obs.iter().map(|&v| f64::from(v)).collect();
            let mut a = vec![0.0; 1];
            mlp.act(&x, &mut a)?;
            Ok(a)
        })?;
        println!("MlpPolicy (residual), seed {seed}: return {ret:8.3}, {steps} gait steps, {end}");
    }

    // 3. The vector env: 8 sub-environments, autoreset, 400 steps.
    let mut envs = VecEnv::new(EnvConfig { max_gait_steps: 5, ..EnvConfig::default() }, 8, 100)?;
    let mut obs = vec![0.0f32; envs.num_envs() * envs.spec().obs_dim()];
    envs.reset(&[None; 8], &mut obs)?;
    let (mut episodes, mut reward) = (0usize, 0.0);
    for _ in 0..400 {
        let actions = envs.default_law_actions()?;
        for step in envs.step(&actions, &mut obs)? {
            reward += step.info.reward;
            episodes += usize::from(step.info.terminated || step.info.truncated);
        }
    }
    println!("vector env: 8 x 400 steps, {episodes} episodes ended, mean reward per step {:.4}", reward / 3200.0);
    Ok(())
}
