//! The experience file: PSIL, FAL and SIL buffers saved beside a checkpoint, so `--resume` continues a
//! DFPS-Nav run bit-for-bit instead of refilling its buffers from empty.
//!
//! The buffers are the bulk of a run's state (≈ 192 bytes a sample, up to 2×10⁷ samples per buffer at the
//! paper's sizes, so gigabytes), which is why they live in their own file (`experience.safetensors`) and not in
//! the checkpoint, and why the columns are written straight from the buffers' memory and read straight back
//! into it: no copy of a multi-GB column is ever made. The format is safetensors (one tensor per column, the
//! counters as JSON in the metadata), read with a streaming reader because `safetensors::SafeTensors` wants the
//! whole file in memory.
//!
//! The file records the checkpoint iteration and env steps it belongs to; a resume uses it only when they
//! match the checkpoint's, so a stale file (older than the checkpoint) is never mixed into a run.

use std::collections::HashMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use bytemuck::Pod;
use safetensors::tensor::{Metadata, TensorInfo, TensorView};
use safetensors::Dtype;
use serde_json::{Map, Value};

/// File name inside a run directory.
pub const FILE: &str = "experience.safetensors";

/// Value of the `format` metadata key.
const FORMAT: &str = "dfps-nav-experience";

/// Largest header accepted (safetensors' own limit is 100 MB; ours holds a few hundred bytes per column).
const MAX_HEADER: u64 = 16 << 20;

/// Element types a column may have, with their safetensors dtype.
pub trait Elem: Pod {
    /// The dtype recorded for the column.
    const DTYPE: Dtype;
}

impl Elem for u8 {
    const DTYPE: Dtype = Dtype::U8;
}
impl Elem for i8 {
    const DTYPE: Dtype = Dtype::I8;
}
impl Elem for half::f16 {
    const DTYPE: Dtype = Dtype::F16;
}
impl Elem for f32 {
    const DTYPE: Dtype = Dtype::F32;
}
impl Elem for f64 {
    const DTYPE: Dtype = Dtype::F64;
}

/// Collects borrowed columns and counters of every module, then writes them as one file.
#[derive(Default)]
pub struct StateWriter<'a> {
    columns: Vec<(String, TensorView<'a>)>,
    counters: Map<String, Value>,
}

impl<'a> StateWriter<'a> {
    /// Add column `name` (e.g. `psil.store.lidar`), borrowed until the write.
    pub fn column<T: Elem>(&mut self, name: &str, data: &'a [T]) {
        let bytes: &'a [u8] = bytemuck::cast_slice(data);
        let view = TensorView::new(T::DTYPE, vec![data.len()], bytes).expect("a 1-D view of a whole slice is valid");
        self.columns.push((name.to_string(), view));
    }

    /// Add counter `name`; u64 and f64 values round-trip exactly (serde_json `float_roundtrip`).
    pub fn counter(&mut self, name: &str, value: impl Into<Value>) {
        self.counters.insert(name.to_string(), value.into());
    }

    /// Bytes of column data collected so far.
    pub fn data_bytes(&self) -> usize {
        self.columns.iter().map(|(_, v)| v.data().len()).sum()
    }

    /// Write atomically to `path` (temp file, fsync, rename), tagged with the checkpoint it belongs to.
    pub fn write(self, path: &Path, iteration: u64, env_steps: u64) -> Result<(), String> {
        if cfg!(target_endian = "big") {
            return Err("the experience file is little-endian; this machine is big-endian".into());
        }
        let mut meta = HashMap::new();
        meta.insert("format".to_string(), FORMAT.to_string());
        meta.insert("iteration".to_string(), iteration.to_string());
        meta.insert("env_steps".to_string(), env_steps.to_string());
        meta.insert("counters".to_string(), Value::Object(self.counters).to_string());
        let tmp = path.with_extension("safetensors.tmp");
        let result = safetensors::serialize_to_file(self.columns, Some(meta), &tmp)
            .map_err(|e| e.to_string())
            .and_then(|()| File::open(&tmp).and_then(|f| f.sync_all()).map_err(|e| e.to_string()))
            .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| e.to_string()));
        if result.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        result.map_err(|e| format!("writing {}: {e}", path.display()))
    }
}

