//! The driver core's clock and force safety: stamps ahead of the robot clock, the wall-clock watchdogs, clock
//! resets, one state stamped far in the future, the force limits by body region (compliant, stop) and the
//! protective stop's latch and release.

use comanip_driver::{Config, Driver, InputWatch, PlanBuffer, StateInput, WrenchInput, fault};
use comanip_protocol::msgs::{DriverMode, ImpedancePlan, ImpedanceStep};
use comanip_protocol::ros::Time;

const MS: u64 = 1_000_000;

struct Rig {
    driver: Driver,
    config: Config,
    spare: Box<PlanBuffer>,
    t: u64,
    position: [f64; 3],
    velocity: [f64; 3],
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
        }
    }

    fn plan(&mut self, stamp: u64) -> Result<(), comanip_driver::RejectReason> {
        let mut plan = ImpedancePlan {
            plan_id: stamp,
            step_dt: 0.05,
            valid_for: 0.04,
            steps: vec![
                ImpedanceStep {
                    mass: [12.0, 12.0, 12.0, 0.5, 0.5, 0.5],
                    damping: [800.0, 800.0, 800.0, 20.0, 20.0, 20.0],
                    ..ImpedanceStep::default()
                };
                3
            ],
            ..ImpedancePlan::default()
        };
        plan.header.stamp = Time::from_nanos(stamp);
        self.spare.load(&plan, &self.config)?;
        self.driver.offer_plan(&mut self.spare, stamp)
    }

    /// One tick at state stamp `stamp` with a wrench `fx` along x stamped `wrench_stamp`.
    fn tick_at(&mut self, stamp: u64, wrench_stamp: u64, fx: f64, watch: &InputWatch) -> DriverMode {
        let state = StateInput {
            stamp_ns: stamp,
            position: self.position,
            orientation: [0.0, 0.0, 0.0, 1.0],
            linear_velocity: self.velocity,
            angular_velocity: [0.0; 3],
        };
        let w = WrenchInput {
            stamp_ns: wrench_stamp,
            wrench: [fx, 0.0, 0.0, 0.0, 0.0, 0.0],
        };
        let c = self
            .driver
            .tick_watched(&state, Some(&w), watch)
            .expect("valid state");
        self.position = c.position;
        self.velocity = c.linear_velocity;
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
