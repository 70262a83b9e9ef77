//! Fill B_PSIL and B_FAL to a given capacity (default: the paper's 2×10⁷ each) and report bytes per sample,
//! peak resident memory, and the cost of adding trajectories and drawing the paper's 6×10⁴-sample batches.
//!
//! ```text
//! cargo run --release --example buffer_memory                 # paper capacity, needs ~8 GiB of RAM
//! cargo run --release --example buffer_memory -- 1000000      # a quick smaller run
//! ```
//!
//! A second mode measures what the PSIL/FAL extra passes cost the trainer: it times `Trainer::iterate` with
//! and without the modules of `configs/dfps.toml` (pre-filled with random trajectories so every module batch
//! is full-size), in env steps per *CPU*-second as well as per wall-second, so a shared machine's load does
//! not masquerade as overhead:
//!
//! ```text
//! cargo run --release --example buffer_memory -- overhead 3 num_envs=60 rollout_len=200 minibatch_size=6000
//! ```
//! (`overhead ITERATIONS KEY=VALUE...`: the rest are `--set` overrides of `configs/dfps.toml`.)
//!
//! A third times the experience file that lets `--resume` continue a PSIL/FAL run exactly (`CAPACITY` samples
//! in each of B_PSIL and B_FAL; the file is written in `DIR`, default the temp directory, and deleted):
//!
//! ```text
//! cargo run --release --example buffer_memory -- experience 5000000 runs/
//! ```

use std::time::Instant;

use dfps_nav::contract::{ObservationContract, LIDAR_OFFSET, OBS_DIM};
use dfps_nav::rl::config::TrainConfig;
use dfps_nav::rl::fal::{FalBuffer, FalConfig};
use dfps_nav::rl::psil::{experience_modules, PsilBuffer, PsilConfig};
use dfps_nav::rl::train::Trainer;
use dfps_nav::rl::trajectory::Trajectory;
use dfps_nav::sim::Outcome;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// `VmHWM` (peak) and `VmRSS` (current) of this process in bytes, from /proc/self/status.
fn memory() -> (u64, u64) {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        s.lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<u64>().ok())
            .map_or(0, |kb| kb * 1024)
    };
    (field("VmHWM:"), field("VmRSS:"))
}

/// CPU time this process has used so far, in seconds (user + system, all threads), from /proc/self/stat.
/// Reported next to wall time because the build machine is shared and wall time includes waiting.
fn cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15 (1-based).
    // Fields after the parenthesised command name start at field 3 (state); utime and stime are fields 14
    // and 15, in clock ticks (100 per second on Linux).
    let rest: Vec<&str> = s.rsplit_once(')').map_or("", |(_, r)| r).split_whitespace().collect();
    let field = |i: usize| rest.get(i - 3).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
    let ticks = field(14) + field(15);
    ticks as f64 / 100.0
}

fn gib(b: u64) -> f64 {
    b as f64 / (1u64 << 30) as f64
}

/// A random trajectory: LiDAR uniform in [0, 1] m, goal within ±5 m, velocities within ±0.5 m/s.
fn random_trajectory(rng: &mut impl Rng, len: usize, outcome: Outcome) -> Trajectory {
    let mut tr = Trajectory::new(OBS_DIM);
    let mut o = vec![0.0f32; OBS_DIM];
    for _ in 0..len {
        o[0] = rng.random_range(-5.0..5.0);
        o[1] = rng.random_range(-5.0..5.0);
        o[2] = rng.random_range(-0.5..0.5);
        o[3] = rng.random_range(-0.5..0.5);
        for r in &mut o[LIDAR_OFFSET..] {
            *r = rng.random_range(0.0..1.0);
        }
        let a = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
        let reward = rng.random_range(-1.0..1.0);
        tr.push(&o, &a, reward, [o[2], o[3]]);
    }
    tr.outcome = Some(outcome);
    tr
}

