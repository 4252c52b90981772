//! Real-time pacing: run a lockstep loop at a fixed period against a passed-in wall clock.
//!
//! ```
//! use std::time::Duration;
//! use comanip_sim::{MonotonicClock, Pacer};
//! let mut pacer = Pacer::new(MonotonicClock::new(), Duration::from_millis(1));
//! for _ in 0..3 {
//!     let tick = pacer.wait();
//!     assert!(tick.index < 3);
//! }
//! ```

use std::time::{Duration, Instant};

/// A wall clock: time since its own epoch, and a way to wait for a time.
pub trait Clock {
    /// Time since the clock's epoch.
    fn now(&self) -> Duration;
    /// Blocks until `now() >= deadline` (returns at once if already past).
    fn sleep_until(&self, deadline: Duration);
}

/// The monotonic OS clock, epoch at construction.
#[derive(Debug, Clone, Copy)]
pub struct MonotonicClock {
    epoch: Instant,
}

impl MonotonicClock {
    /// A clock whose epoch is now.
    pub fn new() -> Self {
        Self {
            epoch: Instant::now(),
        }
    }
}

impl Default for MonotonicClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for MonotonicClock {
    fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    fn sleep_until(&self, deadline: Duration) {
        // Sleep most of the way, then spin the last 200 us: OS sleeps overshoot by 50-100 us.
        const SPIN: Duration = Duration::from_micros(200);
        loop {
            let now = self.now();
            if now >= deadline {
                return;
            }
            let left = deadline - now;
            if left > SPIN {
                std::thread::sleep(left - SPIN);
            } else {
                std::hint::spin_loop();
            }
        }
    }
}

/// One paced tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Tick number, from 0.
    pub index: u64,
    /// How late the loop woke up relative to the tick's deadline.
    pub late: Duration,
    /// Ticks so far that were more than one period late (the schedule was then restarted).
    pub overruns: u64,
}

/// Sleep-until loop at a fixed period. When the loop falls more than one period behind, the
/// schedule restarts from now instead of bursting to catch up (and counts an overrun).
#[derive(Debug, Clone)]
pub struct Pacer<C: Clock> {
    clock: C,
    period: Duration,
    next: Duration,
    index: u64,
    overruns: u64,
}

impl<C: Clock> Pacer<C> {
    /// A pacer whose first tick is due one period from now.
    pub fn new(clock: C, period: Duration) -> Self {
        let next = clock.now() + period;
        Self {
            clock,
            period,
            next,
            index: 0,
            overruns: 0,
        }
    }

    /// The clock.
    pub fn clock(&self) -> &C {
        &self.clock
    }

    /// Waits for the next tick.
    pub fn wait(&mut self) -> Tick {
        self.clock.sleep_until(self.next);
        let now = self.clock.now();
        let late = now.saturating_sub(self.next);
        let tick = Tick {
            index: self.index,
            late,
            overruns: self.overruns,
        };
        self.index += 1;
        if late > self.period {
            self.overruns += 1;
            self.next = now + self.period;
        } else {
            self.next += self.period;
        }
        tick
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    /// A fake clock that jumps to the deadline when asked to sleep.
    struct FakeClock(Cell<Duration>);

    impl Clock for FakeClock {
        fn now(&self) -> Duration {
            self.0.get()
        }
        fn sleep_until(&self, deadline: Duration) {
            if deadline > self.0.get() {
                self.0.set(deadline);
            }
        }
    }

    #[test]
    fn pacer_keeps_period_and_restarts_after_overrun() {
        let ms = Duration::from_millis(1);
        let mut p = Pacer::new(FakeClock(Cell::new(Duration::ZERO)), ms);
        assert_eq!(p.wait().late, Duration::ZERO);
        assert_eq!(p.clock().now(), ms);
        p.wait();
        assert_eq!(p.clock().now(), 2 * ms);
        // The loop body takes 5 ms once.
        p.clock().0.set(p.clock().now() + 5 * ms);
        let t = p.wait();
        assert_eq!(t.late, 4 * ms);
        let t = p.wait();
        assert_eq!(t.overruns, 1);
        assert_eq!(p.clock().now(), 8 * ms);
    }
}
