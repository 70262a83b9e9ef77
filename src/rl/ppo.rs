//! PPO (paper Eq. 2, 9, 10): the loss terms, each returning its value and its gradient w.r.t. the Gaussian
//! head ([`HeadGrad`]) or the critic output, and the update that sums named, weighted terms into one
//! backward pass per network followed by one Adam step.

use ndarray::{s, Array1, Array2, ArrayView1, ArrayView2};
use rand::seq::SliceRandom;

use msg_bridge::{ActionSquash, ObservationContract, Symmetry};

use super::config::TrainConfig;
use super::experience::{ExperienceBatch, ExperienceModule, TrainRng};
use super::gae::normalize_advantages;
use super::gaussian::{self, HeadGrad};
use super::normalizer::RunningNorm;
use super::rollout::RolloutBuffer;
use crate::nn::{self, Adam, Layer, Mlp, MlpWork};

/// Diagnostics of the clipped surrogate on one minibatch.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ClipStats {
    /// Fraction of samples whose ratio was outside `[1−ε, 1+ε]`.
    pub clip_frac: f64,
    /// `E[(r − 1) − ln r]`, the low-variance KL(old‖new) estimator.
    pub approx_kl: f64,
}

/// Clipped surrogate, as a loss: `−(1/n) Σ min(r·A, clip(r, 1±ε)·A)` with `r = exp(lp − lp_old)`
/// and `lp` the log-prob of the stored (unclipped) action under the current mean and log-std.
/// The gradient flows only through samples where the unclipped branch is the minimum.
pub fn ppo_clip_term(
    mean: ArrayView2<'_, f32>,
    log_std: [f32; 2],
    actions: ArrayView2<'_, f32>,
    old_logp: &[f32],
    adv: &[f32],
    eps: f64,
) -> (f64, HeadGrad, ClipStats) {
    let n = mean.nrows();
    let mut g = HeadGrad::zeros(n);
    let mut loss = 0.0f64;
    let mut clipped = 0usize;
    let mut kl = 0.0f64;
    let inv_n = 1.0 / n.max(1) as f64;
    for i in 0..n {
        let m = [mean[[i, 0]], mean[[i, 1]]];
        let a = [actions[[i, 0]], actions[[i, 1]]];
        let lp = gaussian::log_prob(&m, &log_std, &a);
        let log_ratio = lp - old_logp[i] as f64;
        let r = log_ratio.exp();
        let av = adv[i] as f64;
        let unclipped = r * av;
        let rc = r.clamp(1.0 - eps, 1.0 + eps);
        let clipped_obj = rc * av;
        if (r - 1.0).abs() > eps {
            clipped += 1;
        }
        kl += (r - 1.0) - log_ratio;
        loss -= unclipped.min(clipped_obj);
        let mut dm = [0.0f32; 2];
        if unclipped <= clipped_obj {
            // d(−r·A)/dθ = −A·r·∂lp/∂θ
            gaussian::log_prob_grad(&m, &log_std, &a, -av * r * inv_n, &mut dm, &mut g.d_log_std);
        }
        g.d_mean[[i, 0]] = dm[0];
        g.d_mean[[i, 1]] = dm[1];
    }
    (loss * inv_n, g, ClipStats { clip_frac: clipped as f64 * inv_n, approx_kl: kl * inv_n })
}

