//! The control loop's periodic tick.
//!
//! On Linux the tick is a kernel `timerfd` (CLOCK_MONOTONIC, periodic) registered with the tokio
//! reactor, so the node's thread wakes exactly once per period, at the kernel timer's precision.
//! `tokio::time::interval` is the fallback elsewhere; it costs two wake-ups per 100 ms period (tokio's
//! hierarchical timer wheel holds a 100 ms deadline in a 64 ms slot and wakes once to move it to the
//! 1 ms level) and rounds deadlines to the millisecond. At 10 Hz those wake-ups, not the control step,
//! were most of the node's CPU time (`docs/performance.md`, "Node").
//!
//! Missed ticks are skipped, not bunched: a late wake-up runs one step and reports how many periods
//! it covered.

use std::time::Duration;

/// A periodic tick with skip-on-miss semantics.
pub struct Ticker {
    inner: Inner,
    period: Duration,
}

enum Inner {
    #[cfg(any(target_os = "linux", target_os = "android"))]
    TimerFd(tokio::io::unix::AsyncFd<KernelTimer>),
    Interval(tokio::time::Interval),
}

impl Ticker {
    /// A ticker with the given period whose first tick is one period from now. Must be called inside a
    /// tokio runtime with its IO and time drivers enabled.
    pub fn new(period: Duration) -> Ticker {
        #[cfg(any(target_os = "linux", target_os = "android"))]
        match timerfd(period) {
            Ok(fd) => return Ticker { inner: Inner::TimerFd(fd), period },
            Err(e) => log::warn!("cannot use a timerfd for the control tick ({e}); using tokio's timer"),
        }
        Ticker::with_tokio_timer(period)
    }

    /// A ticker on `tokio::time::interval` (the portable fallback; also used by tests).
    pub fn with_tokio_timer(period: Duration) -> Ticker {
        Ticker { inner: tokio_interval(period), period }
    }

    /// Whether this ticker is the kernel timer (for logs and the benchmark).
    pub fn is_timerfd(&self) -> bool {
        !matches!(self.inner, Inner::Interval(_))
    }

    /// Wait for the next tick. Returns how many periods elapsed since the previous one (1 unless the
    /// thread was held up; the missed ones are skipped).
    pub async fn tick(&mut self) -> u64 {
        match &mut self.inner {
            #[cfg(any(target_os = "linux", target_os = "android"))]
            Inner::TimerFd(fd) => loop {
                let mut guard = match fd.readable().await {
                    Ok(g) => g,
                    Err(e) => {
                        // The reactor is gone (runtime shutting down); fall back rather than spin.
                        log::warn!("control tick: timerfd wait failed ({e}); using tokio's timer");
                        self.inner = tokio_interval(self.period);
                        return 1;
                    }
                };
                let mut buf = [0u8; 8];
                match nix::unistd::read(&guard.get_inner().0, &mut buf) {
                    Ok(8) => return u64::from_ne_bytes(buf).max(1),
                    Ok(_) | Err(nix::errno::Errno::EAGAIN) | Err(nix::errno::Errno::EINTR) => {
                        guard.clear_ready();
                    }
                    Err(e) => {
                        log::warn!("control tick: reading the timerfd failed ({e}); using tokio's timer");
                        self.inner = tokio_interval(self.period);
                        return 1;
                    }
                }
            },
            Inner::Interval(iv) => {
                let before = tokio::time::Instant::now();
                let at = iv.tick().await;
                let period = iv.period().as_secs_f64();
                1 + (before.saturating_duration_since(at).as_secs_f64() / period) as u64
            }
        }
    }
}

/// `tokio::time::interval` with the ticker's semantics: first tick one period from now, missed ticks skipped.
fn tokio_interval(period: Duration) -> Inner {
    let mut iv = tokio::time::interval_at(tokio::time::Instant::now() + period, period);
    iv.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    Inner::Interval(iv)
}

#[cfg(any(target_os = "linux", target_os = "android"))]
fn timerfd(period: Duration) -> std::io::Result<tokio::io::unix::AsyncFd<KernelTimer>> {
    use nix::sys::time::TimeSpec;
    use nix::sys::timerfd::{ClockId, Expiration, TimerFd, TimerFlags, TimerSetTimeFlags};
    let fd = TimerFd::new(ClockId::CLOCK_MONOTONIC, TimerFlags::TFD_NONBLOCK | TimerFlags::TFD_CLOEXEC)?;
    fd.set(Expiration::Interval(TimeSpec::from_duration(period)), TimerSetTimeFlags::empty())?;
    // SAFETY: `KernelTimer` owns the timer's `OwnedFd` and hands out only that descriptor, which stays open
    // until the `AsyncFd` (and the `KernelTimer` inside it) is dropped.
    unsafe { tokio::io::unix::AsyncFd::register_with_interest(KernelTimer(fd), tokio::io::Interest::READABLE) }
        .map_err(|e| e.into_parts().1)
}

/// nix's `TimerFd` as tokio's `AsyncFd` wants it (`AsRawFd`).
#[cfg(any(target_os = "linux", target_os = "android"))]
struct KernelTimer(nix::sys::timerfd::TimerFd);

#[cfg(any(target_os = "linux", target_os = "android"))]
impl std::os::fd::AsRawFd for KernelTimer {
    fn as_raw_fd(&self) -> std::os::fd::RawFd {
        use std::os::fd::AsFd;
        self.0.as_fd().as_raw_fd()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    fn run<F: std::future::Future>(f: F) -> F::Output {
        tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap().block_on(f)
    }

    #[test]
    fn ticks_at_the_period_and_uses_the_kernel_timer_on_linux() {
        run(async {
            let mut t = Ticker::new(Duration::from_millis(20));
            assert_eq!(t.is_timerfd(), cfg!(any(target_os = "linux", target_os = "android")));
            let t0 = Instant::now();
            for _ in 0..5 {
                t.tick().await;
            }
            let el = t0.elapsed();
            // Five periods of 20 ms; generous upper bound for a loaded CI machine.
            assert!(el >= Duration::from_millis(95), "5 ticks took {el:?}");
            assert!(el < Duration::from_millis(2000), "5 ticks took {el:?}");
        });
    }

    #[test]
    fn a_late_wakeup_reports_the_skipped_periods_and_does_not_bunch() {
        run(async {
            for fd in [true, false] {
                let mut t = if fd {
                    Ticker::new(Duration::from_millis(20))
                } else {
                    Ticker::with_tokio_timer(Duration::from_millis(20))
                };
                t.tick().await;
                let stalled = Instant::now();
                // Hold the thread for five and a half periods.
                std::thread::sleep(Duration::from_millis(110));
                let n = t.tick().await;
                let periods = stalled.elapsed().as_secs_f64() / 0.020;
                assert!(
                    n >= 4 && n as f64 <= periods + 1.0,
                    "timerfd={fd}: a stall of {periods:.1} periods reported {n} elapsed"
                );
                // Missed ticks are not replayed: the next five take about five periods, not none.
                let t0 = Instant::now();
                for _ in 0..5 {
                    t.tick().await;
                }
                let el = t0.elapsed();
                assert!(el >= Duration::from_millis(75), "timerfd={fd}: ticks bunched, 5 took {el:?}");
            }
        });
    }
}
