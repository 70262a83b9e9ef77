//! The fixed-topology MLP shared by the trainer (batched forward + hand-written backward) and the robot node
//! (allocation-free batch-1 forward), plus Adam.
//!
//! Why hand-written: the network is a plain stack of dense layers with one activation, and the losses reach it
//! only through its output, so the backward pass is three matrix multiplies per layer. Doing that directly on
//! `ndarray` (pure-Rust `matrixmultiply` underneath) with reused buffers was measured (issue #3) to be 2–3×
//! faster than candle or burn on this machine class, and it needs no C library on the robot. Gradients are
//! checked against central finite differences in f64 in the tests below.
//!
//! Layout: weights are `in × out` so a batch `X (n × in)` maps to `X·W + b`; every array is standard
//! (row-major) layout so it can be viewed as a flat slice for the optimiser and the model file.

use ndarray::linalg::general_mat_mul;
use ndarray::{s, Array1, Array2, ArrayView2, Axis};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Hidden-layer nonlinearity.
///
/// `Tanh` is the default: it is what CleanRL's continuous-action PPO (the reference implementation style the
/// paper's PPO baseline follows) uses, its bounded output keeps the un-clipped Gaussian mean in a sane range
/// early in training, and it is smooth, so finite-difference gradient checks are exact to O(h²). `Relu` is
/// offered because it is cheaper and some navigation papers use it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// Hyperbolic tangent, evaluated with [`fast_tanh`].
    #[default]
    Tanh,
    /// Rectified linear unit.
    Relu,
}

impl Activation {
    /// Name as written in model metadata.
    pub fn as_str(&self) -> &'static str {
        match self {
            Activation::Tanh => "tanh",
            Activation::Relu => "relu",
        }
    }

    /// Parse the metadata name.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "tanh" => Some(Activation::Tanh),
            "relu" => Some(Activation::Relu),
            _ => None,
        }
    }

    #[inline]
    fn apply(&self, x: f32) -> f32 {
        match self {
            Activation::Tanh => fast_tanh(x),
            Activation::Relu => x.max(0.0),
        }
    }

    /// Derivative expressed through the activation's *output* `y` (what the forward pass keeps).
    #[inline]
    fn deriv_from_output(&self, y: f32) -> f32 {
        match self {
            Activation::Tanh => 1.0 - y * y,
            Activation::Relu => {
                if y > 0.0 {
                    1.0
                } else {
                    0.0
                }
            }
        }
    }
}

// Numerator / denominator (in y = x²) of the [11/10] convergent of Lambert's continued fraction
// tanh x = x / (1 + x²/(3 + x²/(5 + …))), normalised so the constant terms are 1.
const TANH_N: [f32; 6] = [1.0, 0.142_857_14, 0.004_678_362_6, 4.914_246_4e-5, 1.560_078_2e-7, 7.273_092e-11];
const TANH_D: [f32; 6] = [1.0, 0.476_190_48, 0.030_075_188, 5.503_956e-4, 3.276_164_3e-6, 4.800_240_7e-9];
/// Beyond this |x| the convergent drifts; tanh(8) = 1 − 2.3·10⁻⁷, so clamping costs nothing measurable.
const TANH_CLAMP: f32 = 8.0;

/// Branch-free rational tanh (a truncated Lambert continued fraction), vectorisable by the compiler,
/// several times faster than libm's `tanhf`. Max abs error vs. `f64::tanh` is below 1e-6 over all `f32`
/// (test `fast_tanh_is_accurate`); NaN propagates.
#[inline]
pub fn fast_tanh(x: f32) -> f32 {
    let x = x.clamp(-TANH_CLAMP, TANH_CLAMP);
    let y = x * x;
    let n = TANH_N[0] + y * (TANH_N[1] + y * (TANH_N[2] + y * (TANH_N[3] + y * (TANH_N[4] + y * TANH_N[5]))));
    let d = TANH_D[0] + y * (TANH_D[1] + y * (TANH_D[2] + y * (TANH_D[3] + y * (TANH_D[4] + y * TANH_D[5]))));
    (x * n / d).clamp(-1.0, 1.0)
}