/// Entropy term as a loss, `−H(π)` averaged over the minibatch (so a positive coefficient is a bonus), of the
/// executed action's distribution. For the clipped Gaussian (`ActionSquash::Clip`) that is the Gaussian's
/// entropy, as in CleanRL: the state-independent log-std makes it independent of the mean,
/// `∂/∂logσ_j = −1`. For `tanh` it is the squashed distribution's ([`gaussian::squashed_entropy_1d`]), which
/// depends on each sample's mean.
pub fn entropy_term(mean: ArrayView2<'_, f32>, log_std: [f32; 2], squash: ActionSquash, a_max: f32) -> (f64, HeadGrad) {
    let n = mean.nrows();
    let mut g = HeadGrad::zeros(n);
    match squash {
        ActionSquash::Clip => {
            g.d_log_std = [-1.0, -1.0];
            (-gaussian::entropy(&log_std), g)
        }
        ActionSquash::Tanh => {
            let inv_n = 1.0 / n.max(1) as f64;
            let mut h = 0.0;
            for i in 0..n {
                for j in 0..2 {
                    let (hj, dm, dls) =
                        gaussian::squashed_entropy_1d(mean[[i, j]] as f64, log_std[j] as f64, a_max as f64);
                    h += hj * inv_n;
                    g.d_mean[[i, j]] = (-dm * inv_n) as f32;
                    g.d_log_std[j] -= dls * inv_n;
                }
            }
            (-h, g)
        }
    }
}

/// Critic loss (Eq. 10), `½·(1/n) Σ (V − R)²`, and its gradient `(V − R)/n` per sample.
pub fn value_term(values: ArrayView1<'_, f32>, returns: &[f32]) -> (f64, Array1<f32>) {
    let n = values.len();
    let inv_n = 1.0 / n.max(1) as f64;
    let mut d = Array1::zeros(n);
    let mut loss = 0.0;
    for i in 0..n {
        let e = values[i] as f64 - returns[i] as f64;
        loss += 0.5 * e * e;
        d[i] = (e * inv_n) as f32;
    }
    (loss * inv_n, d)
}

/// Actor, critic, log-std and their optimiser: everything an update changes.
#[derive(Debug, Clone, PartialEq)]
pub struct Agent {
    /// Policy mean network.
    pub actor: Mlp,
    /// Value network.
    pub critic: Mlp,
    /// State-independent log standard deviation.
    pub log_std: [f32; 2],
    /// One Adam over actor tensors, log-std, critic tensors (in that order).
    pub adam: Adam,
}

impl Agent {
    /// Fresh networks for `obs_dim` inputs from the config's sizes.
    pub fn new(cfg: &TrainConfig, obs_dim: usize, rng: &mut TrainRng) -> Self {
        let mut a = vec![obs_dim];
        a.extend(&cfg.hidden);
        let mut c = a.clone();
        a.push(2);
        c.push(1);
        Self {
            actor: Mlp::new(&a, cfg.activation, 0.01, rng),
            critic: Mlp::new(&c, cfg.activation, 1.0, rng),
            log_std: [cfg.init_log_std; 2],
            adam: Adam::new(cfg.lr, 0.9, 0.999, cfg.adam_eps),
        }
    }
}

/// Named loss values of one update, averaged over its minibatches (for `metrics.csv`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct UpdateStats {
    /// `(name, unweighted value)`: `policy`, `entropy` (as H, not −H), `value`, then one per module.
    pub terms: Vec<(String, f64)>,
    /// Mean clip fraction.
    pub clip_frac: f64,
    /// Mean approximate KL.
    pub approx_kl: f64,
    /// Mean gradient norm before clipping.
    pub grad_norm: f64,
    /// Mean critic gradient norm before clipping.
    pub critic_grad_norm: f64,
    /// Minibatch steps taken.
    pub steps: usize,
}

impl UpdateStats {
    fn add(&mut self, name: &str, v: f64) {
        match self.terms.iter_mut().find(|(n, _)| n == name) {
            Some((_, x)) => *x += v,
            None => self.terms.push((name.to_string(), v)),
        }
    }

    /// Value of a term by name.
    pub fn term(&self, name: &str) -> Option<f64> {
        self.terms.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }
}

