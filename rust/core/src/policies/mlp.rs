//! Learned DS policies evaluated natively: a multilayer perceptron with the observation
//! normalisation it was trained with, as Stable-Baselines3 exports it (`thruster_biped.policies.
//! ExportedPolicy` extracts the weights). Deterministic: the action is the network's mean output,
//! clipped to the action bounds (PPO, A2C) or squashed by `tanh` and rescaled to them (SAC, TD3).
//!
//! This is the deployable form of a trained policy: a few dense layers, no framework, so its
//! decision latency is comparable with the NMPC's, which is native too.

use nalgebra::{DMatrix, DVector};

use crate::error::BipedError;

/// Nonlinearity after a dense layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Activation {
    /// `x`.
    Identity,
    /// `tanh(x)`.
    Tanh,
    /// `max(x, 0)`.
    Relu,
}

impl Activation {
    /// Parses `"identity"`, `"tanh"` or `"relu"`.
    pub fn parse(name: &str) -> Result<Self, BipedError> {
        match name {
            "identity" => Ok(Self::Identity),
            "tanh" => Ok(Self::Tanh),
            "relu" => Ok(Self::Relu),
            other => Err(BipedError::InvalidParameter {
                name: "activation",
                reason: format!("{other:?} is not supported (identity, tanh, relu)"),
            }),
        }
    }

    #[inline(always)]
    fn apply(self, y: &mut [f32]) {
        match self {
            Self::Identity => {}
            Self::Tanh => y.iter_mut().for_each(|v| *v = tanh_f32(*v)),
            Self::Relu => y.iter_mut().for_each(|v| *v = v.max(0.0)),
        }
    }
}

/// `tanh` in single precision as a 13/6 rational function of `x` clamped to about +-7.9 (Eigen's
/// `ptanh_float` coefficients): a few multiply-adds that vectorise, within 4e-7 of `tanh`
/// (tested), the precision the network was trained in; libm's `tanh` was most of a decision.
#[inline(always)]
fn tanh_f32(x: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    const ALPHA: [f32; 7] = [4.893_524_6e-3, 6.372_619_3e-4, 1.485_722_4e-5, 5.122_297e-8, -8.604_672e-11, 2.000_188e-13, -2.760_768_5e-16];
    const BETA: [f32; 4] = [4.893_525e-3, 2.268_434_6e-3, 1.185_347_1e-4, 1.198_258_4e-6];
    let x = x.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    let mut p = ALPHA[6];
    for a in ALPHA[..6].iter().rev() {
        p = p * x2 + a;
    }
    let mut q = BETA[3];
    for b in BETA[..3].iter().rev() {
        q = q * x2 + b;
    }
    x * p / q
}

/// `y = activation(W x + b)`.
#[derive(Clone, Debug, PartialEq)]
pub struct DenseLayer {
    /// `W`, `outputs x inputs`.
    pub weight: DMatrix<f64>,
    /// `b`, `outputs` entries.
    pub bias: DVector<f64>,
    /// Applied entrywise after the affine map.
    pub activation: Activation,
}

/// How the last layer's output becomes the action.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputMap {
    /// Clipped to `[low, high]` (a Gaussian policy's mean: PPO, A2C).
    Clip,
    /// `low + (tanh(x) + 1) (high - low) / 2` (a squashed policy: SAC, TD3).
    TanhScale,
}

/// `clip((obs - mean) / sqrt(var + epsilon), -clip, clip)`, as SB3's `VecNormalize` applies it.
#[derive(Clone, Debug, PartialEq)]
pub struct ObservationNormalizer {
    /// Running mean of each observation entry.
    pub mean: Vec<f64>,
    /// `1 / sqrt(var + epsilon)` of each entry.
    pub inverse_std: Vec<f64>,
    /// Bound of the normalised entries (SB3's `clip_obs`, default 10).
    pub clip: f64,
}