/// One dense layer `y = x·W + b` (`W` is `in × out`). Also used, with identical shapes, for gradients and
/// optimiser moments, so parameters, gradients and Adam state line up tensor by tensor.
#[derive(Debug, Clone, PartialEq)]
pub struct Layer {
    /// Weights, `in × out`.
    pub w: Array2<f32>,
    /// Bias, `out`.
    pub b: Array1<f32>,
}

impl Layer {
    /// A zero layer of the given shape.
    pub fn zeros(inp: usize, out: usize) -> Self {
        Self { w: Array2::zeros((inp, out)), b: Array1::zeros(out) }
    }

    /// Input width.
    pub fn inputs(&self) -> usize {
        self.w.nrows()
    }

    /// Output width.
    pub fn outputs(&self) -> usize {
        self.w.ncols()
    }
}

/// A multilayer perceptron: `sizes[0]` inputs, hidden layers with [`Activation`], a linear output layer.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    /// Layers in order; the last is linear.
    pub layers: Vec<Layer>,
    /// Activation of every hidden layer.
    pub activation: Activation,
}

/// Reusable per-batch buffers for [`Mlp::forward`] / [`Mlp::backward`]. Kept by the caller so the training
/// hot loop does not allocate; they are (re)shaped only when the batch size changes.
#[derive(Debug, Default, Clone)]
pub struct MlpWork {
    /// Output of each layer (post-activation for hidden layers, raw for the last).
    acts: Vec<Array2<f32>>,
    /// Back-propagated deltas, one per layer (∂L/∂pre-activation).
    deltas: Vec<Array2<f32>>,
}

/// Scratch for the batch-1 forward pass: two ping-pong vectors sized to the widest layer.
#[derive(Debug, Clone)]
pub struct Scratch {
    a: Vec<f32>,
    b: Vec<f32>,
}

impl Mlp {
    /// A network with layer widths `sizes` (`[in, h1, …, out]`), Xavier-uniform weights (suited to tanh)
    /// and zero biases; the output layer's weights are scaled by `out_scale` (0.01 for the actor, as in
    /// CleanRL, so the initial policy mean is ≈ 0 and exploration is driven by the log-std).
    pub fn new<R: Rng + ?Sized>(sizes: &[usize], activation: Activation, out_scale: f32, rng: &mut R) -> Self {
        assert!(sizes.len() >= 2, "an MLP needs at least input and output sizes");
        let n = sizes.len() - 1;
        let layers = (0..n)
            .map(|i| {
                let (fi, fo) = (sizes[i], sizes[i + 1]);
                let lim = (6.0 / (fi + fo) as f32).sqrt() * if i == n - 1 { out_scale } else { 1.0 };
                let mut l = Layer::zeros(fi, fo);
                l.w.iter_mut().for_each(|w| *w = rng.random_range(-lim..=lim));
                l
            })
            .collect();
        Self { layers, activation }
    }

    /// Layer widths `[in, h1, …, out]`.
    pub fn sizes(&self) -> Vec<usize> {
        let mut v = vec![self.layers[0].inputs()];
        v.extend(self.layers.iter().map(Layer::outputs));
        v
    }

    /// Input width.
    pub fn inputs(&self) -> usize {
        self.layers[0].inputs()
    }

    /// Output width.
    pub fn outputs(&self) -> usize {
        self.layers.last().map(Layer::outputs).unwrap_or(0)
    }

    /// Number of scalar parameters.
    pub fn num_params(&self) -> usize {
        self.layers.iter().map(|l| l.w.len() + l.b.len()).sum()
    }

    /// Zero-filled gradient holder with this network's shapes.
    pub fn zeros_like(&self) -> Vec<Layer> {
        self.layers.iter().map(|l| Layer::zeros(l.inputs(), l.outputs())).collect()
    }