/// Buffers reused across updates so the hot loop does not allocate per minibatch.
#[derive(Debug, Default)]
pub struct UpdateWork {
    actor_work: MlpWork,
    critic_work: MlpWork,
    actor_grads: Vec<Layer>,
    critic_grads: Vec<Layer>,
    mb_obs: Array2<f32>,
    mb_act: Array2<f32>,
    mb_logp: Vec<f32>,
    mb_adv: Vec<f32>,
    mb_ret: Vec<f32>,
    perm: Vec<usize>,
    ext_obs: Array2<f32>,
    /// Second actor work/gradient set: large module batches are split over two threads.
    ext_work: MlpWork,
    ext_grads: Vec<Layer>,
    /// One module's own actor gradient, kept apart to measure its norm before it joins `actor_grads`.
    mod_grads: Vec<Layer>,
}

/// Rows of a minibatch whose entropy is computed when it is only logged (`ent_coef = 0`).
const ENTROPY_LOG_ROWS: usize = 256;

/// Module batches at least this large are split in two halves run on two threads (forward and backward);
/// below it the thread hand-off costs more than it saves.
const SPLIT_MIN_ROWS: usize = 2048;

/// The square's symmetry as data augmentation for the imitation terms (`symmetry_augment`): each sample of a
/// PSIL/FAL/SIL batch is replaced by its image under one of the 8 symmetries, drawn uniformly
/// (`msg_bridge::Symmetry`): the observation transformed, the stored action `u` with it. In the symmetric Table I
/// world the image is an equally valid experience (the squash is odd per axis, so the executed action
/// transforms the same way, and the value and return are unchanged). PPO's own samples stay as collected:
/// its ratio needs `π_old(g·a | g·o)`, which equals the stored `π_old(a | o)` only for an equivariant policy.
fn augment_by_symmetry(batch: &mut ExperienceBatch, contract: &ObservationContract, rng: &mut TrainRng) {
    use rand::Rng;
    let mut row = vec![0.0f32; batch.obs.ncols()];
    for i in 0..batch.len() {
        let g = Symmetry::ALL[rng.random_range(0..Symmetry::ALL.len())];
        if g == Symmetry::IDENTITY {
            continue;
        }
        let mut o = batch.obs.row_mut(i);
        let src = o.as_slice().expect("standard layout");
        contract.transform_observation(g, src, &mut row);
        o.as_slice_mut().expect("standard layout").copy_from_slice(&row);
        let a = g.apply([batch.actions[[i, 0]], batch.actions[[i, 1]]]);
        batch.actions[[i, 0]] = a[0];
        batch.actions[[i, 1]] = a[1];
    }
}

/// `dst += src`, layer by layer (gradients of one network from two batches or two terms).
fn add_grads(dst: &mut [Layer], src: &[Layer]) {
    for (g, e) in dst.iter_mut().zip(src) {
        g.w += &e.w;
        g.b += &e.b;
    }
}

/// Accumulates the weighted head gradient of all terms on one batch.
fn add_head(dst_mean: &mut Array2<f32>, dst_ls: &mut [f64; 2], g: &HeadGrad, w: f64) {
    let wf = w as f32;
    dst_mean.zip_mut_with(&g.d_mean, |d, &s| *d += wf * s);
    dst_ls[0] += w * g.d_log_std[0];
    dst_ls[1] += w * g.d_log_std[1];
}