impl ObservationNormalizer {
    /// From the running mean and variance and SB3's `epsilon` and `clip_obs`.
    pub fn new(mean: Vec<f64>, var: Vec<f64>, epsilon: f64, clip: f64) -> Result<Self, BipedError> {
        if mean.len() != var.len() {
            return Err(BipedError::WrongLength { what: "observation variance", expected: mean.len(), got: var.len() });
        }
        let finite = mean.iter().chain(&var).chain([&epsilon, &clip]).all(|v| v.is_finite());
        if !finite || var.iter().any(|&v| v + epsilon <= 0.0) || clip <= 0.0 {
            return Err(BipedError::InvalidParameter {
                name: "observation normalizer",
                reason: "mean and variance must be finite, var + epsilon > 0 and clip > 0".into(),
            });
        }
        let inverse_std = var.iter().map(|v| 1.0 / (v + epsilon).sqrt()).collect();
        Ok(Self { mean, inverse_std, clip })
    }
}

/// A dense layer stored for the forward pass: single precision (the precision SB3 trains in; twice
/// the SIMD width of double) and column-major, so `W x` is a sum of columns, each a contiguous
/// multiply-add over the outputs that the compiler vectorises without horizontal sums.
#[derive(Clone, Debug, PartialEq)]
struct ForwardLayer {
    outputs: usize,
    /// `W` column by column, `outputs * inputs` entries.
    weight: Vec<f32>,
    bias: Vec<f32>,
    activation: Activation,
}

impl ForwardLayer {
    fn of(layer: &DenseLayer) -> Self {
        Self {
            outputs: layer.weight.nrows(),
            weight: layer.weight.as_slice().iter().map(|&v| v as f32).collect(), // nalgebra is column-major
            bias: layer.bias.iter().map(|&v| v as f32).collect(),
            activation: layer.activation,
        }
    }

    fn inputs(&self) -> usize {
        self.weight.len() / self.outputs
    }

    /// `y = activation(W x + b)`, with AVX2 and fused multiply-adds where the CPU has them
    /// (detected once and cached by std), else in the build's baseline instructions (SSE2).
    fn forward(&self, x: &[f32], y: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the two features the function is compiled for were detected on this CPU.
            return unsafe { self.forward_avx2_fma(x, y) };
        }
        self.forward_with::<false>(x, y);
    }

    /// [`Self::forward_with`] compiled for AVX2 + FMA: 8 lanes instead of 4, one fused
    /// instruction per multiply-add (a third of the portable version's time).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn forward_avx2_fma(&self, x: &[f32], y: &mut [f32]) {
        self.forward_with::<true>(x, y);
    }

    /// The forward pass; `FUSED`: `mul_add` (one rounding; only fast where FMA is enabled).
    /// Outputs in blocks of [`OUTPUT_BLOCK`], each block's sums held in registers over all the
    /// inputs (a sum of weight columns per block), then the rest of the outputs one by one.
    #[inline(always)]
    fn forward_with<const FUSED: bool>(&self, x: &[f32], y: &mut [f32]) {
        let n = self.outputs;
        let blocks = n / OUTPUT_BLOCK;
        for block in 0..blocks {
            let start = block * OUTPUT_BLOCK;
            let mut acc = [0.0f32; OUTPUT_BLOCK];
            acc.copy_from_slice(&self.bias[start..start + OUTPUT_BLOCK]);
            for (j, &xj) in x.iter().enumerate() {
                let column = &self.weight[j * n + start..j * n + start + OUTPUT_BLOCK];
                for (a, &w) in acc.iter_mut().zip(column) {
                    *a = if FUSED { w.mul_add(xj, *a) } else { *a + w * xj };
                }
            }
            y[start..start + OUTPUT_BLOCK].copy_from_slice(&acc);
        }
        let tail = blocks * OUTPUT_BLOCK;
        for (i, (yi, &bias)) in y[tail..n].iter_mut().zip(&self.bias[tail..n]).enumerate().map(|(k, p)| (tail + k, p)) {
            let mut a = bias;
            for (j, &xj) in x.iter().enumerate() {
                let w = self.weight[j * n + i];
                a = if FUSED { w.mul_add(xj, a) } else { a + w * xj };
            }
            *yi = a;
        }
        self.activation.apply(y);
    }
}