/// Reads columns of an experience file straight into the modules' own (pre-reserved) vectors.
pub struct StateReader {
    path: PathBuf,
    file: File,
    data_start: u64,
    data_len: u64,
    tensors: HashMap<String, TensorInfo>,
    counters: Map<String, Value>,
    /// Checkpoint iteration the file belongs to.
    pub iteration: u64,
    /// Env steps of that checkpoint.
    pub env_steps: u64,
}

impl StateReader {
    /// Open `path` and read its header.
    pub fn open(path: &Path) -> Result<Self, String> {
        let bad = |why: String| format!("{}: {why}", path.display());
        let mut file = File::open(path).map_err(|e| bad(e.to_string()))?;
        let file_len = file.metadata().map_err(|e| bad(e.to_string()))?.len();
        let mut n = [0u8; 8];
        file.read_exact(&mut n).map_err(|e| bad(format!("no safetensors header ({e})")))?;
        let n = u64::from_le_bytes(n);
        if n > MAX_HEADER || 8 + n > file_len {
            return Err(bad(format!("header of {n} bytes does not fit the file ({file_len} bytes): truncated?")));
        }
        let mut header = vec![0u8; n as usize];
        file.read_exact(&mut header).map_err(|e| bad(e.to_string()))?;
        let text = std::str::from_utf8(&header).map_err(|e| bad(format!("header is not UTF-8: {e}")))?;
        let meta: Metadata = serde_json::from_str(text).map_err(|e| bad(format!("header: {e}")))?;
        let md = meta.metadata().clone().unwrap_or_default();
        if md.get("format").map(String::as_str) != Some(FORMAT) {
            return Err(bad("not a dfps-nav experience file".into()));
        }
        let num = |k: &str| -> Result<u64, String> {
            md.get(k).and_then(|v| v.parse().ok()).ok_or_else(|| bad(format!("no `{k}` in the header")))
        };
        let (iteration, env_steps) = (num("iteration")?, num("env_steps")?);
        let counters = match md.get("counters").map(|c| serde_json::from_str::<Value>(c)) {
            Some(Ok(Value::Object(m))) => m,
            _ => return Err(bad("no counters in the header".into())),
        };
        let data_len = file_len - 8 - n;
        let tensors: HashMap<String, TensorInfo> =
            meta.tensors().into_iter().map(|(name, info)| (name, info.clone())).collect();
        if let Some((name, _)) = tensors.iter().find(|(_, i)| i.data_offsets.1 as u64 > data_len) {
            return Err(bad(format!("column {name} runs past the end of the file: truncated?")));
        }
        Ok(Self {
            path: path.to_path_buf(),
            file,
            data_start: 8 + n,
            data_len,
            tensors,
            counters,
            iteration,
            env_steps,
        })
    }

    /// Read column `name` into `dst` (cleared first; it keeps its reserved capacity, so a buffer restored
    /// to a fraction of its capacity can go on filling without reallocating).
    pub fn column_into<T: Elem>(&mut self, name: &str, dst: &mut Vec<T>) -> Result<(), String> {
        let info = self.tensors.get(name).ok_or_else(|| format!("{}: no column {name}", self.path.display()))?;
        if info.dtype != T::DTYPE || info.shape.len() != 1 {
            return Err(format!(
                "{}: column {name} is {:?} {:?}, expected a 1-D {:?} column",
                self.path.display(),
                info.dtype,
                info.shape,
                T::DTYPE
            ));
        }
        let (start, end) = info.data_offsets;
        let n = info.shape[0];
        if end - start != n * std::mem::size_of::<T>() || end as u64 > self.data_len {
            return Err(format!("{}: column {name} has an inconsistent size", self.path.display()));
        }
        dst.clear();
        dst.try_reserve_exact(n).map_err(|_| format!("cannot allocate column {name} ({n} values)"))?;
        dst.resize(n, T::zeroed());
        self.file
            .seek(SeekFrom::Start(self.data_start + start as u64))
            .and_then(|_| self.file.read_exact(bytemuck::cast_slice_mut(dst)))
            .map_err(|e| format!("{}: reading column {name}: {e}", self.path.display()))
    }

    /// Counter `name` as u64.
    pub fn u64(&self, name: &str) -> Result<u64, String> {
        self.counters.get(name).and_then(Value::as_u64).ok_or_else(|| self.missing(name))
    }

