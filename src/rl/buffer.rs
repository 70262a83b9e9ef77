//! Compact FIFO sample storage shared by the PSIL, FAL and SIL replay buffers.
//!
//! The paper keeps 2×10⁷ samples in each of B_PSIL and B_FAL. As f32 one 184-float observation is 736 bytes,
//! 14.7 GB per buffer. Here a sample is stored as
//!
//! | field                      | type | bytes |
//! |----------------------------|------|-------|
//! | goal `[x, y]`, vel `[x, y]`| f16  | 8     |
//! | 180 LiDAR ranges           | u8   | 180   |
//! | action `[a_x, a_y]`        | f16  | 4     |
//! | per-sample scalar          | see [`ScalarKind`] | 0, 1 or 4 |
//!
//! 192–196 bytes, 3.8× smaller, so both paper-size buffers fit in 8×10⁹ bytes (docs/fal_psil.md). The LiDAR,
//! bounded by construction to `[0, lidar_range]`, is quantised linearly to u8 (see [`LidarQuantizer`]: ≤ R/510).
//! Goal, velocity and action are IEEE half floats: relative error ≤ 2⁻¹¹ (0.049 %), i.e. ≤ 1.4 mm on a goal
//! 2.83 m away (the map diagonal), ≤ 0.12 mm/s on a velocity ≤ 0.5 m/s, and a change of `log π(a|s)` of at most
//! `|a − μ|/σ² · 2⁻¹¹|a|` — see [`HALF_REL_ERROR`] and the tests. A value beyond f16's range (65 504) is
//! rejected as non-finite rather than stored as infinity. The scalar is what the owning module needs per sample:
//! FAL's `w_guide ∈ {−1, +1}` as a sign byte, SIL's return `R` as f32, and nothing for PSIL, whose trajectory
//! score `S(τ)` already lives in its sum tree as the priority `S(τ)^α`.
//!
//! Columns are reserved at full capacity up front but only written pages become resident, so a paper-size
//! buffer costs memory as it fills, with no reallocation spike when a `Vec` would otherwise double.

use half::f16;
use msg_bridge::contract::{ObservationContract, ACT_DIM, GOAL_DIM, LIDAR_OFFSET, VEL_DIM};
use ndarray::{Array1, Array2};
use rayon::prelude::*;
use thiserror::Error;

use super::experience::ExperienceBatch;
use super::experience_state::{StateReader, StateWriter};
use super::sum_tree::SumTreeError;

/// Values kept as half floats per sample: goal and velocity.
const DENSE_DIM: usize = GOAL_DIM + VEL_DIM;

/// Largest relative error of a value stored as f16 (half a unit in the last place of an 11-bit significand),
/// for magnitudes in f16's normal range (≥ 6.1×10⁻⁵; below it the absolute error is ≤ 3×10⁻⁸).
pub const HALF_REL_ERROR: f32 = 1.0 / 2048.0;

/// What a store keeps per sample besides `(s, a)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScalarKind {
    /// Nothing (PSIL: the score is the sum tree's priority). [`CompactStore::scalar`] reads 0.
    None,
    /// A sign, `−1`, `0` or `+1`, in one byte (FAL's `w_guide`); other values are rejected.
    Sign,
    /// An f32 (SIL's return).
    F32,
}

impl ScalarKind {
    fn bytes(self) -> usize {
        match self {
            ScalarKind::None => 0,
            ScalarKind::Sign => 1,
            ScalarKind::F32 => 4,
        }
    }
}

/// `v` as f16, or the error a non-finite (or f16-overflowing) value gets.
fn to_half(v: f32, what: &'static str) -> Result<f16, ReplayError> {
    let h = f16::from_f32(v);
    if h.is_finite() {
        Ok(h)
    } else {
        Err(ReplayError::NonFinite { what, value: v })
    }
}