/// Outputs per register block of the forward pass: 32 single-precision sums, four AVX registers
/// (eight SSE ones), enough independent chains to hide the multiply-add latency.
const OUTPUT_BLOCK: usize = 32;

/// Layer widths up to which [`MlpPolicy::act`] keeps its scratch rows on the stack.
const STACK_WIDTH: usize = 256;

/// A deterministic MLP policy: normalisation, dense layers, output map.
#[derive(Clone, Debug, PartialEq)]
pub struct MlpPolicy {
    normalizer: Option<ObservationNormalizer>,
    layers: Vec<ForwardLayer>,
    /// Widest layer output (scratch size).
    width: usize,
    output: OutputMap,
    low: Vec<f64>,
    high: Vec<f64>,
}

impl MlpPolicy {
    /// Checks that the layers chain (each layer's inputs are the previous one's outputs), that no
    /// layer is empty, that every number is finite in single precision (the forward pass's; a
    /// larger weight would become infinity) and that the bounds `low < high` match the last
    /// layer's outputs.
    pub fn new(
        normalizer: Option<ObservationNormalizer>,
        layers: Vec<DenseLayer>,
        output: OutputMap,
        low: Vec<f64>,
        high: Vec<f64>,
    ) -> Result<Self, BipedError> {
        let bad = |reason: String| BipedError::InvalidParameter { name: "policy network", reason };
        let first = layers.first().ok_or_else(|| bad("at least one layer is needed".into()))?;
        let mut width = first.weight.ncols();
        for (k, layer) in layers.iter().enumerate() {
            if layer.weight.nrows() == 0 || layer.weight.ncols() == 0 {
                return Err(bad(format!("layer {k}: weight {}x{} is empty", layer.weight.nrows(), layer.weight.ncols())));
            }
            if layer.weight.ncols() != width || layer.bias.len() != layer.weight.nrows() {
                return Err(bad(format!(
                    "layer {k}: weight {}x{} and bias {} do not follow {width} inputs",
                    layer.weight.nrows(),
                    layer.weight.ncols(),
                    layer.bias.len()
                )));
            }
            if layer.weight.iter().chain(layer.bias.iter()).any(|&v| !(v as f32).is_finite()) {
                return Err(bad(format!("layer {k} holds NaN, infinity or a magnitude beyond single precision ({:e})", f32::MAX)));
            }
            width = layer.weight.nrows();
        }
        if let Some(n) = &normalizer {
            if n.mean.len() != first.weight.ncols() {
                return Err(BipedError::WrongLength { what: "observation normalizer", expected: first.weight.ncols(), got: n.mean.len() });
            }
        }
        if low.len() != width || high.len() != width {
            return Err(BipedError::WrongLength { what: "action bounds", expected: width, got: low.len().min(high.len()) });
        }
        // Finite in single precision too: the actions are returned as float32.
        let representable = |v: f64| (v as f32).is_finite();
        if low.iter().zip(&high).any(|(&l, &h)| !(representable(l) && representable(h) && l < h)) {
            return Err(bad(format!("action bounds must be finite with low < high and magnitudes <= {:e}", f32::MAX)));
        }
        let widest = layers.iter().map(|l| l.weight.nrows().max(l.weight.ncols())).max().unwrap_or(0);
        Ok(Self { normalizer, layers: layers.iter().map(ForwardLayer::of).collect(), width: widest, output, low, high })
    }

    /// Entries of the observation.
    pub fn obs_dim(&self) -> usize {
        self.layers[0].inputs()
    }

    /// Entries of the action.
    pub fn act_dim(&self) -> usize {
        self.low.len()
    }

