//! The seam PSIL/FAL/SIL plug into: finished trajectories reach every module with their outcome, and a module's
//! `(loss, HeadGrad)` actually trains the actor through the shared backward pass.

use std::sync::{Arc, Mutex};

use dfps_nav::rl::config::TrainConfig;
use dfps_nav::rl::experience::{ExperienceBatch, ExperienceModule, ModuleLoss, TrainRng};
use dfps_nav::rl::gaussian::HeadGrad;
use dfps_nav::rl::train::Trainer;
use dfps_nav::rl::trajectory::Trajectory;
use ndarray::{Array1, Array2, ArrayView1, ArrayView2};

#[derive(Default)]
struct Seen {
    trajectories: usize,
    steps: usize,
    outcomes_missing: usize,
    bad_shapes: usize,
}

/// Behaviour cloning towards a fixed action on fixed observations: L = ½·mean |μ − a*|².
struct Clone2 {
    seen: Arc<Mutex<Seen>>,
    obs: Array2<f32>,
    target: [f32; 2],
}

impl ExperienceModule for Clone2 {
    fn name(&self) -> &'static str {
        "bc"
    }
    fn weight(&self) -> f64 {
        5.0
    }
    fn on_trajectory(&mut self, t: &Trajectory) {
        let mut s = self.seen.lock().unwrap();
        s.trajectories += 1;
        s.steps += t.len();
        if t.outcome.is_none() {
            s.outcomes_missing += 1;
        }
        if t.obs.len() != t.len() * 184 || t.actions.len() != 2 * t.len() || t.velocities.len() != t.len() {
            s.bad_shapes += 1;
        }
    }
    fn sample(&mut self, _n: usize, _rng: &mut TrainRng) -> Option<ExperienceBatch> {
        let n = self.obs.nrows();
        Some(ExperienceBatch {
            obs: self.obs.clone(),
            actions: Array2::from_shape_fn((n, 2), |(_, j)| self.target[j]),
            coef: Array1::ones(n),
            returns: None,
            indices: (0..n).collect(),
        })
    }
    fn loss(
        &mut self,
        batch: &ExperienceBatch,
        mean: ArrayView2<'_, f32>,
        _log_std: [f32; 2],
        _values: Option<ArrayView1<'_, f32>>,
    ) -> ModuleLoss {
        let n = batch.len();
        let mut head = HeadGrad::zeros(n);
        let mut value = 0.0;
        for i in 0..n {
            for j in 0..2 {
                let e = (mean[[i, j]] - batch.actions[[i, j]]) as f64;
                value += 0.5 * e * e / n as f64;
                head.d_mean[[i, j]] = (e / n as f64) as f32;
            }
        }
        ModuleLoss { value, head, value_loss: 0.0, d_value: None }
    }
    fn len(&self) -> usize {
        self.obs.nrows()
    }
}

#[test]
fn modules_receive_trajectories_and_their_gradient_trains_the_actor() {
    let cfg = TrainConfig::from_toml_str(
        "scenario = \"static-noh\"\nnum_envs = 8\nrollout_len = 32\nminibatch_size = 128\nepochs = 2\nhidden = [32]\n\
         lr = 3e-3\nanneal_lr = false\n[sim]\nhorizon = 30\n",
        &[],
        "t",
    )
    .unwrap();
    let seen = Arc::new(Mutex::new(Seen::default()));
    // 2048 rows: large enough that the trainer splits the module batch over two threads (SPLIT_MIN_ROWS).
    let obs = Array2::from_shape_fn((2048, 184), |(i, j)| if j < 4 { ((i % 16) as f32 * 0.1) - 0.8 } else { 0.6 });
    let target = [0.7f32, -0.7];
    let module = Clone2 { seen: seen.clone(), obs: obs.clone(), target };
    let mut t = Trainer::new(cfg, vec![Box::new(module)]).unwrap();
    let dist = |t: &Trainer| -> f32 {
        let m = t.policy_model();
        let mut s = m.scratch();
        let d: f32 = (0..obs.nrows())
            .map(|i| {
                let a = m.act(obs.row(i).as_slice().unwrap(), &mut s).unwrap();
                ((a[0] - target[0]).powi(2) + (a[1] - target[1]).powi(2)).sqrt()
            })
            .sum();
        d / obs.nrows() as f32
    };
    let d0 = dist(&t);
    let mut last = None;
    for _ in 0..6 {
        let r = t.iterate().unwrap();
        last = r.update.term("bc");
    }
    let d1 = dist(&t);
    let s = seen.lock().unwrap();
    assert!(
        s.trajectories > 0 && s.trajectories as u64 == t.collector.stats.total,
        "{} vs {}",
        s.trajectories,
        t.collector.stats.total
    );
    assert_eq!((s.outcomes_missing, s.bad_shapes), (0, 0));
    assert!(last.is_some(), "module loss is logged under its name");
    // The initial actor outputs ≈ 0 (output layer scaled by 0.01): distance ≈ |(0.7, −0.7)| ≈ 0.99.
    assert!(d0 > 0.8, "initial distance {d0}");
    assert!(d1 < 0.3, "module gradient did not pull the actor mean to the target: mean distance {d1}");
}
