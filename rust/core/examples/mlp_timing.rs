//! Time of one decision of a 16-64-64-1 tanh MLP policy (the default PPO architecture), release
//! build, one thread: `cargo run --release --example mlp_timing`.
use std::hint::black_box;
use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use thruster_biped_core::{Activation, DenseLayer, MlpPolicy, ObservationNormalizer, OutputMap};

const ACT: Activation = Activation::Tanh;
fn main() {
    let layer = |rows: usize, cols: usize, activation| DenseLayer {
        weight: DMatrix::from_fn(rows, cols, |i, j| ((i * 31 + j * 17) % 13) as f64 / 13.0 - 0.5),
        bias: DVector::from_fn(rows, |i, _| (i % 5) as f64 * 0.01),
        activation,
    };
    let normalizer = ObservationNormalizer::new(vec![0.1; 16], vec![2.0; 16], 1e-8, 10.0).unwrap();
    let layers = vec![layer(64, 16, ACT), layer(64, 64, ACT), layer(1, 64, Activation::Identity)];
    let policy = MlpPolicy::new(Some(normalizer), layers, OutputMap::Clip, vec![-1.0], vec![1.0]).unwrap();
    let obs: Vec<f64> = (0..16).map(|i| (i as f64 * 0.37).sin()).collect();
    let mut out = [0.0];
    let mut times = Vec::new();
    for _ in 0..50 {
        let n = 2000;
        let t0 = Instant::now();
        for _ in 0..n {
            policy.act(black_box(&obs), &mut out).unwrap();
        }
        times.push(t0.elapsed().as_secs_f64() / n as f64);
    }
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    println!("MLP 16-64-64-1 (tanh): median {:.3} us per decision, min {:.3} us", times[25] * 1e6, times[0] * 1e6);
}