/// Errors from the experience buffers and the replay losses.
#[derive(Debug, Error, PartialEq)]
pub enum ReplayError {
    /// A buffer needs room for at least one sample.
    #[error("replay buffer capacity must be at least 1 (got 0); set `capacity` in the config")]
    ZeroCapacity,
    /// Observation row of the wrong width.
    #[error("observation has {got} values but the contract says {expected}; was the trajectory recorded with another LiDAR beam count?")]
    ObsDim {
        /// Expected width (the contract's `obs_dim`).
        expected: usize,
        /// Width received.
        got: usize,
    },
    /// Goal, velocity, action or scalar was NaN or infinite.
    #[error("sample {what} is not finite ({value}); the simulator or policy produced a NaN/inf")]
    NonFinite {
        /// Which field.
        what: &'static str,
        /// The value.
        value: f32,
    },
    /// A trajectory whose columns disagree in length.
    #[error("trajectory is inconsistent: {0}")]
    BadTrajectory(String),
    /// Sampling from an empty buffer.
    #[error("cannot sample from an empty replay buffer; add trajectories first (or skip this term until one arrives)")]
    Empty,
    /// Array shapes handed to a loss disagree.
    #[error("loss inputs disagree in shape: {0}")]
    Shape(String),
    /// A configuration value out of range.
    #[error("invalid replay config: {0}")]
    Config(String),
    /// The machine cannot reserve a buffer this large.
    #[error(
        "cannot reserve {gb:.1} GB for a replay buffer of {capacity} samples; lower the buffer capacity in the config"
    )]
    Alloc {
        /// Requested capacity in samples.
        capacity: usize,
        /// Bytes it needs, in GB.
        gb: f64,
    },
    /// From the sum tree.
    #[error(transparent)]
    Tree(#[from] SumTreeError),
}

/// Linear u8 quantisation of a LiDAR range in `[0, lidar_range]`: `q = round(r / R · 255)`, `r̂ = q · R / 255`.
///
/// The reconstruction error is at most `R / 510` (half a step): 1.96 mm at the paper's R = 1 m, 25× below
/// the 5 cm safety radius. Out-of-range inputs are clipped first and NaN reads as `R`, exactly as
/// [`ObservationContract::write_observation`] would have stored them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LidarQuantizer {
    range: f32,
}

impl LidarQuantizer {
    /// Quantiser for ranges in `[0, lidar_range]`.
    pub fn new(lidar_range: f32) -> Result<Self, ReplayError> {
        if !(lidar_range.is_finite() && lidar_range > 0.0) {
            return Err(ReplayError::Config(format!("lidar_range must be positive and finite, got {lidar_range}")));
        }
        Ok(Self { range: lidar_range })
    }

    /// Largest reconstruction error for any input in `[0, R]`: `R / 510`.
    pub fn max_error(&self) -> f32 {
        self.range / 510.0
    }

    /// Encode one range.
    pub fn encode(&self, r: f32) -> u8 {
        let r = if r.is_nan() { self.range } else { r.clamp(0.0, self.range) };
        (r / self.range * 255.0).round() as u8
    }

    /// Decode one code.
    pub fn decode(&self, q: u8) -> f32 {
        q as f32 * (self.range / 255.0)
    }
}

/// A dense batch drawn from a replay buffer, ready for the trainer's forward pass.
#[derive(Debug, Clone)]
pub struct ReplayBatch {
    /// `n × obs_dim` raw observations (LiDAR dequantised), the layout of `msg_bridge::contract`.
    pub obs: Array2<f32>,
    /// `n × 2` actions.
    pub actions: Array2<f32>,
    /// `n` per-sample loss weights: FAL `w_guide ∈ {−1, +1}`, PSIL/SIL importance weights.
    pub weights: Array1<f32>,
    /// `n` per-sample stored scalars: FAL `w_guide`, PSIL `S(τ)` (from the sum tree), SIL return `R`.
    pub scalars: Array1<f32>,
    /// Buffer slots the rows came from (for SIL's priority update).
    pub slots: Vec<usize>,
}

