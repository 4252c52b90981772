//! The robot clock as the planner sees it in the stamps of `robot/state`: newer states are planned from, a
//! jump back (a controller reboot, a restarted sim) is a reset the planner carries on from, and a single state
//! stamped far in the future is set aside until the next states confirm its clock. States from before a reset
//! that arrive late (delayed in transport) are set aside too: they never take the clock back to theirs. Plain
//! logic, the wall time passed in.

/// What a state's stamp means to the planner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StampVerdict {
    /// Newer than every state so far, on the same clock: plan from it.
    Newer,
    /// Not newer than the newest state (a repeat, or a small step back): nothing new to plan from.
    Repeat,
    /// Further ahead than the clock can have moved: set aside until confirmed (a clock fault). Also a late
    /// state of the clock before the last reset, on either side of the new one: set aside, never confirmed.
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
    /// The last reset: the old clock's newest stamp and the new clock's first, ns.
    last_reset: Option<(u64, u64)>,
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
            last_reset: None,
        }
    }

    /// Judges the state stamped `stamp_ns`, received at wall time `wall_ns`.
    ///
    /// For `max_jump_s` of the new clock after a reset, a state stamped within `max_jump_s` before the old
    /// clock's newest stamp that lies off the new clock (behind it by more than `reset_s`, or ahead by more than
    /// the jump allowance) is a late state of the old clock: [`StampVerdict::Future`], counting towards no
    /// confirmation. A clock that really goes on (after one bogus stamp) passes the old clock's newest stamp
    /// at once and is judged as before.
    pub fn observe(&mut self, stamp_ns: u64, wall_ns: u64) -> StampVerdict {
        let Some((newest, newest_wall)) = self.newest else {
            self.newest = Some((stamp_ns, wall_ns));
            return StampVerdict::Newer;
        };
        let allowance = self.jump_ns.saturating_add(wall_ns.saturating_sub(newest_wall));
        let off_clock =
            stamp_ns.saturating_add(self.reset_ns) < newest || stamp_ns > newest.saturating_add(allowance);
        if off_clock
            && let Some((old, new)) = self.last_reset
            && newest <= new.saturating_add(self.jump_ns)
            && stamp_ns <= old
            && stamp_ns.saturating_add(self.jump_ns) >= old
        {
            return StampVerdict::Future;
        }
        if stamp_ns.saturating_add(self.reset_ns) < newest {
            self.last_reset = Some((newest, stamp_ns));
            self.newest = Some((stamp_ns, wall_ns));
            self.pending = None;
            return StampVerdict::Reset;
        }
        if stamp_ns <= newest {
            return StampVerdict::Repeat;
        }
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
            self.last_reset = Some((newest, stamp_ns));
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

    #[test]
    fn late_states_from_before_a_reset_do_not_take_the_clock_back() {
        let mut g = ClockGuard::new(0.02, 0.5, 3);
        assert_eq!(g.observe(1_000 * MS, 0), StampVerdict::Newer);
        assert_eq!(g.observe(1_001 * MS, MS), StampVerdict::Newer);
        // The sim restarts near zero; three states from before it arrive late (delayed on the link): set
        // aside, not a clock "jumped ahead" to theirs.
        assert_eq!(g.observe(MS, 10 * MS), StampVerdict::Reset);
        assert_eq!(g.observe(2 * MS, 11 * MS), StampVerdict::Newer);
        for k in 0..3 {
            assert_eq!(
                g.observe((999 + k) * MS, (12 + k) * MS),
                StampVerdict::Future,
                "{k}"
            );
        }
        assert_eq!(g.observe(3 * MS, 16 * MS), StampVerdict::Newer);
        // A confirmed jump ahead, then a late state from before it: no jump back to its clock.
        for k in 0..3 {
            g.observe((5_000_000 + k) * MS, (17 + k) * MS);
        }
        assert_eq!(g.observe(5_000_003 * MS, 20 * MS), StampVerdict::Newer);
        assert_eq!(g.observe(2 * MS, 21 * MS), StampVerdict::Future);
        assert_eq!(g.observe(5_000_004 * MS, 22 * MS), StampVerdict::Newer);
    }

    #[test]
    fn a_clock_that_goes_on_after_one_bogus_stamp_is_taken_again() {
        let mut g = ClockGuard::new(0.02, 0.5, 3);
        assert_eq!(g.observe(1_000 * MS, 0), StampVerdict::Newer);
        // One state stamped near zero (a bogus stamp): a reset; the clock goes on past its old newest stamp
        // and is confirmed by three states.
        assert_eq!(g.observe(MS, MS), StampVerdict::Reset);
        assert_eq!(g.observe(1_001 * MS, 2 * MS), StampVerdict::Future);
        assert_eq!(g.observe(1_002 * MS, 3 * MS), StampVerdict::Future);
        assert_eq!(g.observe(1_003 * MS, 4 * MS), StampVerdict::Reset);
        assert_eq!(g.observe(1_004 * MS, 5 * MS), StampVerdict::Newer);
    }
}
