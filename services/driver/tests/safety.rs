//! The driver core's clock and force safety: stamps ahead of the robot clock, the wall-clock watchdogs, clock
//! resets, one state stamped far in the future, the force limits by body region (compliant, stop) and the
//! protective stop's latch and release.
//!
//! And its return to MPC once fresh, valid plans on its clock arrive, after every fault that stops them: a
//! clock reset with plans and states from before it still in transport, a state stamped in the future offered
//! with a plan, a burst of late and reordered plans, and a protective stop under the brief input faults of a
//! loaded machine. Plans from before a reset are never rendered. Each [`Rig::step`] offers the plan first, with
//! the stamp of the state it then ticks, as the node does.

mod common;

use comanip_driver::{Config, Driver, InputWatch, PlanBuffer, RejectReason, StateInput, WrenchInput, fault};
use comanip_protocol::msgs::{DriverMode, ImpedancePlan};

use common::test_plan;

const MS: u64 = 1_000_000;
/// Plan ids of the planner before a reset start here; the new clock's count from 1.
const OLD_IDS: u64 = 1_000_000;

fn plan(id: u64, stamp_ns: u64) -> ImpedancePlan {
    test_plan(id, stamp_ns, 3)
}

struct Rig {
    driver: Driver,
    config: Config,
    spare: Box<PlanBuffer>,
    t: u64,
    position: [f64; 3],
    velocity: [f64; 3],
    /// Plan ids rendered (mode MPC) by [`Rig::step`], in tick order.
    rendered: Vec<u64>,
}

impl Rig {
    fn new(config: Config) -> Self {
        Self {
            driver: Driver::new(&config),
            config,
            spare: PlanBuffer::boxed(),
            t: 1_000 * MS,
            position: [0.7, 0.0, 0.5],
            velocity: [0.0; 3],
            rendered: Vec::new(),
        }
    }

    fn plan(&mut self, stamp: u64) -> Result<(), comanip_driver::RejectReason> {
        self.spare.load(&test_plan(stamp, stamp, 3), &self.config)?;
        self.driver.offer_plan(&mut self.spare, stamp)
    }

    /// Ticks the state stamped `stamp` (at the rig's pose and velocity) with `wrench`; the rig follows the
    /// command.
    fn tick_state(&mut self, stamp: u64, wrench: Option<WrenchInput>, watch: &InputWatch) {
        let state = StateInput {
            stamp_ns: stamp,
            position: self.position,
            orientation: [0.0, 0.0, 0.0, 1.0],
            linear_velocity: self.velocity,
            angular_velocity: [0.0; 3],
        };
        let c = self
            .driver
            .tick_watched(&state, wrench.as_ref(), watch)
            .expect("valid state");
        self.position = c.position;
        self.velocity = c.linear_velocity;
    }

    /// One tick at state stamp `stamp` with a wrench `fx` along x stamped `wrench_stamp`.
    fn tick_at(&mut self, stamp: u64, wrench_stamp: u64, fx: f64, watch: &InputWatch) -> DriverMode {
        let w = WrenchInput {
            stamp_ns: wrench_stamp,
            wrench: [fx, 0.0, 0.0, 0.0, 0.0, 0.0],
        };
        self.tick_state(stamp, Some(w), watch);
        self.driver.mode()
    }

    /// `n` ticks of 1 ms with plans every 10 ms, the wrench `fx` stamped `ahead_ns` after the state.
    fn run(&mut self, n: usize, fx: f64, ahead_ns: u64) -> DriverMode {
        let mut mode = self.driver.mode();
        for _ in 0..n {
            self.t += MS;
            if self.t.is_multiple_of(10 * MS) {
                let _ = self.plan(self.t);
            }
            mode = self.tick_at(self.t, self.t + ahead_ns, fx, &InputWatch::NONE);
        }
        mode
    }