    /// Scratch for [`Mlp::forward_one`].
    pub fn scratch(&self) -> Scratch {
        let w = self.sizes().into_iter().max().unwrap_or(0);
        Scratch { a: vec![0.0; w], b: vec![0.0; w] }
    }

    /// Batched forward pass over `x` (`n × in`); returns the `n × out` output, which lives in `work`.
    /// Keeps every layer's output in `work` for [`Mlp::backward`].
    pub fn forward<'w>(&self, x: ArrayView2<'_, f32>, work: &'w mut MlpWork) -> ArrayView2<'w, f32> {
        let n = x.nrows();
        assert_eq!(x.ncols(), self.inputs(), "input width mismatch");
        work.ensure(self, n);
        let last = self.layers.len() - 1;
        for (i, layer) in self.layers.iter().enumerate() {
            let (prev, rest) = work.acts.split_at_mut(i);
            let out = &mut rest[0];
            // out = b (broadcast), then out += input · W.
            for mut row in out.rows_mut() {
                row.assign(&layer.b);
            }
            let input = if i == 0 { x.view() } else { prev[i - 1].view() };
            general_mat_mul(1.0, &input, &layer.w, 1.0, out);
            if i != last {
                let act = self.activation;
                out.as_slice_mut().expect("standard layout").iter_mut().for_each(|v| *v = act.apply(*v));
            }
        }
        work.acts[last].view()
    }

    /// Backward pass for the batch last given to [`Mlp::forward`] with the same `x` and `work`.
    /// `d_out` is ∂L/∂output (`n × out`, already containing any 1/n of a mean). Gradients are *added* to
    /// `grads` so several loss sources (PPO minibatch, PSIL batch, FAL batch) accumulate into one step.
    pub fn backward(
        &self,
        x: ArrayView2<'_, f32>,
        d_out: ArrayView2<'_, f32>,
        work: &mut MlpWork,
        grads: &mut [Layer],
    ) {
        let n = x.nrows();
        let last = self.layers.len() - 1;
        assert_eq!(work.acts.len(), self.layers.len(), "backward called before forward");
        assert_eq!(work.acts[0].nrows(), n, "backward batch differs from forward batch");
        assert_eq!(d_out.dim(), (n, self.outputs()), "d_out shape mismatch");
        work.deltas[last].assign(&d_out);
        for i in (0..=last).rev() {
            let layer = &self.layers[i];
            let g = &mut grads[i];
            {
                let delta = &work.deltas[i];
                let input = if i == 0 { x.view() } else { work.acts[i - 1].view() };
                // dW += inputᵀ · δ ; db += Σ_rows δ
                general_mat_mul(1.0, &input.t(), delta, 1.0, &mut g.w);
                g.b += &delta.sum_axis(Axis(0));
            }
            if i > 0 {
                let (lo, hi) = work.deltas.split_at_mut(i);
                let prev_delta = &mut lo[i - 1];
                // δ_{i-1} = (δ_i · W_iᵀ) ⊙ act'(h_{i-1})
                general_mat_mul(1.0, &hi[0], &layer.w.t(), 0.0, prev_delta);
                let act = self.activation;
                let h = work.acts[i - 1].as_slice().expect("standard layout");
                prev_delta
                    .as_slice_mut()
                    .expect("standard layout")
                    .iter_mut()
                    .zip(h)
                    .for_each(|(d, &y)| *d *= act.deriv_from_output(y));
            }
        }
    }

