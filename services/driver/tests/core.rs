//! The pure driver core: admittance law, plan timing, fallback, hold, limits, plan rejection.

use comanip_driver::{
    Command, Config, Driver, Integrator, PlanBuffer, RejectReason, RotationMode, StateInput, WrenchInput,
    command_is_safe, fault,
};
use comanip_protocol::msgs::{CommandMode, DriverMode, ImpedancePlan, ImpedanceStep};
use comanip_protocol::ros::{Time, Wrench};

const MS: u64 = 1_000_000;
const DT: f64 = 1e-3;

fn state(t_ns: u64, position: [f64; 3]) -> StateInput {
    StateInput {
        stamp_ns: t_ns,
        position,
        orientation: [0.0, 0.0, 0.0, 1.0],
        linear_velocity: [0.0; 3],
        angular_velocity: [0.0; 3],
    }
}

fn wrench(t_ns: u64, f: [f64; 6]) -> WrenchInput {
    WrenchInput {
        stamp_ns: t_ns,
        wrench: f,
    }
}

/// An ideal robot: the measured pose is the last command. Ticks from `t0` for `n` ms with force `f(t)`.
struct Rig {
    driver: Driver,
    t_ns: u64,
    position: [f64; 3],
    last: Option<Command>,
}

impl Rig {
    fn new(config: &Config) -> Self {
        Self {
            driver: Driver::new(config),
            t_ns: 1_000 * MS,
            position: [0.7, 0.0, 0.5],
            last: None,
        }
    }

    fn tick(&mut self, f: [f64; 6]) -> Command {
        self.tick_with(Some(f))
    }

    fn tick_with(&mut self, f: Option<[f64; 6]>) -> Command {
        self.t_ns += MS;
        let w = f.map(|f| wrench(self.t_ns, f));
        let c = self
            .driver
            .tick(&state(self.t_ns, self.position), w.as_ref())
            .expect("valid state");
        self.position = c.position;
        self.last = Some(c);
        c
    }
}

fn fx(x: f64) -> [f64; 6] {
    [x, 0.0, 0.0, 0.0, 0.0, 0.0]
}

fn step(force_x: f64, mass: f64, damping: f64) -> ImpedanceStep {
    ImpedanceStep {
        force_reference: Wrench::from_array(fx(force_x)),
        mass: [mass, mass, mass, 0.5, 0.5, 0.5],
        damping: [damping, damping, damping, 10.0, 10.0, 10.0],
    }
}

fn plan(id: u64, t0_ns: u64, step_dt: f64, valid_for: f64, steps: Vec<ImpedanceStep>) -> ImpedancePlan {
    let mut p = ImpedancePlan {
        plan_id: id,
        step_dt,
        valid_for,
        steps,
        ..ImpedancePlan::default()
    };
    p.header.stamp = Time::from_nanos(t0_ns);
    p
}

fn offer(driver: &mut Driver, config: &Config, p: &ImpedancePlan, now_ns: u64) -> Result<(), RejectReason> {
    let mut buf = PlanBuffer::boxed();
    buf.load(p, config)?;
    driver.offer_plan(&mut buf, now_ns)
}

#[test]
fn constant_force_gives_first_order_response() {
    let config = Config::default();
    let (m, d, f) = (10.0, 600.0, 12.0);
    let mut rig = Rig::new(&config);
    let v_ss = f / d;
    let a = m / (m + DT * d);
    let mut worst_discrete = 0.0f64;
    let mut worst_continuous = 0.0f64;
    // The first tick initialises from the measured state (dt = 0).
    assert_eq!(rig.tick(fx(f)).linear_velocity, [0.0; 3]);
    for k in 1..=200 {
        let c = rig.tick(fx(f));
        let v = c.linear_velocity[0];
        // Backward Euler closed form, and the continuous first-order response with time constant M/D.
        let discrete = v_ss * (1.0 - a.powi(k));
        let continuous = v_ss * (1.0 - (-(k as f64) * DT * d / m).exp());
        worst_discrete = worst_discrete.max((v - discrete).abs());
        worst_continuous = worst_continuous.max((v - continuous).abs());
        assert_eq!(c.linear_velocity[1], 0.0);
    }
    assert!(worst_discrete < 1e-12, "discrete error {worst_discrete}");
    assert!(
        worst_continuous < 0.035 * v_ss,
        "continuous error {worst_continuous}"
    );
    let v = rig.last.expect("ticked").linear_velocity[0];
    assert!((v - v_ss).abs() < 1e-4 * v_ss, "steady state {v} vs {v_ss}");
    assert_eq!(rig.driver.snapshot().mode, DriverMode::Fallback);
    assert_eq!(rig.driver.snapshot().limit_hits, 0);
}