    /// Writes the action for `obs` into `out`.
    pub fn act(&self, obs: &[f64], out: &mut [f64]) -> Result<(), BipedError> {
        if obs.len() != self.obs_dim() {
            return Err(BipedError::WrongLength { what: "observation", expected: self.obs_dim(), got: obs.len() });
        }
        if out.len() != self.act_dim() {
            return Err(BipedError::WrongLength { what: "action", expected: self.act_dim(), got: out.len() });
        }
        if obs.iter().any(|v| !v.is_finite()) {
            return Err(BipedError::NonFinite { what: "observation" });
        }
        // Two scratch rows, each layer reading one and writing the other (on the stack for the
        // usual widths: an allocation is a noticeable part of a microsecond).
        let mut stack = [0.0f32; 2 * STACK_WIDTH];
        let mut heap = Vec::new();
        let buffers: &mut [f32] = if self.width <= STACK_WIDTH {
            &mut stack[..2 * self.width]
        } else {
            heap.resize(2 * self.width, 0.0);
            &mut heap
        };
        let (mut x, mut y) = buffers.split_at_mut(self.width);
        for (i, (xi, &v)) in x.iter_mut().zip(obs).enumerate() {
            *xi = match &self.normalizer {
                Some(n) => ((v - n.mean[i]) * n.inverse_std[i]).clamp(-n.clip, n.clip) as f32,
                None => v as f32,
            };
            if !xi.is_finite() {
                return Err(BipedError::NonFinite { what: "observation in single precision (an entry beyond 3.4e38)" });
            }
        }
        let mut len = obs.len();
        for layer in &self.layers {
            layer.forward(&x[..len], &mut y[..layer.outputs]);
            std::mem::swap(&mut x, &mut y);
            len = layer.outputs;
        }
        // Large finite weights can still overflow single precision inside the network.
        if x[..out.len()].iter().any(|v| !v.is_finite()) {
            return Err(BipedError::NonFinite { what: "policy output (the network overflowed single precision)" });
        }
        for (i, o) in out.iter_mut().enumerate() {
            let (low, high) = (self.low[i], self.high[i]);
            *o = match self.output {
                OutputMap::Clip => (x[i] as f64).clamp(low, high),
                OutputMap::TanhScale => low + 0.5 * ((x[i] as f64).tanh() + 1.0) * (high - low),
            };
        }
        Ok(())
    }
}

/// Batches at least this large are evaluated on all cores (rayon's hand-off costs a few
/// microseconds); smaller ones in the calling thread.
pub const PARALLEL_BATCH: usize = 64;