/// Env steps per wall- and CPU-second of `iters` trainer iterations, with and without the dfps modules.
fn overhead(args: &[String]) -> Result<(), Box<dyn std::error::Error>> {
    let iters: usize = args.first().and_then(|a| a.parse().ok()).unwrap_or(3).max(1);
    let sets: Vec<String> = args.iter().skip(1).cloned().collect();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/dfps.toml");
    let cfg = TrainConfig::load(&path, &sets)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let fill: Vec<Trajectory> = (0..40)
        .map(|k| {
            let outcome = if k % 2 == 0 { Outcome::Success } else { Outcome::Collision };
            random_trajectory(&mut rng, 500, outcome)
        })
        .collect();
    let mut base = 0.0;
    for round in 0..2 {
        for with in [false, true] {
            let mut mods = if with { experience_modules(&cfg)? } else { Vec::new() };
            for tr in &fill {
                mods.iter_mut().for_each(|m| m.on_trajectory(tr));
            }
            let lens: Vec<(&str, usize)> = mods.iter().map(|m| (m.name(), m.len())).collect();
            let mut t = Trainer::new(cfg.clone(), mods)?;
            t.iterate()?; // warm-up
            let (mut wall, mut n) = (0.0, 0usize);
            let c0 = cpu_seconds();
            for _ in 0..iters {
                let r = t.iterate()?;
                wall += r.rollout_s + r.update_s;
                n += r.samples;
            }
            let per_cpu = n as f64 / (cpu_seconds() - c0).max(1e-9);
            let rel =
                if with { format!(" ({:+.1}% vs without)", 100.0 * (per_cpu / base - 1.0)) } else { String::new() };
            if !with {
                base = per_cpu;
            }
            println!(
                "round {round} modules {lens:?}: {:.0} env steps/s wall, {per_cpu:.0} env steps per CPU-second{rel}",
                n as f64 / wall
            );
        }
    }
    println!(
        "psil_batch_size {} / fal_batch_size {} per minibatch step; minibatch {}, rollout {}, epochs {}",
        cfg.psil_batch_size,
        cfg.fal_batch_size,
        cfg.minibatch_size,
        cfg.batch_size(),
        cfg.epochs
    );
    Ok(())
}