/// One PPO update: `epochs` passes over shuffled minibatches of `roll`, each minibatch step summing
/// `policy` (clip), `ent_coef·entropy`, `vf_coef·value` and `weight·module` terms into one backward pass per
/// network, clipping the global gradient norm, and taking one Adam step.
pub fn update(
    agent: &mut Agent,
    cfg: &TrainConfig,
    roll: &RolloutBuffer,
    modules: &mut [Box<dyn ExperienceModule>],
    norm: &RunningNorm,
    rng: &mut TrainRng,
    w: &mut UpdateWork,
) -> UpdateStats {
    let n = roll.len();
    let d = roll.obs.ncols();
    let mb = cfg.minibatch_size.min(n).max(1);
    let mut st = UpdateStats::default();
    if w.actor_grads.is_empty() {
        w.actor_grads = agent.actor.zeros_like();
        w.critic_grads = agent.critic.zeros_like();
    }
    w.perm.clear();
    w.perm.extend(0..n);
    for _ in 0..cfg.epochs {
        w.perm.shuffle(rng);
        let mut start = 0;
        while start < n {
            let end = (start + mb).min(n);
            let m = end - start;
            // Drop a ragged tail smaller than half a minibatch: its gradient would be too noisy to step on.
            if m < mb && m * 2 < mb && start > 0 {
                break;
            }
            if w.mb_obs.dim() != (m, d) {
                w.mb_obs = Array2::zeros((m, d));
                w.mb_act = Array2::zeros((m, 2));
            }
            w.mb_logp.clear();
            w.mb_adv.clear();
            w.mb_ret.clear();
            for (k, &i) in w.perm[start..end].iter().enumerate() {
                w.mb_obs.row_mut(k).assign(&roll.obs.row(i));
                w.mb_act.row_mut(k).assign(&roll.actions.row(i));
                w.mb_logp.push(roll.logp[i]);
                w.mb_adv.push(roll.adv[i]);
                w.mb_ret.push(roll.returns[i]);
            }
            if cfg.norm_adv {
                normalize_advantages(&mut w.mb_adv);
            }
            minibatch_step(agent, cfg, modules, norm, rng, w, &mut st);
            start = end;
        }
    }
    let k = st.steps.max(1) as f64;
    st.terms.iter_mut().for_each(|(_, v)| *v /= k);
    st.clip_frac /= k;
    st.approx_kl /= k;
    st.grad_norm /= k;
    st.critic_grad_norm /= k;
    st
}

