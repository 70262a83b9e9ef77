//! Notices when RustDDS's own threads have ended, so that the node can rebuild its participant.
//!
//! RustDDS 0.15's event loop and discovery threads end for good when `epoll_wait` returns EINTR.
//! [`super::dds_env`] builds every participant with the asynchronous signals blocked, which keeps signal
//! handlers (the node's own Ctrl-C) away from those threads, but no mask can stop the kernel from
//! interrupting a process that is stopped and continued: Ctrl-Z then `fg`, `kill -STOP` then `-CONT`, a
//! debugger or `strace` attaching, a system suspend. The participant then neither sends nor receives, and
//! nothing in RustDDS's API says so: the node would go on ticking, deaf and mute, while the base keeps
//! its last command or times out.
//!
//! So the node records which threads its participant started (thread ids from `/proc/self/task`, taken
//! around the participant's creation) and checks now and then that they still run. Linux only (where
//! `/proc` is); elsewhere there is no watch.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// How often [`DdsWatch::check`] looks at the threads: two file reads per thread, so cheap; the delay
/// from a dead participant to a rebuilt one is at most this plus the rebuild.
pub const WATCH_PERIOD: Duration = Duration::from_millis(500);

/// RustDDS's thread names, as the kernel keeps them (15 bytes): the event loop
/// ("RustDDS Participant N event loop") and discovery ("RustDDS discovery thread").
const EVENT_LOOP: &str = "RustDDS Partici";
const DISCOVERY: &str = "RustDDS discove";

/// The threads of one participant, and when they were last checked.
#[derive(Debug)]
pub struct DdsWatch {
    /// Thread id → name, as recorded after the participant was built.
    threads: BTreeMap<u32, String>,
    last_check: Instant,
}

impl DdsWatch {
    /// Run `build`, which creates one DDS participant, and watch the RustDDS threads that started
    /// meanwhile. No watch without `/proc`, or when the new threads are not exactly one event loop and one
    /// discovery thread (another participant built at the same moment on another thread, as tests do,
    /// would make them ambiguous).
    pub fn around<T>(build: impl FnOnce() -> T) -> (T, Option<DdsWatch>) {
        let before = rustdds_threads();
        let out = build();
        let (Some(before), Some(after)) = (before, rustdds_threads()) else { return (out, None) };
        let new: BTreeMap<u32, String> = after.into_iter().filter(|(tid, _)| !before.contains_key(tid)).collect();
        let count = |name| named(&new, name);
        let watch = (new.len() == 2 && count(EVENT_LOOP) == 1 && count(DISCOVERY) == 1)
            .then(|| DdsWatch { threads: new, last_check: Instant::now() });
        (out, watch)
    }

    /// What the watched threads that have ended are (see [`DdsWatch::dead`]), when [`WATCH_PERIOD`] has passed since the last
    /// look (`None` before that, and while all of them run).
    pub fn check(&mut self, now: Instant) -> Option<Vec<String>> {
        if now.duration_since(self.last_check) < WATCH_PERIOD {
            return None;
        }
        self.last_check = now;
        let dead = self.dead();
        (!dead.is_empty()).then_some(dead)
    }

    /// What the watched threads that have ended are ("event loop thread", "discovery thread"); a thread id
    /// now naming another thread counts as ended.
    pub fn dead(&self) -> Vec<String> {
        self.threads
            .iter()
            .filter(|(tid, name)| thread_name(**tid).as_deref() != Some(name.as_str()))
            .map(|(_, name)| if name == EVENT_LOOP { "event loop thread" } else { "discovery thread" }.to_string())
            .collect()
    }
}