/// Save and load the experience file (`rl::experience_state`) of `configs/dfps.toml`'s modules, each buffer
/// filled to `capacity` samples with random trajectories: file size, seconds, and peak memory of the load.
fn experience(args: &[String]) -> Result<(), Box<dyn std::error::Error>> {
    let capacity: usize = args.first().and_then(|a| a.parse().ok()).unwrap_or(1_000_000);
    let dir = args.get(1).map_or_else(std::env::temp_dir, std::path::PathBuf::from);
    let path = dir.join(dfps_nav::rl::experience_state::FILE);
    let sets = [
        format!("psil_buffer_size={capacity}"),
        format!("fal_buffer_size={capacity}"),
        "num_envs=2".to_string(),
        "rollout_len=8".to_string(),
        "minibatch_size=16".to_string(),
    ];
    let cfg = TrainConfig::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/dfps.toml"), &sets)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let pool: Vec<Trajectory> = (0..16)
        .map(|k| random_trajectory(&mut rng, 500, if k % 2 == 0 { Outcome::Success } else { Outcome::Collision }))
        .collect();
    let mut mods = experience_modules(&cfg)?;
    let mut k = 0;
    while mods.iter().any(|m| m.len() < capacity) {
        mods.iter_mut().for_each(|m| m.on_trajectory(&pool[k % pool.len()]));
        k += 1;
    }
    let held: Vec<(&str, usize)> = mods.iter().map(|m| (m.name(), m.len())).collect();
    let t = Trainer::new(cfg.clone(), mods)?;
    let start = Instant::now();
    let bytes = t.save_experience(&path)?;
    let save_s = start.elapsed().as_secs_f64();
    let file_bytes = std::fs::metadata(&path)?.len();
    drop(t);
    let (hwm_before, _) = memory();
    let mut fresh = Trainer::new(cfg.clone(), experience_modules(&cfg)?)?;
    let start = Instant::now();
    fresh.load_experience(&path)?;
    let load_s = start.elapsed().as_secs_f64();
    let (hwm_after, rss) = memory();
    let back: Vec<(&str, usize)> = fresh.modules.iter().map(|m| (m.name(), m.len())).collect();
    assert_eq!(held, back);
    println!(
        "buffers {held:?}: {:.3} GB of samples, file {:.3} GB at {}",
        bytes as f64 / 1e9,
        file_bytes as f64 / 1e9,
        path.display()
    );
    println!(
        "save {save_s:.2} s ({:.0} MB/s), load {load_s:.2} s ({:.0} MB/s)",
        file_bytes as f64 / 1e6 / save_s,
        file_bytes as f64 / 1e6 / load_s
    );
    println!(
        "peak RSS before load {:.3} GiB, after {:.3} GiB (current {:.3} GiB)",
        gib(hwm_before),
        gib(hwm_after),
        gib(rss)
    );
    std::fs::remove_file(&path)?;
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("overhead") {
        return overhead(&args[1..]);
    }
    if args.first().map(String::as_str) == Some("experience") {
        return experience(&args[1..]);
    }
    let capacity: usize = match args.first() {
        Some(a) => a.parse().map_err(|_| format!("capacity must be a positive integer, got {a:?}"))?,
        None => 20_000_000,
    };
    let batch = 60_000;
    let contract = ObservationContract::default();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let (hwm0, _) = memory();

    // A pool of trajectories, cycled: content does not matter for memory, every stored byte is written.
    let pool_s: Vec<Trajectory> =
        (0..16).map(|k| random_trajectory(&mut rng, 300 + 37 * k, Outcome::Success)).collect();
    let pool_f: Vec<Trajectory> =
        (0..16).map(|k| random_trajectory(&mut rng, 300 + 37 * k, Outcome::Collision)).collect();
    let (hwm_pool, _) = memory();

    let psil_cfg = PsilConfig { capacity, batch_size: batch, ..Default::default() };
    let fal_cfg = FalConfig { capacity, batch_size: batch, ..Default::default() };
    let mut psil = PsilBuffer::new(psil_cfg, &contract)?;
    let mut fal = FalBuffer::new(fal_cfg, &contract)?;

    let (t0, c0) = (Instant::now(), cpu_seconds());
    let mut k = 0;
    while psil.store().total_pushed() < capacity as u64 {
        psil.add_trajectory(&pool_s[k % pool_s.len()])?;
        k += 1;
    }
    let (psil_fill, psil_fill_cpu) = (t0.elapsed().as_secs_f64(), cpu_seconds() - c0);
    let (t0, c0) = (Instant::now(), cpu_seconds());
    let (mut k, mut steps_in) = (0, 0u64);
    while fal.store().total_pushed() < capacity as u64 {
        let tr = &pool_f[k % pool_f.len()];
        fal.add_trajectory(tr)?;
        steps_in += tr.len() as u64;
        k += 1;
    }
    let (fal_fill, fal_fill_cpu) = (t0.elapsed().as_secs_f64(), cpu_seconds() - c0);
    let (hwm_full, rss_full) = memory();

    // Draw the paper's per-iteration batches (6×10⁴ from each) and time them, dense ndarrays included.
    let reps = 10;
    let (t0, c0) = (Instant::now(), cpu_seconds());
    let mut check = 0.0f32;
    for _ in 0..reps {
        let b = psil.sample(batch, 0.7, &mut rng)?;
        check += b.weights.sum();
    }
    let psil_sample = t0.elapsed().as_secs_f64() / reps as f64;
    let psil_sample_cpu = (cpu_seconds() - c0) / reps as f64;
    let (t0, c0) = (Instant::now(), cpu_seconds());
    for _ in 0..reps {
        let b = fal.sample(batch, &mut rng)?;
        check += b.weights.sum();
    }
    let fal_sample = t0.elapsed().as_secs_f64() / reps as f64;
    let fal_sample_cpu = (cpu_seconds() - c0) / reps as f64;
    let (hwm_end, _) = memory();

    let psil_bps = psil.reserved_bytes() as f64 / capacity as f64;
    let fal_bps = fal.reserved_bytes() as f64 / capacity as f64;
    let f32_bps = ((OBS_DIM + 2 + 1) * 4) as f64;
    println!("capacity per buffer        {capacity}");
    println!(
        "B_PSIL  held {:>10}  bytes/sample {psil_bps:.2} (store {} + sum tree)",
        psil.len(),
        psil.store().bytes_per_sample()
    );
    println!("B_FAL   held {:>10}  bytes/sample {fal_bps:.2}", fal.len());
    println!(
        "f32 layout would be          bytes/sample {f32_bps:.0}  ({:.2} GB for both)",
        2.0 * f32_bps * capacity as f64 / 1e9
    );
    println!(
        "reserved by both buffers   {:.3} GB = {:.3} GiB",
        (psil.reserved_bytes() + fal.reserved_bytes()) as f64 / 1e9,
        gib((psil.reserved_bytes() + fal.reserved_bytes()) as u64)
    );
    println!("peak RSS before buffers    {:.3} GiB (after trajectory pool {:.3} GiB)", gib(hwm0), gib(hwm_pool));
    println!(
        "peak RSS after filling     {:.3} GB = {:.3} GiB (current {:.3} GiB)",
        hwm_full as f64 / 1e9,
        gib(hwm_full),
        gib(rss_full)
    );
    println!("peak RSS after sampling    {:.3} GB = {:.3} GiB", hwm_end as f64 / 1e9, gib(hwm_end));
    println!(
        "PSIL fill  {psil_fill:.1} s wall, {psil_fill_cpu:.1} s CPU  ({:.2} M samples/s of CPU)",
        capacity as f64 / psil_fill_cpu.max(1e-9) / 1e6
    );
    println!(
        "FAL  fill  {fal_fill:.1} s wall, {fal_fill_cpu:.1} s CPU  ({:.2} M steps/s of CPU labelled, {:.1}% kept)",
        steps_in as f64 / fal_fill_cpu.max(1e-9) / 1e6,
        100.0 * capacity as f64 / steps_in as f64
    );
    println!(
        "sample {batch} from B_PSIL: {:.1} ms wall / {:.1} ms CPU   from B_FAL: {:.1} ms wall / {:.1} ms CPU   \
         (mean of {reps}, {} rayon threads; checksum {check:.1})",
        psil_sample * 1e3,
        psil_sample_cpu * 1e3,
        fal_sample * 1e3,
        fal_sample_cpu * 1e3,
        rayon::current_num_threads()
    );
    Ok(())
}