impl MlpPolicy {
    /// The actions of a batch of observations, row by row (`observations`: `n * obs_dim`, `out`:
    /// `n * act_dim`), in parallel from [`PARALLEL_BATCH`] rows on.
    pub fn act_batch(&self, observations: &[f64], out: &mut [f64]) -> Result<(), BipedError> {
        let (dim, act) = (self.obs_dim(), self.act_dim());
        if observations.len() % dim != 0 {
            return Err(BipedError::WrongLength { what: "observation", expected: dim, got: observations.len() % dim });
        }
        let rows = observations.len() / dim;
        if out.len() != rows * act {
            return Err(BipedError::WrongLength { what: "actions", expected: rows * act, got: out.len() });
        }
        if rows >= PARALLEL_BATCH {
            use rayon::prelude::*;
            out.par_chunks_mut(act).zip(observations.par_chunks(dim)).try_for_each(|(o, x)| self.act(x, o))
        } else {
            out.chunks_mut(act).zip(observations.chunks(dim)).try_for_each(|(o, x)| self.act(x, o))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    fn layer(w: &[f64], rows: usize, b: &[f64], activation: Activation) -> DenseLayer {
        DenseLayer { weight: DMatrix::from_row_slice(rows, w.len() / rows, w), bias: DVector::from_column_slice(b), activation }
    }

    /// A two-layer network against its formula written out by hand.
    #[test]
    fn forward_pass_matches_the_formula() {
        let normalizer = ObservationNormalizer::new(vec![1.0, -1.0], vec![4.0, 0.25], 0.0, 10.0).unwrap();
        let hidden = layer(&[0.5, -0.3, 0.2, 0.7, -0.1, 0.4], 3, &[0.1, 0.0, -0.2], Activation::Tanh);
        let last = layer(&[0.3, -0.6, 0.9], 1, &[0.05], Activation::Identity);
        let policy = MlpPolicy::new(Some(normalizer), vec![hidden, last], OutputMap::Clip, vec![-1.0], vec![1.0]).unwrap();
        let obs = [2.0, -0.5];
        let z: [f64; 2] = [(2.0 - 1.0) / 2.0, (-0.5 + 1.0) / 0.5];
        let h = [(0.5 * z[0] - 0.3 * z[1] + 0.1).tanh(), (0.2 * z[0] + 0.7 * z[1]).tanh(), (-0.1 * z[0] + 0.4 * z[1] - 0.2).tanh()];
        let expected = 0.3 * h[0] - 0.6 * h[1] + 0.9 * h[2] + 0.05;
        let mut out = [0.0];
        policy.act(&obs, &mut out).unwrap();
        assert!((out[0] - expected).abs() < 1e-6, "single precision: {} vs {expected}", out[0]);
        // Squashed output, and clipping of a large mean.
        let squashed = MlpPolicy { output: OutputMap::TanhScale, ..policy.clone() };
        squashed.act(&obs, &mut out).unwrap();
        assert!((out[0] - expected.tanh()).abs() < 1e-6);
        let loud =
            MlpPolicy::new(None, vec![layer(&[50.0, 0.0], 1, &[0.0], Activation::Relu)], OutputMap::Clip, vec![-1.0], vec![1.0]).unwrap();
        loud.act(&obs, &mut out).unwrap();
        assert_eq!(out[0], 1.0);
    }

    /// Wide layers run through the register blocks and the remainder (70 = 2 x 32 + 6 outputs),
    /// on the dispatched (AVX2 + FMA where present) and the portable path alike.
    #[test]
    fn blocked_forward_pass_matches_double_precision() {
        let mut rng = crate::seeded_rng(11);
        let mut uniform = || rng.random_range(-1.0..1.0);
        let (n_in, n_hidden, n_out) = (5, 70, 3);
        let w1: Vec<f64> = (0..n_in * n_hidden).map(|_| uniform() * 0.5).collect();
        let b1: Vec<f64> = (0..n_hidden).map(|_| uniform() * 0.1).collect();
        let w2: Vec<f64> = (0..n_hidden * n_out).map(|_| uniform() * 0.3).collect();
        let b2: Vec<f64> = (0..n_out).map(|_| uniform() * 0.1).collect();
        let (l1, l2) = (layer(&w1, n_hidden, &b1, Activation::Tanh), layer(&w2, n_out, &b2, Activation::Identity));
        let obs: Vec<f64> = (0..n_in).map(|_| uniform() * 2.0).collect();
        let x = DVector::from_column_slice(&obs);
        let h = (&l1.weight * &x + &l1.bias).map(f64::tanh);
        let expected = &l2.weight * &h + &l2.bias;
        let policy = MlpPolicy::new(None, vec![l1, l2], OutputMap::Clip, vec![-10.0; n_out], vec![10.0; n_out]).unwrap();
        let mut out = vec![0.0; n_out];
        policy.act(&obs, &mut out).unwrap();
        let x32: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
        let (mut hidden, mut portable) = (vec![0.0f32; n_hidden], vec![0.0f32; n_out]);
        policy.layers[0].forward_with::<false>(&x32, &mut hidden);
        policy.layers[1].forward_with::<false>(&hidden, &mut portable);
        for i in 0..n_out {
            assert!((out[i] - expected[i]).abs() < 1e-5, "output {i}: {} vs {}", out[i], expected[i]);
            assert!((portable[i] as f64 - expected[i]).abs() < 1e-5);
        }
    }

    #[test]
    fn single_precision_tanh_matches_tanh() {
        let mut worst: f64 = 0.0;
        for k in -200_000..=200_000 {
            let x = k as f32 * 1e-4;
            worst = worst.max((tanh_f32(x) as f64 - (x as f64).tanh()).abs());
        }
        assert!(worst < 5e-7, "largest error {worst:e}"); // a few ulp of single precision
        assert_eq!(tanh_f32(0.0), 0.0);
        assert!((tanh_f32(1e3) - 1.0).abs() < 1e-6 && (tanh_f32(-1e3) + 1.0).abs() < 1e-6);
        assert!(((tanh_f32(1e-6) as f64) - 1e-6).abs() < 1e-12);
    }

    #[test]
    fn bad_networks_and_inputs_are_refused() {
        let hidden = layer(&[0.5, -0.3], 1, &[0.1], Activation::Tanh);
        assert!(MlpPolicy::new(None, vec![], OutputMap::Clip, vec![-1.0], vec![1.0]).is_err());
        assert!(MlpPolicy::new(
            None,
            vec![hidden.clone(), layer(&[1.0, 2.0], 1, &[0.0], Activation::Identity)],
            OutputMap::Clip,
            vec![-1.0],
            vec![1.0]
        )
        .is_err());
        assert!(MlpPolicy::new(None, vec![hidden.clone()], OutputMap::Clip, vec![1.0], vec![-1.0]).is_err());
        assert!(ObservationNormalizer::new(vec![0.0], vec![-1.0], 1e-8, 10.0).is_err());
        let policy = MlpPolicy::new(None, vec![hidden], OutputMap::Clip, vec![-1.0], vec![1.0]).unwrap();
        let mut out = [0.0];
        assert!(matches!(policy.act(&[0.0], &mut out), Err(BipedError::WrongLength { .. })));
        assert!(matches!(policy.act(&[f64::NAN, 0.0], &mut out), Err(BipedError::NonFinite { .. })));
        assert!(Activation::parse("gelu").is_err());
    }

    /// Empty layers (a division by zero in `inputs`), weights beyond single precision and
    /// observations or activations that overflow it are errors, never a panic or a NaN action.
    #[test]
    fn degenerate_networks_are_refused_not_nan() {
        let empty = DenseLayer { weight: DMatrix::zeros(0, 2), bias: DVector::zeros(0), activation: Activation::Identity };
        assert!(MlpPolicy::new(None, vec![empty], OutputMap::Clip, vec![], vec![]).is_err());
        let huge = layer(&[1e300, 0.0], 1, &[0.0], Activation::Identity);
        assert!(MlpPolicy::new(None, vec![huge], OutputMap::Clip, vec![-1.0], vec![1.0]).is_err());
        let unit = layer(&[1.0, 0.0], 1, &[0.0], Activation::Identity);
        assert!(MlpPolicy::new(None, vec![unit], OutputMap::Clip, vec![-1.0], vec![1e300]).is_err());
        let policy =
            MlpPolicy::new(None, vec![layer(&[1.0, 0.0], 1, &[0.0], Activation::Identity)], OutputMap::Clip, vec![-1.0], vec![1.0])
                .unwrap();
        let mut out = [0.0];
        assert!(matches!(policy.act(&[1e39, 0.0], &mut out), Err(BipedError::NonFinite { .. })));
        let loud =
            MlpPolicy::new(None, vec![layer(&[3e38, 3e38], 1, &[0.0], Activation::Identity)], OutputMap::TanhScale, vec![-1.0], vec![1.0])
                .unwrap();
        assert!(matches!(loud.act(&[10.0, -10.0], &mut out), Err(BipedError::NonFinite { .. })));
    }
}