    /// Allocation-free forward pass of one input vector; returns the output slice inside `scratch`.
    /// This is the robot node's inference path.
    pub fn forward_one<'s>(&self, x: &[f32], scratch: &'s mut Scratch) -> &'s [f32] {
        assert_eq!(x.len(), self.inputs(), "input width mismatch");
        let last = self.layers.len() - 1;
        let Scratch { a, b } = scratch;
        a[..x.len()].copy_from_slice(x);
        let (mut cur, mut nxt) = (a, b);
        for (i, layer) in self.layers.iter().enumerate() {
            let (fi, fo) = (layer.inputs(), layer.outputs());
            let out = &mut nxt[..fo];
            out.copy_from_slice(layer.b.as_slice().expect("standard layout"));
            let w = layer.w.as_slice().expect("standard layout");
            accumulate_rows(out, &cur[..fi], w);
            if i != last {
                let act = self.activation;
                out.iter_mut().for_each(|v| *v = act.apply(*v));
            }
            std::mem::swap(&mut cur, &mut nxt);
        }
        &cur[..self.outputs()]
    }

    /// Flat views of every parameter tensor, in layer order (`w` then `b`): the order used by the optimiser,
    /// checkpoints and the model file.
    pub fn tensors(&self) -> Vec<&[f32]> {
        layer_tensors(&self.layers)
    }

    /// Mutable counterpart of [`Mlp::tensors`].
    pub fn tensors_mut(&mut self) -> Vec<&mut [f32]> {
        layer_tensors_mut(&mut self.layers)
    }
}

/// `out += xᵀ·W` for a row-major `W` (`x.len()` rows of `out.len()`): the batch-1 product of
/// [`Mlp::forward_one`]. Four input rows per pass over `out`, so `out` is loaded and stored once per four
/// rows rather than once per row: the one-row loop spent most of its time on those loads and stores, not
/// on arithmetic (`dfps-nav bench infer`, docs/performance.md). Portable code the compiler vectorises
/// (SSE2 here, NEON on the Orin).
fn accumulate_rows(out: &mut [f32], x: &[f32], w: &[f32]) {
    let fo = out.len();
    debug_assert_eq!(w.len(), x.len() * fo, "weights are not x.len() rows of out.len()");
    let mut rows = w.chunks_exact(4 * fo);
    let mut xs = x.chunks_exact(4);
    for (block, x4) in (&mut rows).zip(&mut xs) {
        let (r0, rest) = block.split_at(fo);
        let (r1, rest) = rest.split_at(fo);
        let (r2, r3) = rest.split_at(fo);
        let (x0, x1, x2, x3) = (x4[0], x4[1], x4[2], x4[3]);
        for ((((o, &a), &b), &c), &d) in out.iter_mut().zip(r0).zip(r1).zip(r2).zip(r3) {
            *o += x0 * a + x1 * b + x2 * c + x3 * d;
        }
    }
    for (row, &xk) in rows.remainder().chunks_exact(fo).zip(xs.remainder()) {
        out.iter_mut().zip(row).for_each(|(o, &wv)| *o += xk * wv);
    }
}

/// Flat views of a layer stack's tensors (`w0, b0, w1, b1, …`).
pub fn layer_tensors(layers: &[Layer]) -> Vec<&[f32]> {
    layers
        .iter()
        .flat_map(|l| [l.w.as_slice().expect("standard layout"), l.b.as_slice().expect("standard layout")])
        .collect()
}

/// Mutable flat views of a layer stack's tensors.
pub fn layer_tensors_mut(layers: &mut [Layer]) -> Vec<&mut [f32]> {
    layers
        .iter_mut()
        .flat_map(|l| {
            let Layer { w, b } = l;
            [w.as_slice_mut().expect("standard layout"), b.as_slice_mut().expect("standard layout")]
        })
        .collect()
}

/// Set every gradient tensor to zero (start of an optimiser step).
pub fn zero_grads(grads: &mut [Layer]) {
    for g in grads {
        g.w.fill(0.0);
        g.b.fill(0.0);
    }
}

impl MlpWork {
    fn ensure(&mut self, mlp: &Mlp, n: usize) {
        let ok = self.acts.len() == mlp.layers.len()
            && self.acts.iter().zip(&mlp.layers).all(|(a, l)| a.dim() == (n, l.outputs()));
        if !ok {
            self.acts = mlp.layers.iter().map(|l| Array2::zeros((n, l.outputs()))).collect();
            self.deltas = mlp.layers.iter().map(|l| Array2::zeros((n, l.outputs()))).collect();
        }
    }