impl ReplayBatch {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// True for a zero-row batch.
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// The trainer's batch type: `coef` are the loss weights, `returns` the scalars when `with_returns`.
    pub fn into_experience(self, with_returns: bool) -> ExperienceBatch {
        ExperienceBatch {
            obs: self.obs,
            actions: self.actions,
            coef: self.weights,
            returns: with_returns.then_some(self.scalars),
            indices: self.slots,
        }
    }
}

/// An empty vector with room for exactly `n` items, or `None` if the allocator refuses (instead of aborting).
fn reserve<T>(n: usize) -> Option<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).ok()?;
    Some(v)
}

/// FIFO ring of compactly stored `(s, a, scalar)` samples (see the module docs for the layout).
#[derive(Debug, Clone)]
pub struct CompactStore {
    capacity: usize,
    /// LiDAR values per sample: `n_beams · scan_history`.
    lidar_len: usize,
    quant: LidarQuantizer,
    kind: ScalarKind,
    dense: Vec<f16>,
    lidar: Vec<u8>,
    actions: Vec<f16>,
    signs: Vec<i8>,
    scalars: Vec<f32>,
    /// Next slot to write.
    head: usize,
    len: usize,
    pushed: u64,
}

impl CompactStore {
    /// An empty store for up to `capacity` samples of observations laid out by `contract`, keeping a `kind`
    /// scalar per sample.
    pub fn new(capacity: usize, contract: &ObservationContract, kind: ScalarKind) -> Result<Self, ReplayError> {
        if capacity == 0 {
            return Err(ReplayError::ZeroCapacity);
        }
        let quant = LidarQuantizer::new(contract.lidar_range)?;
        let lidar_len = contract.scan_len();
        let per_sample = (DENSE_DIM + ACT_DIM) * 2 + lidar_len + kind.bytes();
        let alloc_err = || ReplayError::Alloc { capacity, gb: capacity as f64 * per_sample as f64 / 1e9 };
        let column = |n: usize| if kind.bytes() == n { capacity } else { 0 };
        Ok(Self {
            capacity,
            lidar_len,
            quant,
            kind,
            dense: reserve(capacity.checked_mul(DENSE_DIM).ok_or_else(alloc_err)?).ok_or_else(alloc_err)?,
            lidar: reserve(capacity.checked_mul(lidar_len).ok_or_else(alloc_err)?).ok_or_else(alloc_err)?,
            actions: reserve(capacity.checked_mul(ACT_DIM).ok_or_else(alloc_err)?).ok_or_else(alloc_err)?,
            signs: reserve(column(1)).ok_or_else(alloc_err)?,
            scalars: reserve(column(4)).ok_or_else(alloc_err)?,
            head: 0,
            len: 0,
            pushed: 0,
        })
    }

    /// Maximum number of samples.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Samples currently held (≤ capacity). Valid slots are always `0..len`.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when nothing has been stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Samples ever pushed, including evicted ones.
    pub fn total_pushed(&self) -> u64 {
        self.pushed
    }

    /// Slot the next push writes (and, once full, evicts).
    pub fn head(&self) -> usize {
        self.head
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        LIDAR_OFFSET + self.lidar_len
    }

    /// The LiDAR quantiser in use.
    pub fn quantizer(&self) -> LidarQuantizer {
        self.quant
    }

    /// What is kept per sample besides `(s, a)`.
    pub fn scalar_kind(&self) -> ScalarKind {
        self.kind
    }

    /// Bytes one sample occupies in the columns.
    pub fn bytes_per_sample(&self) -> usize {
        (DENSE_DIM + ACT_DIM) * std::mem::size_of::<f16>() + self.lidar_len + self.kind.bytes()
    }

    /// Bytes reserved by the columns at full capacity (resident only once written).
    pub fn reserved_bytes(&self) -> usize {
        (self.dense.capacity() + self.actions.capacity()) * 2
            + self.lidar.capacity()
            + self.signs.capacity()
            + self.scalars.capacity() * 4
    }