    /// One tick: the plan (if any) offered with the state's stamp, then the state stamped `stamp` with a 5 N
    /// wrench stamped `wrench_stamp` (`None`: no wrench this tick). The offer's outcome.
    fn step(
        &mut self,
        stamp: u64,
        wrench_stamp: Option<u64>,
        plan: Option<&ImpedancePlan>,
    ) -> Option<Result<(), RejectReason>> {
        let offered = plan.map(|p| {
            self.spare.load(p, &self.config)?;
            self.driver.offer_plan(&mut self.spare, stamp)
        });
        let wrench = wrench_stamp.map(|s| WrenchInput {
            stamp_ns: s,
            wrench: [5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        });
        self.tick_state(stamp, wrench, &InputWatch::NONE);
        let s = self.driver.snapshot();
        if s.mode == DriverMode::Mpc {
            self.rendered.push(s.active_plan_id);
        }
        offered
    }

    /// `n` ticks of 1 ms from `*t` on one clock, a fresh plan every 10 ms with ids from `*id`.
    fn run_on(&mut self, t: &mut u64, id: &mut u64, n: usize) -> DriverMode {
        for _ in 0..n {
            *t += MS;
            let p = t.is_multiple_of(10 * MS).then(|| {
                *id += 1;
                plan(*id, *t)
            });
            self.step(*t, Some(*t), p.as_ref());
        }
        self.driver.mode()
    }

    /// Offers `plan` with the stamp `stamp`, outside a tick (a second plan arriving before the next one).
    fn offer(&mut self, plan: &ImpedancePlan, stamp: u64) -> Result<(), RejectReason> {
        self.spare.load(plan, &self.config)?;
        self.driver.offer_plan(&mut self.spare, stamp)
    }

    fn mode(&self) -> DriverMode {
        self.driver.mode()
    }

    /// From `*t`: 0.3 s with sensing's last wrench (stamped `wrench`, `None`: no wrench at all): hold, then a
    /// protective stop.
    fn stop(&mut self, t: &mut u64, wrench: Option<u64>) {
        for _ in 0..300 {
            *t += MS;
            self.step(*t, wrench, None);
        }
        assert_eq!(self.mode(), DriverMode::Stopped);
    }
}

/// A driver with the default configuration that has rendered the plans of a clock starting at `t0` for 0.3 s
/// (ids from `id0`): the rig, the clock and the last plan id.
fn on_mpc(t0: u64, id0: u64) -> (Rig, u64, u64) {
    let mut rig = Rig::new(Config::default());
    let (mut t, mut id) = (t0, id0);
    assert_eq!(rig.run_on(&mut t, &mut id, 300), DriverMode::Mpc);
    (rig, t, id)
}

fn faults(rig: &Rig) -> u32 {
    rig.driver.snapshot().faults
}

#[test]
fn a_wrench_stamped_ahead_holds_then_stops_and_the_stop_releases_into_fallback() {
    let mut rig = Rig::new(Config::default());
    assert_eq!(rig.run(200, 5.0, 0), DriverMode::Mpc);
    // The F/T clock runs 50 ms ahead: never stale by its stamp, but a clock fault.
    assert_eq!(rig.run(1, 5.0, 50 * MS), DriverMode::Hold);
    assert_ne!(faults(&rig) & fault::WRENCH_STAMP_AHEAD, 0);
    assert_eq!(rig.run(150, 5.0, 50 * MS), DriverMode::Hold);
    // After timing.fault_stop_s (0.2 s) of hold: a protective stop, latched.
    assert_eq!(rig.run(60, 5.0, 50 * MS), DriverMode::Stopped);
    assert_ne!(faults(&rig) & fault::PROTECTIVE_STOP, 0);
    assert_eq!(rig.driver.snapshot().stops, 1);
    // The clocks agree again: still stopped until the inputs were healthy for stop_release_s (1 s).
    assert_eq!(rig.run(900, 5.0, 0), DriverMode::Stopped);
    assert_eq!(rig.velocity, [0.0; 3], "braked to rest and holding");
    let mut released = None;
    for k in 0..200 {
        if rig.run(1, 5.0, 0) != DriverMode::Stopped {
            released = Some(k);
            break;
        }
    }
    let k = released.expect("released");
    assert!(
        (90..=110).contains(&k),
        "released {k} ms after 900 ms of healthy inputs"
    );
    assert!(rig.driver.snapshot().plans_invalidated >= 1);
    // The next plan is accepted and rendered.
    assert_eq!(rig.run(20, 5.0, 0), DriverMode::Mpc);
}

#[test]
fn the_wall_clock_watchdog_holds_a_silent_wrench_whatever_the_stamps_say() {
    let mut rig = Rig::new(Config::default());
    rig.run(200, 5.0, 0);
    // The robot clock stalls (the same stamp again and again) and sensing is dead: no stamp shows it.
    let frozen = rig.t;
    let mut detected = None;
    for k in 1..100u32 {
        let watch = InputWatch {
            state_gap_s: Some(1e-3),
            wrench_age_s: Some(f64::from(k) * 1e-3),
            states_since_wrench: k + 1,
            plan_age_s: Some(1e-3),
        };
        rig.tick_at(frozen, frozen, 5.0, &watch);
        if faults(&rig) & fault::WRENCH_SILENT != 0 {
            detected = Some(k);
            break;
        }
        assert_eq!(rig.driver.mode(), DriverMode::Mpc, "{k}");
    }
    assert!(
        matches!(detected, Some(20 | 21)),
        "timing.wrench_silent_s = 20 ms: {detected:?}"
    );
    assert_eq!(rig.driver.mode(), DriverMode::Hold);
}

#[test]
fn a_silent_planner_on_the_wall_clock_drops_the_plan() {
    let mut rig = Rig::new(Config::default());
    rig.run(200, 5.0, 0);
    // The robot clock crawls (a plan stays valid on it) but no plan came for 0.6 s of wall time.
    let watch = InputWatch {
        state_gap_s: Some(1e-3),
        wrench_age_s: Some(0.0),
        states_since_wrench: 1,
        plan_age_s: Some(0.6),
    };
    let t = rig.t;
    rig.tick_at(t, t, 5.0, &watch);
    assert_ne!(faults(&rig) & fault::PLAN_SILENT, 0);
    assert_eq!(rig.driver.mode(), DriverMode::Fallback);
}

#[test]
fn one_far_future_state_does_not_move_the_clock_and_a_reset_carries_on() {
    let mut rig = Rig::new(Config::default());
    rig.run(200, 5.0, 0);
    let t = rig.t;
    // One state stamped 1000 s ahead.
    let mode = rig.tick_at(t + 1_000_000 * MS, t + 1_000_000 * MS, 5.0, &InputWatch::NONE);
    assert_eq!(mode, DriverMode::Hold);
    assert_ne!(faults(&rig) & fault::STATE_STAMP_FUTURE, 0);
    assert_eq!(rig.driver.snapshot().clock_resets, 0);
    // The next states are on the robot clock: the driver carries on with its plan.
    assert_eq!(rig.run(5, 5.0, 0), DriverMode::Mpc);
    assert_eq!(faults(&rig) & fault::STATE_STAMP_FUTURE, 0);
    // The robot clock restarts near zero (a controller reboot): every plan dropped, fallback, then the new
    // clock's plans are accepted.
    rig.t = MS;
    let t = rig.t;
    assert_eq!(rig.tick_at(t, t, 5.0, &InputWatch::NONE), DriverMode::Fallback);
    assert_ne!(faults(&rig) & fault::CLOCK_RESET, 0);
    let s = rig.driver.snapshot();
    assert_eq!(s.clock_resets, 1);
    assert!(s.plans_invalidated >= 1);
    assert_eq!(rig.run(20, 5.0, 0), DriverMode::Mpc);
    // A clock that really jumped ahead is confirmed by timing.clock_confirm_ticks (3) states and taken.
    let far = rig.t + 3_600_000 * MS;
    for k in 0..3u64 {
        rig.tick_at(far + k * MS, far + k * MS, 5.0, &InputWatch::NONE);
    }
    assert_eq!(rig.driver.snapshot().clock_resets, 2);
    rig.t = far + 2 * MS;
    assert_eq!(rig.run(20, 5.0, 0), DriverMode::Mpc);
}

#[test]
fn above_the_quasi_static_limit_the_robot_yields_and_backs_off() {
    let mut rig = Rig::new(Config::default());
    rig.run(200, 5.0, 0);
    // A 150 N push along +x (hand region: 140 N quasi-static).
    assert_eq!(rig.run(1, 150.0, 0), DriverMode::Compliant);
    let s = rig.driver.snapshot();
    assert_ne!(s.faults & fault::FORCE_QUASI_STATIC, 0);
    assert_eq!(s.force_reference, [0.0; 6]);
    assert_eq!(&s.mass[..3], &[5.0; 3]);
    assert_eq!(&s.damping[..3], &[200.0; 3]);
    assert_eq!(s.force_limit_events, 1);
    // It moves along the force, away from what pushes, up to the speed limit.
    rig.run(300, 150.0, 0);
    assert!((rig.velocity[0] - 0.25).abs() < 1e-9, "{:?}", rig.velocity);
    // The push ends: compliant until the force has stayed below 70 N for 0.2 s, then fallback (the plan that
    // led into the force is dropped) and the next plans.
    assert_eq!(rig.run(190, 10.0, 0), DriverMode::Compliant);
    let mut k = 0;
    while rig.run(1, 10.0, 0) == DriverMode::Compliant {
        k += 1;
        assert!(k < 30, "still compliant");
    }
    assert!(rig.driver.snapshot().plans_invalidated >= 1);
    assert_eq!(rig.run(30, 10.0, 0), DriverMode::Mpc);
}

#[test]
fn above_the_transient_limit_a_protective_stop_latches() {
    let mut rig = Rig::new(Config::default());
    rig.run(200, 5.0, 0);
    // 300 N for 10 ms: yielding while above the quasi-static limit, a stop latched.
    assert_eq!(rig.run(10, 300.0, 0), DriverMode::Compliant);
    let s = rig.driver.snapshot();
    assert_ne!(s.faults & fault::FORCE_TRANSIENT, 0);
    assert_ne!(s.faults & fault::PROTECTIVE_STOP, 0);
    assert_eq!(s.stops, 1);
    assert!(rig.velocity[0] > 0.0, "yields along the force");
    // The force is gone: stopped, braking to rest, holding.
    assert_eq!(rig.run(1, 0.0, 0), DriverMode::Stopped);
    assert_eq!(rig.run(500, 0.0, 0), DriverMode::Stopped);
    assert_eq!(rig.velocity, [0.0; 3]);
    // Compliance ends 0.2 s after the force, the stop 1 s after that.
    assert_eq!(rig.run(600, 0.0, 0), DriverMode::Stopped);
    assert_eq!(
        rig.run(200, 0.0, 0),
        DriverMode::Mpc,
        "released after 1 s healthy"
    );
}

#[test]
fn body_regions_set_the_limits_and_invalid_ones_name_the_key() {
    let config =
        Config::from_toml_str("[force_limits]\nregions = [\"hand_fingers\", \"abdomen\"]\n").expect("valid");
    let mut rig = Rig::new(config);
    rig.run(200, 5.0, 0);
    assert_eq!(rig.run(1, 115.0, 0), DriverMode::Compliant, "abdomen: 110 N");
    let e = Config::from_toml_str(
        "[[force_limits.region_limits]]\nregion = \"hand_fingers\"\nquasi_static_n = 200.0\ntransient_n = 280.0\n",
    )
    .unwrap_err();
    assert!(
        e.to_string()
            .contains("force_limits.region_limits[0].quasi_static_n"),
        "{e}"
    );
    let e = Config::from_toml_str("[force_limits]\nregions = []\n").unwrap_err();
    assert!(e.to_string().contains("force_limits.regions"), "{e}");
    let e = Config::from_toml_str("[force_limits]\ncompliant_mass_kg = 0.5\n").unwrap_err();
    assert!(e.to_string().contains("force_limits.compliant_mass_kg"), "{e}");
    let e = Config::from_toml_str("[limits]\nmax_wrench_force_n = 250.0\n").unwrap_err();
    assert!(e.to_string().contains("limits.max_wrench_force_n"), "{e}");
}

#[test]
fn a_late_state_from_before_a_reset_lets_in_no_old_plan() {
    let (mut rig, t, _) = on_mpc(1_000_000 * MS, OLD_IDS);
    let old_end = t;
    let n0 = rig.rendered.len();
    // `docker-compose restart sim`: the robot clock starts again near zero.
    let (mut t, mut id) = (MS, 0);
    rig.run_on(&mut t, &mut id, 20);
    assert_eq!(rig.driver.snapshot().clock_resets, 1);
    assert_eq!(rig.mode(), DriverMode::Mpc);
    // One robot state from before the reset, late in transport, arrives with a late plan of the old clock
    // (stamped for 3 ms after the old clock's last state, valid for 40 ms on it).
    t += MS;
    let late = plan(OLD_IDS + 999, old_end + 3 * MS);
    let offered = rig.step(old_end - 2 * MS, Some(old_end - 2 * MS), Some(&late));
    assert_ne!(offered, Some(Ok(())), "an old-clock plan was accepted");
    assert_ne!(rig.driver.snapshot().faults & fault::STATE_STAMP_FUTURE, 0);
    // The new clock goes on: its plans are rendered, and no plan of the old clock ever is.
    let before = rig.driver.snapshot().plans_accepted;
    assert_eq!(rig.run_on(&mut t, &mut id, 100), DriverMode::Mpc);
    assert!(
        rig.driver.snapshot().plans_accepted >= before + 9,
        "new plans refused: {:?}",
        rig.driver.snapshot().reject_counts
    );
    let old_after_reset: Vec<_> = rig.rendered[n0..].iter().filter(|&&p| p > OLD_IDS).collect();
    assert!(
        old_after_reset.is_empty(),
        "old plans rendered: {old_after_reset:?}"
    );
    assert_eq!(
        rig.driver.snapshot().clock_resets,
        1,
        "the late state is no reset"
    );
}

#[test]
fn plans_in_transit_across_a_small_jump_back_are_never_rendered() {
    let (mut rig, t, _) = on_mpc(1_000 * MS, OLD_IDS);
    let old_end = t;
    let n0 = rig.rendered.len();
    // The robot clock steps back by 50 ms (more than timing.max_dt_s: a reset). The planner's plans of the
    // old clock's last 40 ms keep arriving during the first 50 ms of the new one (each 5 ms after a new
    // state stamped 5 ms before it: valid on the new clock's stamps), between the new clock's own plans.
    let mut t = old_end - 50 * MS;
    let mut id = 0;
    let mut old_plans = (1..=5u64).map(|k| plan(OLD_IDS + 500 + k, old_end - 50 * MS + k * 10 * MS));
    let mut refused_old = 0;
    for k in 1..=700u64 {
        t += MS;
        let p = if k.is_multiple_of(10) {
            id += 1;
            Some(plan(id, t))
        } else if k % 10 == 5 {
            old_plans.next()
        } else {
            None
        };
        let from_old = p.as_ref().is_some_and(|p| p.plan_id > OLD_IDS);
        let offered = rig.step(t, Some(t), p.as_ref());
        if from_old {
            assert_eq!(
                offered,
                Some(Err(RejectReason::BeforeReset)),
                "old plan at tick {k}"
            );
            refused_old += 1;
        }
    }
    assert_eq!(refused_old, 5);
    let s = rig.driver.snapshot();
    assert_eq!(s.clock_resets, 1);
    assert!(
        rig.rendered[n0..].iter().all(|&p| p < OLD_IDS),
        "an old plan was rendered on the new clock"
    );
    // A jump back this small also refuses the new clock's first plans (they lie in the old clock's last
    // timing.reset_window_s), here until they pass the old clock's end plus the tolerance: MPC again then.
    assert_eq!(rig.mode(), DriverMode::Mpc);
    let rendered = rig.rendered.len() - n0;
    assert!(
        (500..=550).contains(&rendered),
        "{rendered} ticks on MPC after the reset"
    );
}

#[test]
fn a_plan_offered_with_a_state_stamped_in_the_future_is_judged_on_the_drivers_clock() {
    let (mut rig, mut t, mut id) = on_mpc(1_000 * MS, 0);
    // One state stamped 1000 s ahead, with the planner's fresh plan: the plan is valid on the robot clock.
    t += MS;
    id += 1;
    let fresh = plan(id, t);
    assert_eq!(rig.step(t + 1_000_000 * MS, Some(t), Some(&fresh)), Some(Ok(())));
    assert_ne!(rig.driver.snapshot().faults & fault::STATE_STAMP_FUTURE, 0);
    // Another one, with a plan stamped on that far clock: refused, so it cannot make every later plan "older".
    t += MS;
    let bogus = plan(id + 500, t + 1_000_000 * MS);
    assert_eq!(
        rig.step(t + 1_000_000 * MS, Some(t), Some(&bogus)),
        Some(Err(RejectReason::Future))
    );
    let before = rig.driver.snapshot().plans_accepted;
    assert_eq!(rig.run_on(&mut t, &mut id, 100), DriverMode::Mpc);
    assert!(rig.driver.snapshot().plans_accepted >= before + 9);
    assert_eq!(rig.driver.snapshot().active_plan_id, id);
}

#[test]
fn a_jump_ahead_refuses_the_old_clocks_plans_and_a_late_state_does_not_reset_it_back() {
    // The default envelope accepts plans valid for up to 2 s: a late one would be valid on the new clock's
    // stamps.
    let (mut rig, t, _) = on_mpc(1_000 * MS, OLD_IDS);
    let old_end = t;
    let n0 = rig.rendered.len();
    // The clock jumps 0.6 s ahead, confirmed by timing.clock_confirm_ticks (3) states.
    let mut t = old_end + 600 * MS;
    for _ in 0..3 {
        t += MS;
        rig.step(t, Some(t), None);
    }
    assert_eq!(rig.driver.snapshot().clock_resets, 1);
    // A plan of the old clock valid for 2 s, late: valid on the new clock's stamps, yet from before the reset.
    let mut late = plan(OLD_IDS + 900, old_end);
    late.valid_for = 2.0;
    t += MS;
    assert_eq!(
        rig.step(t, Some(t), Some(&late)),
        Some(Err(RejectReason::BeforeReset))
    );
    // A late state of the old clock: not a jump back to it.
    t += MS;
    rig.step(old_end - MS, Some(t), None);
    assert_eq!(rig.driver.snapshot().clock_resets, 1);
    let mut id = 0;
    assert_eq!(rig.run_on(&mut t, &mut id, 100), DriverMode::Mpc);
    assert!(rig.rendered[n0..].iter().all(|&p| p < OLD_IDS));
}

#[test]
fn a_single_state_stamped_in_the_past_does_not_latch_the_old_clock_out() {
    // A clock that really goes on after one bogus stamp near zero (a reset, then its states "ahead"): the
    // live clock passes the old clock's newest stamp, so it is confirmed and taken again.
    let (mut rig, mut t, mut id) = on_mpc(1_000 * MS, 0);
    rig.step(MS, Some(t), None);
    assert_eq!(rig.driver.snapshot().clock_resets, 1);
    assert_eq!(rig.run_on(&mut t, &mut id, 100), DriverMode::Mpc);
    assert_eq!(rig.driver.snapshot().clock_resets, 2);
}

#[test]
fn a_protective_stop_is_released_despite_brief_late_samples() {
    let (mut rig, mut t, mut id) = on_mpc(1_000 * MS, 0);
    // Sensing dead for 0.3 s: hold, then a protective stop.
    rig.stop(&mut t, Some(1_000 * MS));
    // Sensing back, but on a loaded machine a sample in every 250 is 8 ms late: the wrench is stale for 3
    // ticks (a hold of 3 ms in normal running), with the planner's plans throughout.
    let mut released = None;
    let mut last_fresh = t;
    for k in 1..=4000u64 {
        t += MS;
        let wrench = if k % 250 < 8 { last_fresh } else { t };
        last_fresh = wrench;
        let p = t.is_multiple_of(10 * MS).then(|| {
            id += 1;
            plan(id, t)
        });
        rig.step(t, Some(wrench), p.as_ref());
        if released.is_none() && rig.mode() == DriverMode::Mpc {
            released = Some(k);
        }
    }
    let k = released.expect("never released: the stop latched");
    // 1 s of healthy ticks (timing.stop_release_s), the late ticks not counted, then the next plan.
    assert!((1000..1100).contains(&k), "MPC again after {k} ms");
    assert_eq!(rig.driver.snapshot().stops, 1);
}

#[test]
fn a_stop_still_starts_its_count_again_after_a_fault_that_would_stop_the_driver() {
    let (mut rig, mut t, mut id) = on_mpc(1_000 * MS, 0);
    rig.stop(&mut t, None);
    // 0.8 s healthy, 0.25 s without a wrench (longer than timing.fault_stop_s), 0.8 s healthy: still stopped.
    for (n, wrench) in [(800, true), (250, false), (800, true)] {
        for _ in 0..n {
            t += MS;
            rig.step(t, wrench.then_some(t), None);
        }
    }
    assert_eq!(rig.mode(), DriverMode::Stopped);
    assert_eq!(rig.run_on(&mut t, &mut id, 300), DriverMode::Mpc);
}

#[test]
fn a_clock_reset_during_a_protective_stop_releases_on_the_new_clock() {
    let (mut rig, mut t, _) = on_mpc(1_000_000 * MS, OLD_IDS);
    rig.stop(&mut t, None);
    let old_wrench = t;
    // The sim restarts: the new clock near zero, the old clock's wrench (far ahead of it) until sensing's
    // first new one 30 ms later, then fresh wrenches and plans.
    let mut t = MS;
    for _ in 0..30 {
        t += MS;
        rig.step(t, Some(old_wrench), None);
    }
    assert_eq!(rig.driver.snapshot().clock_resets, 1);
    let mut id = 0;
    let mut back = None;
    for k in 1..=2000 {
        rig.run_on(&mut t, &mut id, 1);
        if rig.mode() == DriverMode::Mpc {
            back = Some(k);
            break;
        }
    }
    let k = back.expect("no MPC on the new clock");
    assert!((1000..1100).contains(&k), "{k}");
}

#[test]
fn late_and_reordered_plans_then_fresh_ones_render_at_once() {
    let (mut rig, mut t, mut id) = on_mpc(1_000 * MS, 0);
    // For 0.5 s the plans arrive 60, 80 or 100 ms after their stamps (so out of order), one in 20 lost:
    // expired on arrival (valid for 40 ms), refused; fallback once the last plan on time expired.
    let mut in_transit: Vec<(u64, ImpedancePlan)> = Vec::new();
    for k in 1..=500u64 {
        t += MS;
        if t.is_multiple_of(10 * MS) {
            id += 1;
            if !id.is_multiple_of(20) {
                in_transit.push((t + (60 + 20 * (id % 3)) * MS, plan(id, t)));
            }
        }
        let due: Vec<_> = in_transit
            .iter()
            .filter(|(at, _)| *at == t)
            .map(|(_, p)| p.clone())
            .collect();
        in_transit.retain(|(at, _)| *at != t);
        for p in &due {
            assert!(
                rig.offer(p, t).is_err(),
                "a plan {} ms late was accepted",
                (t - p.header.stamp.as_nanos()) / MS
            );
        }
        rig.step(t, Some(t), None);
        if k > 50 {
            assert_ne!(
                rig.mode(),
                DriverMode::Mpc,
                "rendering a plan past its validity at {k}"
            );
        }
    }
    assert_eq!(rig.mode(), DriverMode::Fallback);
    // The link is back: the first fresh plan is rendered at once, the late ones still in transit refused.
    t += MS;
    id += 1;
    assert_eq!(rig.step(t, Some(t), Some(&plan(id, t))), Some(Ok(())));
    assert_eq!(rig.mode(), DriverMode::Mpc);
    for (_, p) in &in_transit {
        assert!(rig.offer(p, t).is_err());
    }
    assert_eq!(rig.run_on(&mut t, &mut id, 100), DriverMode::Mpc);
}

#[test]
fn after_a_reset_the_admittance_restarts_from_the_measured_state() {
    let mut rig = Rig::new(Config::default());
    let (mut t, mut id) = (1_000_000 * MS, 0);
    // A steady 5 N push at 800 Ns/m: about 6 mm/s.
    rig.run_on(&mut t, &mut id, 500);
    assert!(rig.velocity[0] > 0.005, "{:?}", rig.velocity);
    // The robot restarts where it is, at rest, on a new clock: the command starts from rest, not from the
    // velocity commanded before the reset.
    rig.velocity = [0.0; 3];
    let first = rig.driver.tick(
        &StateInput {
            stamp_ns: MS,
            position: rig.position,
            orientation: [0.0, 0.0, 0.0, 1.0],
            linear_velocity: [0.0; 3],
            angular_velocity: [0.0; 3],
        },
        Some(&WrenchInput {
            stamp_ns: MS,
            wrench: [5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        }),
    );
    let c = first.expect("valid state");
    assert_eq!(rig.driver.snapshot().clock_resets, 1);
    assert!(
        c.linear_velocity[0].abs() < 1e-3,
        "carried on with {:?}",
        c.linear_velocity
    );
}
