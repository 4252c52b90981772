//! The robot clock as the planner sees it in the stamps of `robot/state`: newer states are planned from, a
//! jump back (a controller reboot, a restarted sim) is a reset the planner carries on from, and a single state
//! stamped far in the future is set aside until the next states confirm its clock. Plain logic, the wall time
//! passed in.

/// What a state's stamp means to the planner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StampVerdict {
    /// Newer than every state so far, on the same clock: plan from it.
    Newer,
    /// Not newer than the newest state (a repeat, or a small step back): nothing new to plan from.
    Repeat,
    /// Further ahead than the clock can have moved: set aside until confirmed (a clock fault).
    Future,
    /// The robot clock restarted (a jump back, or a jump ahead the next states confirmed): drop the warm start,
    /// the latency estimate and the last plan, and plan from this state on the new clock.
    Reset,
}

/// Tracks the newest stamp and judges each new one ([`ClockGuard::observe`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockGuard {
    reset_ns: u64,
    jump_ns: u64,
    confirm: u32,
    newest: Option<(u64, u64)>,
    pending: Option<(u64, u32)>,
}

impl ClockGuard {
    /// A guard for which a stamp more than `reset_s` before the newest is a reset, and one more than
    /// `max_jump_s` (plus the wall time since the newest state) after it is in the future unless `confirm`
    /// states in a row follow on its clock.
    pub fn new(reset_s: f64, max_jump_s: f64, confirm: u32) -> Self {
        Self {
            reset_ns: (reset_s.max(0.0) * 1e9) as u64,
            jump_ns: (max_jump_s.max(0.0) * 1e9) as u64,
            confirm: confirm.max(1),
            newest: None,
            pending: None,
        }
    }

    /// Judges the state stamped `stamp_ns`, received at wall time `wall_ns`.
    pub fn observe(&mut self, stamp_ns: u64, wall_ns: u64) -> StampVerdict {
        let Some((newest, newest_wall)) = self.newest else {
            self.newest = Some((stamp_ns, wall_ns));
            return StampVerdict::Newer;
        };
        if stamp_ns.saturating_add(self.reset_ns) < newest {
            self.newest = Some((stamp_ns, wall_ns));
            self.pending = None;
            return StampVerdict::Reset;
        }
        if stamp_ns <= newest {
            return StampVerdict::Repeat;
        }
        let allowance = self.jump_ns.saturating_add(wall_ns.saturating_sub(newest_wall));
        if stamp_ns <= newest.saturating_add(allowance) {
            self.newest = Some((stamp_ns, wall_ns));
            self.pending = None;
            return StampVerdict::Newer;
        }
        let count = match self.pending {
            Some((last, n)) if stamp_ns >= last && stamp_ns <= last.saturating_add(self.jump_ns) => n + 1,
            _ => 1,
        };
        if count >= self.confirm {
            self.newest = Some((stamp_ns, wall_ns));
            self.pending = None;
            StampVerdict::Reset
        } else {
            self.pending = Some((stamp_ns, count));
            StampVerdict::Future
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_jump_back_is_a_reset_and_the_new_clock_goes_on() {
        let mut g = ClockGuard::new(0.02, 0.5, 3);
        assert_eq!(g.observe(10_000 * MS, 0), StampVerdict::Newer);
        assert_eq!(g.observe(10_001 * MS, MS), StampVerdict::Newer);
        assert_eq!(g.observe(10_001 * MS, 2 * MS), StampVerdict::Repeat);
        // A small step back is no reset.
        assert_eq!(g.observe(9_995 * MS, 3 * MS), StampVerdict::Repeat);
        // `docker-compose restart sim`: the clock starts again near zero.
        assert_eq!(g.observe(MS, 4 * MS), StampVerdict::Reset);
        assert_eq!(g.observe(2 * MS, 5 * MS), StampVerdict::Newer);
        assert_eq!(g.observe(3 * MS, 6 * MS), StampVerdict::Newer);
    }

    #[test]
    fn one_far_future_stamp_is_set_aside_and_a_confirmed_one_is_a_reset() {
        let mut g = ClockGuard::new(0.02, 0.5, 3);
        assert_eq!(g.observe(1_000 * MS, 0), StampVerdict::Newer);
        assert_eq!(g.observe(1_000_000 * MS, MS), StampVerdict::Future);
        // The next states are on the old clock: planning carries on.
        assert_eq!(g.observe(1_002 * MS, 2 * MS), StampVerdict::Newer);
        assert_eq!(g.observe(1_003 * MS, 3 * MS), StampVerdict::Newer);
        // A clock that really jumped ahead: confirmed by three states in a row.
        assert_eq!(g.observe(5_000_000 * MS, 4 * MS), StampVerdict::Future);
        assert_eq!(g.observe(5_000_001 * MS, 5 * MS), StampVerdict::Future);
        assert_eq!(g.observe(5_000_002 * MS, 6 * MS), StampVerdict::Reset);
        assert_eq!(g.observe(5_000_003 * MS, 7 * MS), StampVerdict::Newer);
        // A long wall-clock gap allows the robot clock to have moved as far.
        assert_eq!(g.observe(5_002_003 * MS, 2_007 * MS), StampVerdict::Newer);
    }
}