    /// Counter `name` as f64.
    pub fn f64(&self, name: &str) -> Result<f64, String> {
        self.counters.get(name).and_then(Value::as_f64).ok_or_else(|| self.missing(name))
    }

    /// Counter `name` as a string.
    pub fn counter_str(&self, name: &str) -> Result<String, String> {
        self.counters.get(name).and_then(Value::as_str).map(str::to_string).ok_or_else(|| self.missing(name))
    }

    /// Counter `name` as usize.
    pub fn usize(&self, name: &str) -> Result<usize, String> {
        self.u64(name).and_then(|v| usize::try_from(v).map_err(|_| self.missing(name)))
    }

    fn missing(&self, name: &str) -> String {
        format!("{}: no counter {name}", self.path.display())
    }

    /// `Err` naming the file unless `got == want`: for sizes and settings the file must share with the config.
    pub fn expect_eq<T: PartialEq + std::fmt::Display>(&self, what: &str, got: T, want: T) -> Result<(), String> {
        if got == want {
            Ok(())
        } else {
            Err(format!("{}: {what} is {got} in the file but {want} in the run's config", self.path.display()))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_and_counters_round_trip_and_damage_is_reported() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(FILE);
        let halves: Vec<half::f16> = [1.5f32, -2.25, 0.0].iter().map(|&v| half::f16::from_f32(v)).collect();
        let bytes: Vec<u8> = (0..=255).collect();
        let wide = vec![0.1f64, 1e300, -3.0];
        let signs = vec![-1i8, 1, 0, 1];
        let mut w = StateWriter::default();
        w.column("a.half", &halves);
        w.column("a.bytes", &bytes);
        w.column("b.wide", &wide);
        w.column("b.signs", &signs);
        w.counter("a.count", u64::MAX - 1);
        w.counter("b.score", 0.1f64 + 0.2);
        assert_eq!(w.data_bytes(), 6 + 256 + 24 + 4);
        w.write(&path, 7, 4200).unwrap();
        assert!(!path.with_extension("safetensors.tmp").exists());

        let mut r = StateReader::open(&path).unwrap();
        assert_eq!((r.iteration, r.env_steps), (7, 4200));
        let mut h: Vec<half::f16> = Vec::with_capacity(100);
        r.column_into("a.half", &mut h).unwrap();
        assert_eq!(h, halves);
        assert!(h.capacity() >= 100, "the reserved capacity is kept");
        let mut b: Vec<u8> = Vec::new();
        r.column_into("a.bytes", &mut b).unwrap();
        assert_eq!(b, bytes);
        let mut f: Vec<f64> = Vec::new();
        r.column_into("b.wide", &mut f).unwrap();
        assert_eq!(f, wide);
        let mut s: Vec<i8> = Vec::new();
        r.column_into("b.signs", &mut s).unwrap();
        assert_eq!(s, signs);
        assert_eq!(r.u64("a.count").unwrap(), u64::MAX - 1);
        assert_eq!(r.f64("b.score").unwrap(), 0.1 + 0.2);
        assert!(r.u64("nope").unwrap_err().contains("no counter nope"));
        let mut wrong: Vec<f32> = Vec::new();
        assert!(r.column_into("a.half", &mut wrong).unwrap_err().contains("expected a 1-D F32"));
        assert!(r.expect_eq("capacity", 3, 4).unwrap_err().contains("capacity is 3 in the file but 4"));

        // A truncated file is refused when opened, naming what is wrong.
        let full = std::fs::read(&path).unwrap();
        std::fs::write(&path, &full[..full.len() - 10]).unwrap();
        assert!(StateReader::open(&path).err().unwrap().contains("truncated"));
        std::fs::write(&path, &full[..4]).unwrap();
        assert!(StateReader::open(&path).err().unwrap().contains("no safetensors header"));
        // So is another safetensors file (a model, a checkpoint).
        let model = dir.path().join("other.safetensors");
        safetensors::serialize_to_file(Vec::<(String, TensorView<'_>)>::new(), None, &model).unwrap();
        assert!(StateReader::open(&model).err().unwrap().contains("not a dfps-nav experience file"));
    }
}