    /// Output of the last forward pass restricted to rows `r` (used when a batch is assembled from several
    /// sources and each source reads its own rows).
    pub fn output_rows(&self, r: std::ops::Range<usize>) -> ArrayView2<'_, f32> {
        self.acts.last().expect("forward not run").slice(s![r, ..])
    }
}

/// Euclidean norm over all tensors, summed in f64.
pub fn global_norm(tensors: &[&[f32]]) -> f64 {
    tensors.iter().flat_map(|t| t.iter()).map(|&g| (g as f64) * (g as f64)).sum::<f64>().sqrt()
}

/// Scale all tensors so their global norm is at most `max_norm`; returns the norm before clipping.
pub fn clip_global_norm(tensors: &mut [&mut [f32]], max_norm: f64) -> f64 {
    let norm = tensors.iter().flat_map(|t| t.iter()).map(|&g| (g as f64) * (g as f64)).sum::<f64>().sqrt();
    if norm > max_norm && norm > 0.0 {
        let s = (max_norm / norm) as f32;
        tensors.iter_mut().for_each(|t| t.iter_mut().for_each(|g| *g *= s));
    }
    norm
}

/// Adam (Kingma & Ba 2015) with bias correction, over an ordered list of flat tensors.
///
/// State is one `(m, v)` pair per tensor, created on the first step; the tensor list must keep the same order
/// and shapes on every call (it is built by [`Mlp::tensors_mut`] plus any extra parameters such as log-std).
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    /// Learning rate (may be changed between steps by a schedule).
    pub lr: f32,
    /// First-moment decay.
    pub beta1: f32,
    /// Second-moment decay.
    pub beta2: f32,
    /// Denominator epsilon (CleanRL PPO: 1e-5).
    pub eps: f32,
    /// Steps taken.
    pub t: u64,
    /// First moments, one per tensor.
    pub m: Vec<Vec<f32>>,
    /// Second moments, one per tensor.
    pub v: Vec<Vec<f32>>,
}

impl Adam {
    /// A fresh optimiser.
    pub fn new(lr: f32, beta1: f32, beta2: f32, eps: f32) -> Self {
        Self { lr, beta1, beta2, eps, t: 0, m: Vec::new(), v: Vec::new() }
    }