#[test]
fn authors_integrator_matches_eq5() {
    let config = Config {
        integrator: Integrator::Authors,
        ..Config::default()
    };
    let (m, d, f) = (10.0, 600.0, 12.0);
    let mut rig = Rig::new(&config);
    let mut v = 0.0;
    rig.tick(fx(f));
    for _ in 0..100 {
        let c = rig.tick(fx(f));
        v = m / (m + DT * d) * v + DT / m * f;
        assert!((c.linear_velocity[0] - v).abs() < 1e-12);
    }
}

#[test]
fn force_reference_offsets_the_force() {
    let config = Config::default();
    let mut rig = Rig::new(&config);
    rig.tick(fx(0.0));
    let t0 = rig.t_ns;
    offer(
        &mut rig.driver,
        &config,
        &plan(1, t0, 0.1, 1.0, vec![step(5.0, 10.0, 600.0)]),
        t0,
    )
    .expect("accepted");
    for _ in 0..300 {
        rig.tick(fx(12.0));
    }
    let v = rig.last.expect("ticked").linear_velocity[0];
    assert!((v - 7.0 / 600.0).abs() < 1e-6, "{v}");
    assert_eq!(rig.driver.snapshot().mode, DriverMode::Mpc);
    assert_eq!(rig.driver.snapshot().active_plan_id, 1);
}

#[test]
fn plan_step_applies_at_its_time() {
    let config = Config::default();
    let mut rig = Rig::new(&config);
    rig.tick(fx(0.0));
    let t0 = rig.t_ns;
    let steps = vec![
        step(1.0, 10.0, 600.0),
        step(2.0, 10.0, 600.0),
        step(3.0, 10.0, 600.0),
    ];
    offer(&mut rig.driver, &config, &plan(7, t0, 0.095, 1.0, steps), t0).expect("accepted");
    let mut seen = Vec::new();
    for k in 1..=400u64 {
        rig.tick(fx(0.0));
        seen.push((k, rig.driver.snapshot().force_reference[0]));
    }
    for (k, f) in seen {
        // Ticks are 1 ms apart from t0: step 1 starts at 95 ms, step 2 at 190 ms, then the last step holds.
        let expected = if k < 95 {
            1.0
        } else if k < 190 {
            2.0
        } else {
            3.0
        };
        assert_eq!(f, expected, "tick {k}");
    }
}