fn minibatch_step(
    agent: &mut Agent,
    cfg: &TrainConfig,
    modules: &mut [Box<dyn ExperienceModule>],
    norm: &RunningNorm,
    rng: &mut TrainRng,
    w: &mut UpdateWork,
    st: &mut UpdateStats,
) {
    nn::zero_grads(&mut w.actor_grads);
    nn::zero_grads(&mut w.critic_grads);
    let m = w.mb_obs.nrows();
    let mut d_ls = [0.0f64; 2];

    // --- PPO terms on the rollout minibatch. Actor and critic are independent here, so they run on two
    // threads (rayon::join): on the 2-core target this is a cleaner split than threading each matmul.
    let UpdateWork {
        actor_work, critic_work, actor_grads, critic_grads, mb_obs, mb_act, mb_logp, mb_adv, mb_ret, ..
    } = &mut *w;
    let (actor, critic) = (&agent.actor, &agent.critic);
    let log_std = agent.log_std;
    let ((l_clip, l_ent, cs), l_v) = rayon::join(
        || {
            let mean = actor.forward(mb_obs.view(), actor_work);
            let (l_clip, g_clip, cs) =
                ppo_clip_term(mean, log_std, mb_act.view(), mb_logp, mb_adv, cfg.clip_eps as f64);
            let c = &cfg.sim.contract;
            let mut d_mean = Array2::<f32>::zeros((m, 2));
            add_head(&mut d_mean, &mut d_ls, &g_clip, 1.0);
            let l_ent = if cfg.ent_coef != 0.0 {
                let (l_ent, g_ent) = entropy_term(mean, log_std, c.action_squash, c.a_max);
                add_head(&mut d_mean, &mut d_ls, &g_ent, cfg.ent_coef);
                l_ent
            } else {
                // Only logged: the squashed entropy's quadrature over a fixed slice of the (shuffled) minibatch
                // estimates the mean as well, for a fraction of the cost.
                let k = m.min(ENTROPY_LOG_ROWS);
                entropy_term(mean.slice(s![..k, ..]), log_std, c.action_squash, c.a_max).0
            };
            actor.backward(mb_obs.view(), d_mean.view(), actor_work, actor_grads);
            (l_clip, l_ent, cs)
        },
        || {
            // Critic (Eq. 10).
            let v = critic.forward(mb_obs.view(), critic_work);
            let (l_v, dv) = value_term(v.column(0), mb_ret);
            let dv2 = (dv * cfg.vf_coef as f32).insert_axis(ndarray::Axis(1));
            critic.backward(mb_obs.view(), dv2.view(), critic_work, critic_grads);
            l_v
        },
    );
    st.add("policy", l_clip);
    st.add("entropy", -l_ent);
    // Per-term actor gradient norms (network weights, as each term enters Eq. 9 with its coefficient):
    // PPO's clip and entropy here, each module's below. They say which term steers the actor.
    st.add("grad_norm_ppo", nn::global_norm(&nn::layer_tensors(&w.actor_grads)));
    st.add("value", l_v);
    st.clip_frac += cs.clip_frac;
    st.approx_kl += cs.approx_kl;

    // --- Experience modules (PSIL, FAL, SIL): their own batches, same gradient accumulators.
    for module in modules.iter_mut() {
        let weight = module.weight();
        if weight == 0.0 {
            continue;
        }
        let n_req = module.batch_size().unwrap_or(cfg.minibatch_size);
        let Some(mut batch) = module.sample(n_req, rng) else {
            continue;
        };
        if cfg.symmetry_augment {
            augment_by_symmetry(&mut batch, &cfg.sim.contract, rng);
        }
        if batch.is_empty() {
            continue;
        }
        let bn = batch.len();
        if w.ext_obs.dim() != batch.obs.dim() {
            w.ext_obs = Array2::zeros(batch.obs.dim());
        }
        norm.normalize(
            batch.obs.as_slice().expect("standard layout"),
            w.ext_obs.as_slice_mut().expect("standard layout"),
        );
        let split = if bn >= SPLIT_MIN_ROWS { bn / 2 } else { bn };
        let actor = &agent.actor;
        let mean = {
            let UpdateWork { actor_work, ext_work, ext_obs, .. } = &mut *w;
            let (x0, x1) = (ext_obs.slice(s![..split, ..]), ext_obs.slice(s![split.., ..]));
            if split < bn {
                let (m0, m1) =
                    rayon::join(|| actor.forward(x0, actor_work).to_owned(), || actor.forward(x1, ext_work).to_owned());
                ndarray::concatenate(ndarray::Axis(0), &[m0.view(), m1.view()]).expect("same width")
            } else {
                actor.forward(x0, actor_work).to_owned()
            }
        };
        let values = if module.needs_values() {
            Some(agent.critic.forward(w.ext_obs.view(), &mut w.critic_work).column(0).to_owned())
        } else {
            None
        };
        let ml = module.loss(&batch, mean.view(), agent.log_std, values.as_ref().map(|v| v.view()));
        let mut dm = Array2::<f32>::zeros((bn, 2));
        add_head(&mut dm, &mut d_ls, &ml.head, weight);
        {
            let UpdateWork { actor_work, ext_work, ext_obs, actor_grads, ext_grads, mod_grads, .. } = &mut *w;
            let (x0, x1) = (ext_obs.slice(s![..split, ..]), ext_obs.slice(s![split.., ..]));
            let (d0, d1) = (dm.slice(s![..split, ..]), dm.slice(s![split.., ..]));
            if mod_grads.is_empty() {
                *mod_grads = actor.zeros_like();
            }
            if split < bn {
                if ext_grads.is_empty() {
                    *ext_grads = actor.zeros_like();
                }
                rayon::join(
                    || actor.backward(x0, d0, actor_work, mod_grads),
                    || actor.backward(x1, d1, ext_work, ext_grads),
                );
                add_grads(mod_grads, ext_grads);
                nn::zero_grads(ext_grads);
            } else {
                actor.backward(x0, d0, actor_work, mod_grads);
            }
            st.add(&format!("grad_norm_{}", module.name()), nn::global_norm(&nn::layer_tensors(mod_grads)));
            add_grads(actor_grads, mod_grads);
            nn::zero_grads(mod_grads);
        }
        if let Some(dvm) = ml.d_value.as_ref().filter(|_| values.is_some()) {
            let dv2 = (dvm * weight as f32).insert_axis(ndarray::Axis(1));
            agent.critic.backward(w.ext_obs.view(), dv2.view(), &mut w.critic_work, &mut w.critic_grads);
        }
        st.add(module.name(), ml.value);
        if ml.value_loss != 0.0 {
            st.add(&format!("{}_value", module.name()), ml.value_loss);
        }
    }

    // --- Gradient-norm clip per network, then one Adam step over actor, log-std and critic. The networks are
    // separate, so each gets its own norm budget: a shared clip lets the critic's gradient (values are large
    // early in training) shrink the actor's step to nothing, and Adam's ε then stalls the policy.
    // A scheduled σ (`final_log_std`) is not a trained parameter: its gradient neither moves it nor counts
    // towards the clipped norm.
    let mut ls_grad = if cfg.final_log_std.is_some() { [0.0; 2] } else { [d_ls[0] as f32, d_ls[1] as f32] };
    {
        let mut grads: Vec<&mut [f32]> = nn::layer_tensors_mut(&mut w.actor_grads);
        grads.push(&mut ls_grad[..]);
        st.grad_norm += nn::clip_global_norm(&mut grads, cfg.max_grad_norm);
        let mut grads: Vec<&mut [f32]> = nn::layer_tensors_mut(&mut w.critic_grads);
        st.critic_grad_norm += nn::clip_global_norm(&mut grads, cfg.max_grad_norm);
    }
    let mut grads: Vec<&[f32]> = nn::layer_tensors(&w.actor_grads);
    grads.push(&ls_grad[..]);
    grads.extend(nn::layer_tensors(&w.critic_grads));
    let Agent { actor, critic, log_std, adam } = agent;
    let mut params: Vec<&mut [f32]> = actor.tensors_mut();
    params.push(&mut log_std[..]);
    params.extend(critic.tensors_mut());
    adam.step(&mut params, &grads);
    st.steps += 1;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exactly representable step so `μ ± h` in f32 is exact and the f64 difference quotient is clean.
    const H: f32 = 1.0 / 1024.0;

    #[test]
    fn clip_term_on_hand_made_ratios() {
        // Three samples with known ratios r = e^{Δ}: inside, above, below the clip range.
        let mean = Array2::<f32>::zeros((3, 2));
        let act = Array2::<f32>::zeros((3, 2));
        let ls = [0.0f32, 0.0];
        let lp = gaussian::log_prob(&[0.0, 0.0], &ls, &[0.0, 0.0]);
        let deltas = [0.1f64, 0.5, -0.5];
        let old: Vec<f32> = deltas.iter().map(|d| (lp - d) as f32).collect();
        let adv = [1.0f32, 1.0, 1.0];
        let (loss, _, st) = ppo_clip_term(mean.view(), ls, act.view(), &old, &adv, 0.2);
        let r: Vec<f64> = deltas.iter().map(|d| d.exp()).collect();
        // A > 0: objective min(r, clip(r)) = r, 1.2, r (r=e^-0.5≈0.61 < 0.8 keeps r since min).
        let expect = -(r[0] + 1.2 + r[2]) / 3.0;
        assert!((loss - expect).abs() < 1e-6, "{loss} vs {expect}");
        assert!((st.clip_frac - 2.0 / 3.0).abs() < 1e-12);
        // Negative advantages flip which side clips: min(−r, −clip(r)) = −max(r, clip r).
        let adv = [-1.0f32, -1.0, -1.0];
        let (loss, _, _) = ppo_clip_term(mean.view(), ls, act.view(), &old, &adv, 0.2);
        let expect = (r[0] + r[1] + 0.8) / 3.0;
        assert!((loss - expect).abs() < 1e-6, "{loss} vs {expect}");
    }

    fn fd_check_head<F: Fn(&Array2<f32>, [f32; 2]) -> (f64, HeadGrad)>(f: F, mean: Array2<f32>, ls: [f32; 2]) {
        let (_, g) = f(&mean, ls);
        for i in 0..mean.nrows() {
            for j in 0..2 {
                let (mut p, mut q) = (mean.clone(), mean.clone());
                p[[i, j]] += H;
                q[[i, j]] -= H;
                let fd = (f(&p, ls).0 - f(&q, ls).0) / (2.0 * H as f64);
                let a = g.d_mean[[i, j]] as f64;
                assert!((fd - a).abs() < 1e-4 * (1.0 + fd.abs()), "d_mean[{i},{j}] fd {fd} vs {a}");
            }
        }
        for j in 0..2 {
            let (mut p, mut q) = (ls, ls);
            p[j] += H;
            q[j] -= H;
            let fd = (f(&mean, p).0 - f(&mean, q).0) / (2.0 * H as f64);
            let a = g.d_log_std[j];
            assert!((fd - a).abs() < 1e-4 * (1.0 + fd.abs()), "d_log_std[{j}] fd {fd} vs {a}");
        }
    }

    #[test]
    fn clip_term_gradient_matches_finite_differences() {
        // Samples chosen so ratios sit away from the clip kinks: some inside, some clipped on either side.
        let mean = Array2::from_shape_vec((4, 2), vec![0.25, -0.5, 0.125, 0.375, -0.25, 0.0, 0.5, 0.25]).unwrap();
        let act = Array2::from_shape_vec((4, 2), vec![0.5, -0.25, 1.0, 0.0, -1.0, 0.5, 0.0, 0.0]).unwrap();
        let ls0 = [-0.25f32, 0.125];
        let lp0: Vec<f64> = (0..4)
            .map(|i| gaussian::log_prob(&[mean[[i, 0]], mean[[i, 1]]], &ls0, &[act[[i, 0]], act[[i, 1]]]))
            .collect();
        let shifts = [0.05, 0.6, -0.6, -0.05];
        let old: Vec<f32> = lp0.iter().zip(shifts).map(|(l, s)| (l - s) as f32).collect();
        let adv = [1.5f32, -0.7, 0.9, -2.0];
        fd_check_head(
            |m, ls| {
                let (l, g, _) = ppo_clip_term(m.view(), ls, act.view(), &old, &adv, 0.2);
                (l, g)
            },
            mean,
            ls0,
        );
    }

    #[test]
    fn entropy_gradient_matches_finite_differences() {
        let mean = Array2::<f32>::zeros((3, 2));
        fd_check_head(|m, ls| entropy_term(m.view(), ls, ActionSquash::Clip, 1.0), mean.clone(), [0.3, -0.6]);
        // The squashed distribution's entropy depends on each sample's mean as well.
        let big = Array2::from_shape_vec((3, 2), vec![0.5, -1.2, 2.0, 0.1, -0.3, 1.5]).unwrap();
        fd_check_head(|m, ls| entropy_term(m.view(), ls, ActionSquash::Tanh, 1.0), big, [0.3, -0.6]);
    }

    #[test]
    fn value_gradient_matches_finite_differences() {
        let v = Array1::from_vec(vec![0.5f32, -1.0, 2.0]);
        let r = [1.0f32, 1.0, -0.5];
        let (l, d) = value_term(v.view(), &r);
        assert!((l - 0.5 * (0.25 + 4.0 + 6.25) / 3.0).abs() < 1e-9);
        for i in 0..3 {
            let (mut p, mut q) = (v.clone(), v.clone());
            p[i] += H;
            q[i] -= H;
            let fd = (value_term(p.view(), &r).0 - value_term(q.view(), &r).0) / (2.0 * H as f64);
            assert!((fd - d[i] as f64).abs() < 1e-6, "{fd} vs {}", d[i]);
        }
    }
}