/// Waits up to `timeout` until this process runs at least `n` participants' RustDDS threads (an event loop and
/// a discovery thread each); whether it does. A caller that builds a second participant beside one another
/// thread is building waits here first, so that [`DdsWatch::around`] can tell the two apart (`dfps-nav demo`:
/// the node and the sim-robot). `false` at once without `/proc`, and as soon as `gave_up()` says so (the
/// thread that was to build them has ended).
pub fn wait_for_participants(n: usize, timeout: Duration, gave_up: impl Fn() -> bool) -> bool {
    let end = Instant::now() + timeout;
    loop {
        let Some(threads) = rustdds_threads() else { return false };
        if named(&threads, EVENT_LOOP) >= n && named(&threads, DISCOVERY) >= n {
            return true;
        }
        if Instant::now() >= end || gave_up() {
            return false;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// How many of `threads` are called `name`.
fn named(threads: &BTreeMap<u32, String>, name: &str) -> usize {
    threads.values().filter(|t| t.as_str() == name).count()
}

/// The process's threads whose names start with "RustDDS", by thread id; `None` without `/proc`.
fn rustdds_threads() -> Option<BTreeMap<u32, String>> {
    let dir = std::fs::read_dir("/proc/self/task").ok()?;
    Some(
        dir.flatten()
            .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
            .filter_map(|tid| Some((tid, thread_name(tid)?)))
            .filter(|(_, name)| name.starts_with("RustDDS"))
            .collect(),
    )
}

/// The name of thread `tid` of this process (`None` once it has ended).
fn thread_name(tid: u32) -> Option<String> {
    let s = std::fs::read_to_string(format!("/proc/self/task/{tid}/comm")).ok()?;
    Some(s.trim_end_matches('\n').to_string())
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;
    use std::sync::mpsc;

    /// A thread named like RustDDS's that runs until its sender is dropped. Returns once the thread runs
    /// (a new thread names itself when it starts, as RustDDS's have when its `build()` returns).
    fn fake(name: &str) -> (mpsc::Sender<()>, std::thread::JoinHandle<()>) {
        let (tx, rx) = mpsc::channel::<()>();
        let (up_tx, up_rx) = mpsc::channel::<()>();
        let h = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || {
                up_tx.send(()).unwrap();
                while rx.recv().is_ok() {}
            })
            .unwrap();
        up_rx.recv().unwrap();
        (tx, h)
    }

    /// One test, not two: a test thread starting RustDDS-named threads at the same moment would make the
    /// other's new threads ambiguous.
    #[test]
    fn watches_one_participant_and_notices_its_thread_ending_at_the_check_period() {
        let (threads, watch) =
            DdsWatch::around(|| (fake("RustDDS Participant 0 event loop"), fake("RustDDS discovery thread")));
        let mut watch = watch.expect("one new event loop and one discovery thread: watched");
        let ((loop_tx, loop_h), (disc_tx, disc_h)) = threads;
        assert!(watch.dead().is_empty());
        let t0 = watch.last_check;
        assert_eq!(watch.check(t0 + WATCH_PERIOD), None, "all alive");
        drop(loop_tx);
        loop_h.join().unwrap();
        assert_eq!(watch.check(t0 + WATCH_PERIOD + Duration::from_millis(1)), None, "not due yet");
        assert_eq!(watch.check(t0 + 2 * WATCH_PERIOD), Some(vec!["event loop thread".to_string()]));
        drop(disc_tx);
        disc_h.join().unwrap();
        assert_eq!(watch.dead().len(), 2);

        let (lone, watch) = DdsWatch::around(|| fake("RustDDS Participant 1 event loop"));
        assert!(watch.is_none(), "a lone event loop thread is not one participant");
        drop(lone.0);
        lone.1.join().unwrap();
        assert!(DdsWatch::around(|| ()).1.is_none(), "no thread started");

        // Waiting for a participant another thread builds. (Not "none yet" first: other unit tests may run
        // real participants in this process meanwhile.)
        let building = std::thread::spawn(|| {
            std::thread::sleep(Duration::from_millis(50));
            (fake("RustDDS Participant 2 event loop"), fake("RustDDS discovery thread"))
        });
        assert!(wait_for_participants(1, Duration::from_secs(10), || false));
        let ((a, ah), (b, bh)) = building.join().unwrap();
        drop((a, b));
        ah.join().unwrap();
        bh.join().unwrap();
        // The builder ended without building: the wait ends then, not at its timeout.
        let t = Instant::now();
        assert!(!wait_for_participants(1000, Duration::from_secs(30), || true));
        assert!(t.elapsed() < Duration::from_secs(10), "gave_up did not end the wait");
    }
}