    /// One update `θ ← θ − lr·m̂/(√v̂ + ε)` of every tensor in `params` with the matching `grads`.
    pub fn step(&mut self, params: &mut [&mut [f32]], grads: &[&[f32]]) {
        assert_eq!(params.len(), grads.len(), "params/grads tensor count mismatch");
        if self.m.is_empty() {
            self.m = grads.iter().map(|g| vec![0.0; g.len()]).collect();
            self.v = grads.iter().map(|g| vec![0.0; g.len()]).collect();
        }
        assert_eq!(self.m.len(), grads.len(), "optimiser state does not match the parameter list");
        self.t += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        let bc1 = 1.0 - (b1 as f64).powi(self.t as i32);
        let bc2 = 1.0 - (b2 as f64).powi(self.t as i32);
        // Fold the bias corrections into the step size and epsilon (the PyTorch formulation).
        let step = (self.lr as f64 / bc1) as f32;
        let sqrt_bc2 = bc2.sqrt() as f32;
        for (((p, g), m), v) in params.iter_mut().zip(grads).zip(&mut self.m).zip(&mut self.v) {
            assert_eq!(p.len(), g.len(), "param/grad length mismatch");
            for (((p, &g), m), v) in p.iter_mut().zip(g.iter()).zip(m.iter_mut()).zip(v.iter_mut()) {
                *m = b1 * *m + (1.0 - b1) * g;
                *v = b2 * *v + (1.0 - b2) * g * g;
                *p -= step * *m / (v.sqrt() / sqrt_bc2 + self.eps);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_xoshiro::Xoshiro256PlusPlus;

    #[test]
    fn fast_tanh_is_accurate() {
        let mut worst = 0.0f64;
        let mut x = -12.0f32;
        while x <= 12.0 {
            let e = (fast_tanh(x) as f64 - (x as f64).tanh()).abs();
            worst = worst.max(e);
            x += 1e-4;
        }
        assert!(worst < 1e-6, "max error {worst}");
        assert_eq!(fast_tanh(0.0), 0.0);
        assert_eq!(fast_tanh(f32::INFINITY), 1.0);
        assert_eq!(fast_tanh(f32::NEG_INFINITY), -1.0);
        assert!(fast_tanh(f32::NAN).is_nan());
    }

    /// Scalar test loss L = Σ_ij c_ij · y_ij over the network output, evaluated in f64 from an f32 forward.
    fn loss(mlp: &Mlp, x: &Array2<f32>, c: &Array2<f32>) -> f64 {
        let mut w = MlpWork::default();
        let y = mlp.forward(x.view(), &mut w);
        y.iter().zip(c.iter()).map(|(&a, &b)| a as f64 * b as f64).sum()
    }

    fn grad_check(act: Activation) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        let mut mlp = Mlp::new(&[5, 7, 6, 3], act, 1.0, &mut rng);
        // Non-zero biases so ReLU kinks are not all at the same place.
        for l in &mut mlp.layers {
            l.b.iter_mut().for_each(|b| *b = rng.random_range(-0.5..0.5));
        }
        let x = Array2::from_shape_fn((4, 5), |_| rng.random_range(-1.0..1.0f32));
        let c = Array2::from_shape_fn((4, 3), |_| rng.random_range(-1.0..1.0f32));
        let mut work = MlpWork::default();
        mlp.forward(x.view(), &mut work);
        let mut grads = mlp.zeros_like();
        mlp.backward(x.view(), c.view(), &mut work, &mut grads);
        let analytic: Vec<f32> = layer_tensors(&grads).concat();
        // Small enough that ReLU kinks (biases spread over ±0.5) are not crossed, large enough for f32.
        let h = 1e-3f32;
        let mut idx = 0;
        for t in 0..mlp.layers.len() * 2 {
            let len = mlp.tensors()[t].len();
            for k in 0..len {
                let orig = mlp.tensors()[t][k];
                mlp.tensors_mut()[t][k] = orig + h;
                let lp = loss(&mlp, &x, &c);
                mlp.tensors_mut()[t][k] = orig - h;
                let lm = loss(&mlp, &x, &c);
                mlp.tensors_mut()[t][k] = orig;
                let fd = (lp - lm) / (2.0 * h as f64);
                let a = analytic[idx] as f64;
                assert!(
                    (fd - a).abs() < 2e-3 * (1.0 + fd.abs()),
                    "{act:?} tensor {t} elem {k}: fd {fd} vs analytic {a}"
                );
                idx += 1;
            }
        }
    }

    #[test]
    fn backward_matches_finite_differences_tanh() {
        grad_check(Activation::Tanh);
    }

    #[test]
    fn backward_matches_finite_differences_relu() {
        grad_check(Activation::Relu);
    }

    #[test]
    fn backward_accumulates() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        let mlp = Mlp::new(&[3, 4, 2], Activation::Tanh, 1.0, &mut rng);
        let x = Array2::from_shape_fn((2, 3), |(i, j)| (i + j) as f32 * 0.3);
        let d = Array2::from_elem((2, 2), 1.0f32);
        let mut w = MlpWork::default();
        let mut g1 = mlp.zeros_like();
        mlp.forward(x.view(), &mut w);
        mlp.backward(x.view(), d.view(), &mut w, &mut g1);
        let mut g2 = g1.clone();
        mlp.backward(x.view(), d.view(), &mut w, &mut g2);
        for (a, b) in layer_tensors(&g1).iter().zip(layer_tensors(&g2).iter()) {
            for (&a, &b) in a.iter().zip(b.iter()) {
                assert!((2.0 * a - b).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn split_batch_gradients_sum_to_full_batch_gradient() {
        // The trainer splits large batches over two threads and adds the halves' gradients.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
        let mlp = Mlp::new(&[6, 8, 3], Activation::Tanh, 1.0, &mut rng);
        let x = Array2::from_shape_fn((10, 6), |_| rng.random_range(-1.0..1.0f32));
        let d = Array2::from_shape_fn((10, 3), |_| rng.random_range(-1.0..1.0f32));
        let mut w = MlpWork::default();
        let mut full = mlp.zeros_like();
        mlp.forward(x.view(), &mut w);
        mlp.backward(x.view(), d.view(), &mut w, &mut full);
        let mut halves = mlp.zeros_like();
        for r in [0..4, 4..10] {
            let (xs, ds) = (x.slice(s![r.clone(), ..]), d.slice(s![r, ..]));
            mlp.forward(xs, &mut w);
            mlp.backward(xs, ds, &mut w, &mut halves);
        }
        for (a, b) in layer_tensors(&full).iter().zip(layer_tensors(&halves).iter()) {
            for (&a, &b) in a.iter().zip(b.iter()) {
                assert!((a - b).abs() < 1e-5, "{a} vs {b}");
            }
        }
    }

    #[test]
    fn forward_one_matches_batched_forward() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        // The paper's actor, and widths that are not multiples of forward_one's four-row blocks.
        for sizes in [&[184, 256, 256, 128, 2][..], &[7, 5, 3], &[3, 6, 1], &[9, 4]] {
            let mlp = Mlp::new(sizes, Activation::Tanh, 1.0, &mut rng);
            let x = Array2::from_shape_fn((3, sizes[0]), |_| rng.random_range(-1.0..1.0f32));
            let mut w = MlpWork::default();
            let y = mlp.forward(x.view(), &mut w).to_owned();
            let mut s = mlp.scratch();
            for i in 0..3 {
                let row = x.row(i).to_vec();
                let one = mlp.forward_one(&row, &mut s);
                assert_eq!(one.len(), y.ncols());
                for (j, &o) in one.iter().enumerate() {
                    assert!((o - y[[i, j]]).abs() < 1e-4, "{sizes:?}: {o} vs {}", y[[i, j]]);
                }
            }
        }
    }

    #[test]
    fn adam_minimises_a_quadratic_and_first_step_is_lr() {
        // Adam's first step has magnitude lr in every coordinate, whatever the gradient scale.
        let mut adam = Adam::new(0.1, 0.9, 0.999, 1e-8);
        let mut p = vec![1.0f32, -2.0];
        let g = [300.0f32, -0.001];
        adam.step(&mut [&mut p[..]], &[&g[..]]);
        assert!((p[0] - 0.9).abs() < 1e-5 && (p[1] + 1.9).abs() < 1e-3, "{p:?}");
        // It converges on f(p) = ½|p − (3, −1)|².
        for _ in 0..2000 {
            let g = [p[0] - 3.0, p[1] + 1.0];
            adam.step(&mut [&mut p[..]], &[&g[..]]);
        }
        assert!((p[0] - 3.0).abs() < 1e-2 && (p[1] + 1.0).abs() < 1e-2, "{p:?}");
    }

    #[test]
    fn clip_global_norm_scales_to_max() {
        let mut a = [3.0f32];
        let mut b = [4.0f32];
        let n = clip_global_norm(&mut [&mut a[..], &mut b[..]], 1.0);
        assert!((n - 5.0).abs() < 1e-12);
        assert!((a[0] - 0.6).abs() < 1e-6 && (b[0] - 0.8).abs() < 1e-6);
        let n2 = clip_global_norm(&mut [&mut a[..], &mut b[..]], 10.0);
        assert!((n2 - 1.0).abs() < 1e-6 && (a[0] - 0.6).abs() < 1e-6);
    }
}