    /// Add the filled part of every column and the ring counters to `w`, under `prefix` (e.g. `psil.store`).
    pub fn save_state<'a>(&'a self, w: &mut StateWriter<'a>, prefix: &str) {
        w.column(&format!("{prefix}.dense"), &self.dense);
        w.column(&format!("{prefix}.lidar"), &self.lidar);
        w.column(&format!("{prefix}.actions"), &self.actions);
        match self.kind {
            ScalarKind::None => {}
            ScalarKind::Sign => w.column(&format!("{prefix}.signs"), &self.signs),
            ScalarKind::F32 => w.column(&format!("{prefix}.scalars"), &self.scalars),
        }
        w.counter(&format!("{prefix}.capacity"), self.capacity as u64);
        // The key predates `scan_history`: it holds the LiDAR values per sample, n_beams · scan_history.
        w.counter(&format!("{prefix}.n_beams"), self.lidar_len as u64);
        w.counter(&format!("{prefix}.lidar_range"), self.quant.range as f64);
        w.counter(&format!("{prefix}.head"), self.head as u64);
        w.counter(&format!("{prefix}.len"), self.len as u64);
        w.counter(&format!("{prefix}.pushed"), self.pushed);
    }

    /// Restore what [`CompactStore::save_state`] wrote into this (empty or not) store of the same capacity,
    /// beam count and LiDAR range, keeping the columns' reserved capacity.
    pub fn load_state(&mut self, r: &mut StateReader, prefix: &str) -> Result<(), String> {
        let key = |k: &str| format!("{prefix}.{k}");
        r.expect_eq(&key("capacity"), r.usize(&key("capacity"))?, self.capacity)?;
        r.expect_eq(&key("n_beams"), r.usize(&key("n_beams"))?, self.lidar_len)?;
        r.expect_eq(&key("lidar_range"), r.f64(&key("lidar_range"))?, self.quant.range as f64)?;
        let (head, len) = (r.usize(&key("head"))?, r.usize(&key("len"))?);
        if len > self.capacity || head >= self.capacity || (len < self.capacity && head != len) {
            return Err(format!(
                "{prefix}: ring position head {head}, len {len} is impossible at capacity {}",
                self.capacity
            ));
        }
        r.column_into(&key("dense"), &mut self.dense)?;
        r.column_into(&key("lidar"), &mut self.lidar)?;
        r.column_into(&key("actions"), &mut self.actions)?;
        match self.kind {
            ScalarKind::None => {}
            ScalarKind::Sign => r.column_into(&key("signs"), &mut self.signs)?,
            ScalarKind::F32 => r.column_into(&key("scalars"), &mut self.scalars)?,
        }
        let scalars_fit = match self.kind {
            ScalarKind::None => true,
            ScalarKind::Sign => self.signs.len() == len,
            ScalarKind::F32 => self.scalars.len() == len,
        };
        if self.dense.len() != len * DENSE_DIM
            || self.lidar.len() != len * self.lidar_len
            || self.actions.len() != len * ACT_DIM
            || !scalars_fit
        {
            return Err(format!("{prefix}: column lengths do not match {len} samples"));
        }
        self.head = head;
        self.len = len;
        self.pushed = r.u64(&key("pushed"))?;
        Ok(())
    }

    /// Validate one sample without storing it.
    pub fn validate(&self, obs: &[f32], action: &[f32], scalar: f32) -> Result<(), ReplayError> {
        if obs.len() != self.obs_dim() {
            return Err(ReplayError::ObsDim { expected: self.obs_dim(), got: obs.len() });
        }
        if action.len() != ACT_DIM {
            return Err(ReplayError::BadTrajectory(format!("action has {} values, expected {ACT_DIM}", action.len())));
        }
        for &v in &obs[..DENSE_DIM] {
            to_half(v, "goal/velocity")?;
        }
        for &v in action {
            to_half(v, "action")?;
        }
        if !scalar.is_finite() {
            return Err(ReplayError::NonFinite { what: "scalar", value: scalar });
        }
        if self.kind == ScalarKind::Sign && !matches!(scalar, -1.0 | 0.0 | 1.0) {
            return Err(ReplayError::BadTrajectory(format!("a sign column stores -1, 0 or +1, not {scalar}")));
        }
        Ok(())
    }

    /// Store one sample, evicting the oldest when full; returns the slot written.
    pub fn push(&mut self, obs: &[f32], action: &[f32], scalar: f32) -> Result<usize, ReplayError> {
        self.validate(obs, action, scalar)?;
        let slot = self.head;
        let q = self.quant;
        let half = f16::from_f32;
        if self.len < self.capacity {
            // Still filling: slots are appended in order, so `slot == len`.
            self.dense.extend(obs[..DENSE_DIM].iter().map(|&v| half(v)));
            self.lidar.extend(obs[LIDAR_OFFSET..].iter().map(|&r| q.encode(r)));
            self.actions.extend(action.iter().map(|&v| half(v)));
            match self.kind {
                ScalarKind::None => {}
                ScalarKind::Sign => self.signs.push(scalar as i8),
                ScalarKind::F32 => self.scalars.push(scalar),
            }
            self.len += 1;
        } else {
            for (d, &v) in self.dense[slot * DENSE_DIM..(slot + 1) * DENSE_DIM].iter_mut().zip(obs) {
                *d = half(v);
            }
            let nb = self.lidar_len;
            for (d, &r) in self.lidar[slot * nb..(slot + 1) * nb].iter_mut().zip(&obs[LIDAR_OFFSET..]) {
                *d = q.encode(r);
            }
            for (d, &v) in self.actions[slot * ACT_DIM..(slot + 1) * ACT_DIM].iter_mut().zip(action) {
                *d = half(v);
            }
            match self.kind {
                ScalarKind::None => {}
                ScalarKind::Sign => self.signs[slot] = scalar as i8,
                ScalarKind::F32 => self.scalars[slot] = scalar,
            }
        }
        self.head = (self.head + 1) % self.capacity;
        self.pushed += 1;
        Ok(slot)
    }

    /// Stored scalar of `slot` (0 for [`ScalarKind::None`]).
    pub fn scalar(&self, slot: usize) -> f32 {
        match self.kind {
            ScalarKind::None => 0.0,
            ScalarKind::Sign => self.signs[slot] as f32,
            ScalarKind::F32 => self.scalars[slot],
        }
    }

    /// Decode one stored observation into `out` (`obs_dim` long).
    pub fn decode_obs(&self, slot: usize, out: &mut [f32]) {
        for (o, h) in out[..DENSE_DIM].iter_mut().zip(&self.dense[slot * DENSE_DIM..(slot + 1) * DENSE_DIM]) {
            *o = h.to_f32();
        }
        let nb = self.lidar_len;
        for (o, &c) in out[LIDAR_OFFSET..].iter_mut().zip(&self.lidar[slot * nb..(slot + 1) * nb]) {
            *o = self.quant.decode(c);
        }
    }

    /// Gather `slots` into a dense batch; `weights` are the loss weights of those rows (same length).
    pub fn gather(&self, slots: Vec<usize>, weights: Vec<f32>) -> Result<ReplayBatch, ReplayError> {
        if slots.len() != weights.len() {
            return Err(ReplayError::Shape(format!("{} slots but {} weights", slots.len(), weights.len())));
        }
        if let Some(&bad) = slots.iter().find(|&&s| s >= self.len) {
            return Err(ReplayError::Shape(format!("slot {bad} is not filled (buffer holds {})", self.len)));
        }
        let n = slots.len();
        let d = self.obs_dim();
        let mut obs = Array2::<f32>::zeros((n, d));
        let mut actions = Array2::<f32>::zeros((n, ACT_DIM));
        let mut scalars = Array1::<f32>::zeros(n);
        {
            let obs_s = obs.as_slice_mut().expect("fresh array is contiguous");
            let act_s = actions.as_slice_mut().expect("fresh array is contiguous");
            // Rows are independent random reads from a multi-GB store: decode them in parallel.
            obs_s
                .par_chunks_mut(d)
                .zip(slots.par_iter())
                .with_min_len(256)
                .for_each(|(row, &s)| self.decode_obs(s, row));
            for (k, &s) in slots.iter().enumerate() {
                for (a, h) in act_s[k * ACT_DIM..(k + 1) * ACT_DIM].iter_mut().zip(&self.actions[s * ACT_DIM..]) {
                    *a = h.to_f32();
                }
                scalars[k] = self.scalar(s);
            }
        }
        Ok(ReplayBatch { obs, actions, weights: Array1::from(weights), scalars, slots })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use msg_bridge::contract::OBS_DIM;

    fn obs_with(goal: f32, lidar: f32) -> Vec<f32> {
        let mut o = vec![lidar; OBS_DIM];
        o[0] = goal;
        o[1] = -goal;
        o[2] = 0.1;
        o[3] = -0.2;
        o
    }

    #[test]
    fn quantisation_error_within_stated_bound() {
        let q = LidarQuantizer::new(1.0).unwrap();
        assert!((q.max_error() - 1.0 / 510.0).abs() < 1e-9);
        let mut worst = 0.0f32;
        for k in 0..=100_000 {
            let r = k as f32 / 100_000.0;
            worst = worst.max((q.decode(q.encode(r)) - r).abs());
        }
        // The bound is tight (worst case is half a step) and never exceeded beyond f32 rounding.
        assert!(worst <= q.max_error() * (1.0 + 1e-4), "worst {worst} > bound {}", q.max_error());
        assert!(worst > 0.9 * q.max_error());
        // Endpoints exact; out-of-range clipped; NaN is "nothing seen".
        assert_eq!(q.decode(q.encode(0.0)), 0.0);
        assert_eq!(q.decode(q.encode(1.0)), 1.0);
        assert_eq!(q.decode(q.encode(3.0)), 1.0);
        assert_eq!(q.decode(q.encode(-1.0)), 0.0);
        assert_eq!(q.decode(q.encode(f32::NAN)), 1.0);
        assert!(LidarQuantizer::new(0.0).is_err());
    }

    #[test]
    fn fifo_evicts_oldest_and_roundtrips() {
        let c = ObservationContract::default();
        let mut s = CompactStore::new(3, &c, ScalarKind::F32).unwrap();
        assert_eq!(s.bytes_per_sample(), 196);
        for k in 0..5 {
            let slot = s.push(&obs_with(k as f32, 0.25), &[k as f32, 1.0], 10.0 + k as f32).unwrap();
            assert_eq!(slot, k % 3);
        }
        assert_eq!(s.len(), 3);
        assert_eq!(s.total_pushed(), 5);
        // Slots hold pushes 3, 4, 2 (0 and 1 evicted).
        let b = s.gather(vec![0, 1, 2], vec![1.0, 1.0, 1.0]).unwrap();
        assert_eq!(b.scalars.to_vec(), vec![13.0, 14.0, 12.0]);
        assert_eq!(b.actions.column(0).to_vec(), vec![3.0, 4.0, 2.0]);
        assert_eq!(b.obs[[0, 0]], 3.0);
        assert_eq!(b.obs[[0, 1]], -3.0);
        assert!((b.obs[[0, 3]] + 0.2).abs() <= 0.2 * HALF_REL_ERROR);
        assert!((b.obs[[2, LIDAR_OFFSET + 7]] - 0.25).abs() <= s.quantizer().max_error());
        assert!(s.gather(vec![3], vec![1.0]).is_err());
    }

    #[test]
    fn rejects_bad_samples() {
        let c = ObservationContract::default();
        let mut s = CompactStore::new(4, &c, ScalarKind::F32).unwrap();
        assert!(matches!(s.push(&[0.0; 10], &[0.0, 0.0], 0.0), Err(ReplayError::ObsDim { .. })));
        let mut o = obs_with(1.0, 0.5);
        o[2] = f32::NAN;
        assert!(matches!(s.push(&o, &[0.0, 0.0], 0.0), Err(ReplayError::NonFinite { .. })));
        assert!(matches!(s.push(&obs_with(1.0, 0.5), &[f32::INFINITY, 0.0], 0.0), Err(ReplayError::NonFinite { .. })));
        // Beyond f16's range is an error, not a stored infinity.
        assert!(matches!(s.push(&obs_with(7e4, 0.5), &[0.0, 0.0], 0.0), Err(ReplayError::NonFinite { .. })));
        assert!(s.is_empty());
        assert_eq!(CompactStore::new(0, &c, ScalarKind::None).unwrap_err(), ReplayError::ZeroCapacity);
        // A typo'd capacity is an error naming the size, not an allocation abort.
        let e = CompactStore::new(1 << 50, &c, ScalarKind::None).unwrap_err();
        assert!(matches!(e, ReplayError::Alloc { .. }), "{e}");
        assert!(matches!(CompactStore::new(usize::MAX / 2, &c, ScalarKind::F32), Err(ReplayError::Alloc { .. })));
    }

    #[test]
    fn scalar_kinds_store_what_they_promise() {
        let c = ObservationContract::default();
        let mut none = CompactStore::new(2, &c, ScalarKind::None).unwrap();
        let mut sign = CompactStore::new(2, &c, ScalarKind::Sign).unwrap();
        assert_eq!((none.bytes_per_sample(), sign.bytes_per_sample()), (192, 193));
        assert_eq!(none.reserved_bytes(), 2 * 192);
        assert_eq!(sign.reserved_bytes(), 2 * 193);
        none.push(&obs_with(1.0, 0.5), &[0.0, 0.0], 123.0).unwrap();
        assert_eq!(none.scalar(0), 0.0);
        for (k, w) in [-1.0f32, 1.0, -1.0].into_iter().enumerate() {
            sign.push(&obs_with(k as f32, 0.5), &[0.0, 0.0], w).unwrap();
        }
        assert_eq!(sign.gather(vec![0, 1], vec![1.0; 2]).unwrap().scalars.to_vec(), vec![-1.0, 1.0]);
        assert!(matches!(sign.push(&obs_with(1.0, 0.5), &[0.0, 0.0], 0.5), Err(ReplayError::BadTrajectory(_))));
    }

    #[test]
    fn half_float_error_within_stated_bound() {
        // Goal components over the map diagonal, velocities within v_max, actions within a few σ: every value
        // comes back within the relative bound (and, for the goal, within 1.4 mm).
        let c = ObservationContract::default();
        let mut s = CompactStore::new(1, &c, ScalarKind::None).unwrap();
        let mut worst_rel = 0.0f32;
        let mut worst_goal = 0.0f32;
        let mut out = vec![0.0; OBS_DIM];
        for k in 0..20_000 {
            let x = -2.83 + 5.66 * k as f32 / 20_000.0;
            let v = -0.5 + k as f32 / 20_000.0;
            let a = -4.0 + 8.0 * k as f32 / 20_000.0;
            let mut o = obs_with(x, 0.5);
            o[2] = v;
            s.push(&o, &[a, -a], 0.0).unwrap();
            s.decode_obs(0, &mut out);
            let b = s.gather(vec![0], vec![1.0]).unwrap();
            for (got, want) in [(out[0], x), (out[2], v), (b.actions[[0, 0]], a), (b.actions[[0, 1]], -a)] {
                if want.abs() > 1e-4 {
                    worst_rel = worst_rel.max((got - want).abs() / want.abs());
                }
            }
            worst_goal = worst_goal.max((out[0] - x).abs());
        }
        assert!(worst_rel <= HALF_REL_ERROR, "worst relative error {worst_rel}");
        assert!(worst_rel > 0.5 * HALF_REL_ERROR, "the bound is tight");
        assert!(worst_goal <= 1.4e-3, "goal error {worst_goal} m");
    }
}