fn check_continuity(config: &Config, commands: &[Command], masses: &[[f64; 6]], dampings: &[[f64; 6]]) {
    let a = config.limits.max_acceleration_m_s2 * DT;
    for w in commands.windows(2) {
        let dv: f64 = (0..3)
            .map(|i| (w[1].linear_velocity[i] - w[0].linear_velocity[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(dv <= a * (1.0 + 1e-9), "velocity step {dv} > {a}");
    }
    let b = &config.bounds;
    for (mw, dw) in masses.windows(2).zip(dampings.windows(2)) {
        for i in 0..3 {
            assert!((mw[1][i] - mw[0][i]).abs() <= b.mass_rate_kg_per_s * DT + 1e-9);
            assert!((dw[1][i] - dw[0][i]).abs() <= b.damping_rate_ns_per_m_per_s * DT + 1e-9);
        }
    }
}

#[test]
fn expired_plan_ramps_to_the_safe_impedance_continuously() {
    let config = Config {
        fallback: comanip_driver::Fallback {
            keep_plan_damping: false,
            ..Default::default()
        },
        ..Config::default()
    };
    let mut rig = Rig::new(&config);
    let mut commands = Vec::new();
    let mut masses = Vec::new();
    let mut dampings = Vec::new();
    let mut record = |rig: &Rig, c: Command| {
        commands.push(c);
        masses.push(rig.driver.snapshot().mass);
        dampings.push(rig.driver.snapshot().damping);
    };
    let c = rig.tick(fx(20.0));
    record(&rig, c);
    let t0 = rig.t_ns;
    offer(
        &mut rig.driver,
        &config,
        &plan(3, t0, 0.1, 0.3, vec![step(-10.0, 30.0, 1500.0)]),
        t0,
    )
    .expect("accepted");
    let mut fallback_at = None;
    for k in 1..=1500u64 {
        let c = rig.tick(fx(20.0));
        record(&rig, c);
        let s = rig.driver.snapshot();
        if k <= 300 {
            assert_eq!(s.mode, DriverMode::Mpc, "tick {k}");
        } else if fallback_at.is_none() {
            assert_eq!(s.mode, DriverMode::Fallback, "tick {k}");
            assert_ne!(s.faults & fault::PLAN_EXPIRED, 0);
            fallback_at = Some(k);
        }
    }
    assert_eq!(fallback_at, Some(301));
    let s = rig.driver.snapshot();
    assert_eq!(s.mass[0], 10.0);
    assert_eq!(s.damping[0], 600.0);
    assert_eq!(s.force_reference[0], 0.0);
    // The plan moved the tool with (20 + 10) / 1500; the fallback ends at 20 / 600: the velocity changed.
    let v_end = rig.last.expect("ticked").linear_velocity[0];
    assert!((v_end - 20.0 / 600.0).abs() < 1e-3, "{v_end}");
    check_continuity(&config, &commands, &masses, &dampings);
}

/// By default the fallback keeps a plan's higher damping (a stiff contact stays well damped) and lowers a
/// plan's damping below the safe value up to it; the mass and force reference ramp to the safe ones.
#[test]
fn fallback_never_lowers_the_damping_by_default() {
    let config = Config::default();
    for (plan_damping, expected) in [(1500.0, 1500.0), (100.0, 600.0)] {
        let mut rig = Rig::new(&config);
        rig.tick(fx(20.0));
        let t0 = rig.t_ns;
        offer(
            &mut rig.driver,
            &config,
            &plan(3, t0, 0.1, 0.3, vec![step(-10.0, 30.0, plan_damping)]),
            t0,
        )
        .expect("accepted");
        let mut dampings = Vec::new();
        for _ in 0..1500 {
            rig.tick(fx(20.0));
            dampings.push(rig.driver.snapshot().damping[0]);
        }
        let s = rig.driver.snapshot();
        assert_eq!(s.mode, DriverMode::Fallback);
        assert_eq!(
            (s.mass[0], s.damping[0], s.force_reference[0]),
            (10.0, expected, 0.0)
        );
        // Through the ramp (from the plan's expiry at 300 ms) the damping moves monotonically to the target.
        let monotone = dampings[300..]
            .windows(2)
            .all(|w| (w[1] - w[0]) * (expected - plan_damping) >= -1e-9);
        assert!(monotone, "damping {plan_damping} -> {expected} not monotone");
    }
}

#[test]
fn stale_wrench_holds_with_bounded_deceleration() {
    let config = Config::default();
    let mut rig = Rig::new(&config);
    for _ in 0..300 {
        rig.tick(fx(60.0));
    }
    let v0 = rig.last.expect("ticked").linear_velocity[0];
    assert!(v0 > 0.09, "moving at {v0}");
    let last_stamp = rig.t_ns;
    let mut commands = vec![rig.last.expect("ticked")];
    for k in 1..=200u64 {
        rig.t_ns += MS;
        let w = wrench(last_stamp, fx(60.0));
        let c = rig
            .driver
            .tick(&state(rig.t_ns, rig.position), Some(&w))
            .expect("valid");
        rig.position = c.position;
        commands.push(c);
        let s = rig.driver.snapshot();
        if k <= 5 {
            assert_ne!(s.mode, DriverMode::Hold, "tick {k}: 5 ms is not stale yet");
        } else {
            assert_eq!(s.mode, DriverMode::Hold, "tick {k}");
            assert_ne!(s.faults & fault::WRENCH_STALE, 0);
        }
    }
    check_continuity(&config, &commands, &[], &[]);
    let end = commands.last().expect("ticked");
    assert_eq!(end.linear_velocity, [0.0; 3]);
    assert_eq!(end.mode, CommandMode::Hold);
    let before = commands[commands.len() - 2].position;
    assert_eq!(end.position, before, "at rest the pose stays");
    assert_eq!(rig.driver.snapshot().wrench_stale, 195);
    // No wrench at all is stale too.
    rig.tick_with(None);
    assert_eq!(rig.driver.snapshot().mode, DriverMode::Hold);
}

#[test]
fn nan_and_implausible_wrench_hold_and_are_reported() {
    let config = Config::default();
    let mut rig = Rig::new(&config);
    for _ in 0..100 {
        rig.tick(fx(10.0));
    }
    let c = rig.tick([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]);
    assert!(c.position.iter().all(|v| v.is_finite()));
    let s = rig.driver.snapshot();
    assert_eq!(s.mode, DriverMode::Hold);
    assert_ne!(s.faults & fault::WRENCH_INVALID, 0);
    assert_eq!(s.wrench_invalid, 1);
    rig.tick(fx(900.0));
    assert_eq!(rig.driver.snapshot().wrench_invalid, 2);
    rig.tick(fx(10.0));
    assert_eq!(rig.driver.snapshot().mode, DriverMode::Fallback);
}

#[test]
fn bad_plans_are_rejected_with_their_reason() {
    let config = Config {
        plan: comanip_driver::PlanRules {
            max_steps: 20,
            ..comanip_driver::PlanRules::default()
        },
        ..Config::default()
    };
    let mut driver = Driver::new(&config);
    let now = 10_000 * MS;
    driver.tick(&state(now, [0.7, 0.0, 0.5]), Some(&wrench(now, fx(0.0))));
    let good = || plan(1, now, 0.1, 0.5, vec![step(0.0, 10.0, 600.0)]);
    let mut nan = good();
    nan.steps[0].mass[2] = f64::NAN;
    let mut light = good();
    light.steps[0].mass[0] = 0.5;
    let mut damped = good();
    damped.steps[0].damping[1] = 1e6;
    let mut rot_light = good();
    rot_light.steps[0].mass[4] = 0.001;
    let many = plan(1, now, 0.1, 0.5, vec![step(0.0, 10.0, 600.0); 21]);
    let zero_dt = plan(1, now, 0.0, 0.5, vec![step(0.0, 10.0, 600.0)]);
    let empty = plan(1, now, 0.1, 0.5, vec![]);
    let long = plan(1, now, 0.1, 30.0, vec![step(0.0, 10.0, 600.0)]);
    let future = plan(1, now + 200 * MS, 0.1, 0.5, vec![step(0.0, 10.0, 600.0)]);
    let expired = plan(1, now - 600 * MS, 0.1, 0.5, vec![step(0.0, 10.0, 600.0)]);
    let cases = [
        (&nan, RejectReason::NonFinite),
        (&light, RejectReason::Mass),
        (&rot_light, RejectReason::Mass),
        (&damped, RejectReason::Damping),
        (&many, RejectReason::TooManySteps),
        (&zero_dt, RejectReason::StepDt),
        (&empty, RejectReason::NoSteps),
        (&long, RejectReason::ValidFor),
        (&future, RejectReason::Future),
        (&expired, RejectReason::Expired),
    ];
    for (p, reason) in cases {
        let got = offer(&mut driver, &config, p, now);
        if let Err(r) = got
            && matches!(
                r,
                RejectReason::NonFinite
                    | RejectReason::Mass
                    | RejectReason::Damping
                    | RejectReason::TooManySteps
                    | RejectReason::StepDt
                    | RejectReason::NoSteps
                    | RejectReason::ValidFor
            )
        {
            // Found by `load`, off the real-time thread: the node counts these itself.
            driver.count_reject(r, 1);
        }
        assert_eq!(got, Err(reason));
    }
    let s = driver.snapshot();
    assert_eq!(s.plans_rejected, 10);
    assert_eq!(s.reject_counts[RejectReason::Mass.index()], 2);
    assert_eq!(s.reject_counts[RejectReason::Future.index()], 1);
    assert_eq!(s.plans_accepted, 0);
    // A plan just within the future tolerance is fine; then an older one is refused.
    offer(
        &mut driver,
        &config,
        &plan(2, now + 5 * MS, 0.1, 0.5, vec![step(0.0, 10.0, 600.0)]),
        now,
    )
    .expect("within tolerance");
    assert_eq!(
        offer(&mut driver, &config, &good(), now),
        Err(RejectReason::Older)
    );
    assert_eq!(driver.snapshot().plans_accepted, 1);
}

#[test]
fn workspace_box_and_velocity_limits_hold() {
    let mut config = Config::default();
    config.workspace.max_m = [0.8, 1.0, 1.5];
    config.workspace.min_m = [-1.0, -1.0, 0.45];
    let mut rig = Rig::new(&config);
    let mut commands = Vec::new();
    for k in 0..3000 {
        // Push hard towards +x and -z (into the floor of the box), then back.
        let f = if k < 2000 {
            [300.0, 0.0, -300.0, 0.0, 0.0, 0.0]
        } else {
            [-300.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        };
        let c = rig.tick(f);
        assert!(
            c.position[0] <= 0.8 && c.position[2] >= 0.45,
            "tick {k}: {:?}",
            c.position
        );
        let speed = c.linear_velocity.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(speed <= 0.25 + 1e-12, "tick {k}: speed {speed}");
        commands.push(c);
    }
    check_continuity(&config, &commands, &[], &[]);
    let at_wall = commands[1999];
    assert!((at_wall.position[0] - 0.8).abs() < 1e-6, "{:?}", at_wall.position);
    assert!((at_wall.position[2] - 0.45).abs() < 1e-6);
    assert!(
        at_wall.linear_velocity[0].abs() < 1e-6,
        "{:?}",
        at_wall.linear_velocity
    );
    assert!(
        commands[2999].position[0] < 0.7,
        "free to move away from the wall"
    );
    let s = rig.driver.snapshot();
    assert!(s.limit_counts[comanip_driver::Limit::Workspace as usize] > 0);
    assert!(s.limit_counts[comanip_driver::Limit::Velocity as usize] > 0);
    assert!(s.limit_counts[comanip_driver::Limit::Acceleration as usize] > 0);
}

#[test]
fn gains_never_jump_and_mass_changes_add_no_energy() {
    let config = Config::default();
    let mut rig = Rig::new(&config);
    rig.tick(fx(5.0));
    let mut masses = vec![rig.driver.snapshot().mass];
    let mut dampings = vec![rig.driver.snapshot().damping];
    let mut commands = vec![rig.last.expect("ticked")];
    for (i, (m, d)) in [(45.0, 4500.0), (2.0, 60.0), (30.0, 100.0)]
        .into_iter()
        .enumerate()
    {
        let t = rig.t_ns;
        offer(
            &mut rig.driver,
            &config,
            &plan(10 + i as u64, t, 0.1, 1.5, vec![step(0.0, m, d)]),
            t,
        )
        .expect("accepted");
        for _ in 0..1400 {
            let c = rig.tick(fx(5.0));
            let s = rig.driver.snapshot();
            commands.push(c);
            masses.push(s.mass);
            dampings.push(s.damping);
        }
        let s = rig.driver.snapshot();
        assert_eq!((s.mass[0], s.damping[0]), (m, d));
    }
    check_continuity(&config, &commands, &masses, &dampings);
    assert!(rig.driver.snapshot().limit_counts[comanip_driver::Limit::GainRate as usize] > 0);
}

#[test]
fn rotational_admittance_when_configured() {
    let config = Config {
        rotation: RotationMode::Admittance,
        ..Config::default()
    };
    let mut rig = Rig::new(&config);
    for _ in 0..500 {
        rig.tick([0.0, 0.0, 0.0, 0.0, 0.0, 2.0]);
    }
    let c = rig.last.expect("ticked");
    assert!(
        (c.angular_velocity[2] - 0.2).abs() < 1e-3,
        "{:?}",
        c.angular_velocity
    );
    assert!(c.orientation[2] > 0.0, "rotated about +z: {:?}", c.orientation);
    let stiff = Config::default();
    let mut rig = Rig::new(&stiff);
    for _ in 0..500 {
        rig.tick([0.0, 0.0, 0.0, 0.0, 0.0, 2.0]);
    }
    let c = rig.last.expect("ticked");
    assert_eq!(c.angular_velocity, [0.0; 3]);
    assert_eq!(c.orientation, [0.0, 0.0, 0.0, 1.0]);
}

#[test]
fn final_check_refuses_non_finite_commands() {
    let config = Config::default();
    let good = Command {
        stamp_ns: 0,
        position: [0.7, 0.0, 0.5],
        orientation: [0.0, 0.0, 0.0, 1.0],
        linear_velocity: [0.1, 0.0, 0.0],
        angular_velocity: [0.0; 3],
        mode: CommandMode::Follow,
    };
    assert!(command_is_safe(&good, &config, true));
    let mut bad = good;
    bad.position[1] = f64::NAN;
    assert!(!command_is_safe(&bad, &config, true));
    let mut fast = good;
    fast.linear_velocity[0] = 0.3;
    assert!(!command_is_safe(&fast, &config, true));
    let mut out = good;
    out.position[0] = 1.2;
    assert!(!command_is_safe(&out, &config, true));
    assert!(
        command_is_safe(&out, &config, false),
        "outside the box only if it started outside"
    );
    let mut quat = good;
    quat.orientation = [0.0, 0.0, 0.0, 0.9];
    assert!(!command_is_safe(&quat, &config, true));
}

#[test]
fn state_stale_stops_and_resumes_from_the_measured_pose() {
    let config = Config::default();
    let mut rig = Rig::new(&config);
    for _ in 0..100 {
        rig.tick(fx(30.0));
    }
    let before = rig.last.expect("ticked");
    rig.driver.state_stale();
    assert_eq!(rig.driver.snapshot().mode, DriverMode::Stopped);
    assert_eq!(rig.driver.snapshot().state_stale, 1);
    // The robot clock moved 1 ms (a lockstep sim waited for the stalled driver) and the robot is where it was
    // told to be: the command carries on as if nothing happened.
    let resumed = rig.tick(fx(30.0));
    assert_eq!(rig.driver.snapshot().mode, DriverMode::Fallback);
    let dv = (resumed.linear_velocity[0] - before.linear_velocity[0]).abs();
    assert!(
        dv > 0.0 && dv <= config.limits.max_acceleration_m_s2 * 1e-3,
        "{dv}"
    );
    assert!(
        (resumed.position[0] - (before.position[0] + resumed.linear_velocity[0] * 1e-3)).abs() < 1e-12,
        "the commanded pose carries on: {:?} after {:?}",
        resumed.position,
        before.position
    );
    let before = resumed;
    rig.driver.state_stale();
    // Same short gap, but the robot is 10 cm away from the command: the pose is the measured one, the velocity
    // continues within the acceleration limit.
    rig.position = [0.6, 0.1, 0.4];
    let c = rig.tick(fx(0.0));
    let dt = 1e-3;
    assert!(
        (c.position[0] - (0.6 + c.linear_velocity[0] * dt)).abs() < 1e-12,
        "{:?}",
        c.position
    );
    assert_eq!(&c.position[1..], &[0.1, 0.4]);
    assert!(before.linear_velocity[0] > 0.01, "{:?}", before.linear_velocity);
    let dv = (c.linear_velocity[0] - before.linear_velocity[0]).abs();
    assert!(
        dv <= config.limits.max_acceleration_m_s2 * dt * (1.0 + 1e-9),
        "{dv}"
    );
    // After a gap the robot clock saw (more than timing.max_dt_s): the measured velocity, within the limits.
    rig.driver.state_stale();
    rig.t_ns += 500 * MS;
    let mut s = state(rig.t_ns + MS, [0.5, 0.0, 0.45]);
    s.linear_velocity = [0.0, 0.0, -0.4];
    let c = rig
        .driver
        .tick(&s, Some(&wrench(rig.t_ns + MS, fx(0.0))))
        .expect("valid state");
    assert_eq!(rig.driver.snapshot().mode, DriverMode::Fallback);
    assert_eq!(c.position[..2], [0.5, 0.0]);
    assert!(
        (c.linear_velocity[2] + config.limits.max_velocity_m_s).abs() < 1e-9,
        "the measured 0.4 m/s clamped to the speed limit: {:?}",
        c.linear_velocity
    );
}

/// The largest change of the commanded linear velocity between consecutive commands, over `a dt`: at most 1.
fn worst_acceleration_ratio(config: &Config, commands: &[Command]) -> (f64, usize) {
    let mut worst = (0.0, 0);
    for (k, w) in commands.windows(2).enumerate() {
        let dt = (w[1].stamp_ns - w[0].stamp_ns) as f64 * 1e-9;
        let dv: f64 = (0..3)
            .map(|i| (w[1].linear_velocity[i] - w[0].linear_velocity[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        let ratio = dv / (config.limits.max_acceleration_m_s2 * dt);
        if ratio > worst.0 {
            worst = (ratio, k + 1);
        }
    }
    worst
}

/// Every mode switch while moving fast with the mass changing: MPC with a light then heavy plan, the plan
/// expiring (fallback ramps the mass up), a stale wrench (hold brakes while the mass still ramps), the wrench
/// back, a stale robot state and its resume, a NaN wrench. The commanded velocity never changes by more than
/// `max_acceleration * dt` in a tick, and neither mass nor damping by more than their rates.
#[test]
fn commanded_velocity_is_acceleration_limited_across_every_mode_switch() {
    let config = Config::default();
    let mut rig = Rig::new(&config);
    let mut commands = Vec::new();
    let mut masses = Vec::new();
    let mut dampings = Vec::new();
    let mut modes = Vec::new();
    macro_rules! run {
        ($n:expr, $f:expr) => {
            for _ in 0..$n {
                let c = rig.tick_with($f);
                commands.push(c);
                let s = rig.driver.snapshot();
                masses.push(s.mass);
                dampings.push(s.damping);
                modes.push(s.mode);
            }
        };
    }
    // A light, lightly damped plan: the person's 40 N drives the tool to the speed limit.
    let t = rig.t_ns;
    offer(
        &mut rig.driver,
        &config,
        &plan(1, t, 0.1, 0.4, vec![step(0.0, 2.0, 100.0)]),
        t,
    )
    .expect("accepted");
    run!(400, Some(fx(40.0)));
    let v_fast = commands.last().expect("ticked").linear_velocity[0];
    assert!(v_fast > 0.2, "moving fast: {v_fast}");
    // The plan expires at 400 ms: fallback ramps the mass 2 -> 10 kg (the velocity is rescaled) while moving.
    run!(300, Some(fx(40.0)));
    // A heavy plan: the mass rises at its rate limit while the tool moves.
    let t = rig.t_ns;
    offer(
        &mut rig.driver,
        &config,
        &plan(2, t, 0.1, 1.0, vec![step(0.0, 50.0, 200.0)]),
        t,
    )
    .expect("accepted");
    run!(100, Some(fx(40.0)));
    // The wrench goes stale (no wrench): hold brakes while the mass keeps rising.
    run!(60, None);
    // The wrench is back: the admittance takes over from the braked velocity.
    run!(200, Some(fx(40.0)));
    // The robot state goes stale for a moment the robot clock does not see (lockstep), then resumes.
    rig.driver.state_stale();
    run!(100, Some(fx(40.0)));
    // A NaN wrench: hold.
    run!(50, Some([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]));
    run!(100, Some(fx(-40.0)));
    for m in [DriverMode::Mpc, DriverMode::Fallback, DriverMode::Hold] {
        assert!(modes.contains(&m), "{m:?} never visited");
    }
    let (worst, at) = worst_acceleration_ratio(&config, &commands);
    eprintln!(
        "mode switches: {} commands, worst velocity change {worst:.4} x max_acceleration * dt at tick {at} \
         ({:?} -> {:?})",
        commands.len(),
        modes[at.saturating_sub(1)],
        modes[at]
    );
    assert!(worst <= 1.0 + 1e-9, "velocity step {worst} x a dt at tick {at}");
    check_continuity(&config, &commands, &masses, &dampings);
}

#[test]
fn default_config_file_parses_and_bad_values_name_their_key() {
    let text = include_str!("../driver.toml");
    assert_eq!(Config::from_toml_str(text).expect("parses"), Config::default());
    let err = Config::from_toml_str("[fallback]\nramp_time_s = -1.0\n").expect_err("negative ramp");
    assert_eq!(
        err.to_string(),
        "driver.fallback.ramp_time_s = -1: must be in (0, 10]"
    );
    let err = Config::from_toml_str("[safe]\nmass_kg = 60.0\n").expect_err("outside bounds");
    assert!(err.to_string().contains("safe.mass_kg"), "{err}");
    assert!(Config::from_toml_str("[limits]\nunknown = 1\n").is_err());
}

#[test]
fn a_mass_change_never_adds_kinetic_energy() {
    use comanip_driver::admittance::velocity_after_mass_change;
    for (m_old, m_new) in [(10.0, 10.04), (10.0, 9.96), (1.0, 50.0), (50.0, 1.0)] {
        for v in [-0.2, 0.0, 0.1] {
            let after = velocity_after_mass_change(v, m_old, m_new);
            let (e0, e1) = (0.5 * m_old * v * v, 0.5 * m_new * after * after);
            assert!(e1 <= e0 + 1e-15, "{m_old} -> {m_new}, v {v}: {e0} -> {e1}");
            // Either the velocity (mass shrinking) or the momentum (mass growing) is kept.
            assert!(after == v || (m_new * after - m_old * v).abs() < 1e-12);
        }
    }
}

#[test]
fn bench_reports_positive_figures() {
    let report = comanip_driver::bench::run_bench(&comanip_driver::bench::BenchConfig { ticks: 2000 });
    assert!(report.tick_p50_ns > 0.0 && report.tick_p99_ns >= report.tick_p50_ns);
    assert!(report.tick_rot_p50_ns > 0.0 && report.plan_load_p50_ns > 0.0);
    let json = serde_json::to_value(report).expect("serialises");
    assert!(json.get("tick_p99_ns").is_some());
    assert!(report.to_string().contains("tick (rotation stiff)"));
}

/// `cargo test --release -p comanip-driver --test core -- --ignored --nocapture` prints the full benchmark.
#[test]
#[ignore = "benchmark, run by hand"]
fn bench_full() {
    let report = comanip_driver::bench::run_bench(&comanip_driver::bench::BenchConfig::default());
    eprintln!("{report}");
}
