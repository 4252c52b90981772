//! Driver and sensing cores wired directly to the simulator (no bus): the safe impedance in contact.

use comanip_driver::{Config, Driver, PlanBuffer, StateInput, WrenchInput};
use comanip_protocol::msgs::{ImpedancePlan, ImpedanceStep};
use comanip_protocol::ros::Time;
use comanip_sensing::{Outcome, RawSample, Sensing};
use comanip_sim::{Scenario, Sim};

struct Trace {
    contact_z: Vec<f64>,
    z: Vec<f64>,
    hits: u64,
}

/// Runs `scenario`; with `gains = Some((M, D, t))` a plan holding them is offered every 100 ms from `t` s on.
fn run(scenario: &str, config: &Config, seconds: f64, gains: Option<(f64, f64, f64)>) -> Trace {
    let mut spare = PlanBuffer::boxed();
    let mut sim = Sim::new(Scenario::builtin(scenario).expect("scenario")).expect("sim");
    let mut sensing = Sensing::new(&comanip_sensing::Config::default());
    let mut driver = Driver::new(config);
    let mut command = sim.initial_command();
    let mut wrench: Option<WrenchInput> = None;
    let mut trace = Trace {
        contact_z: Vec::new(),
        z: Vec::new(),
        hits: 0,
    };
    for _ in 0..(seconds * 1000.0) as usize {
        let out = sim.step(&command);
        let t = out.time_ns();
        sensing.set_pose(out.robot.orientation, 0.0);
        if let Outcome::Wrench(w) = sensing.process(&RawSample {
            stamp_ns: t,
            wrench: out.ft_raw,
        }) {
            wrench = Some(WrenchInput {
                stamp_ns: t,
                wrench: w,
            });
        }
        if let Some((m, d, from)) = gains
            && out.step % 100 == 1
            && out.time_s >= from
        {
            let mut plan = ImpedancePlan {
                plan_id: out.step,
                step_dt: 0.1,
                valid_for: 0.5,
                steps: vec![ImpedanceStep {
                    mass: [m, m, m, 0.5, 0.5, 0.5],
                    damping: [d, d, d, 10.0, 10.0, 10.0],
                    ..ImpedanceStep::default()
                }],
                ..ImpedancePlan::default()
            };
            plan.header.stamp = Time::from_nanos(t);
            spare.load(&plan, config).expect("valid plan");
            driver.offer_plan(&mut spare, t).expect("accepted");
        }
        let r = &out.robot;
        let state = StateInput {
            stamp_ns: t,
            position: r.position,
            orientation: r.orientation,
            linear_velocity: r.linear_velocity,
            angular_velocity: r.angular_velocity,
        };
        if let Some(c) = driver.tick(&state, wrench.as_ref()) {
            command = comanip_sim::RobotCommand {
                position: c.position,
                orientation: c.orientation,
                linear_velocity: c.linear_velocity,
                angular_velocity: c.angular_velocity,
            };
        }
        trace.contact_z.push(out.truth.contact_force[2]);
        trace.z.push(r.position[2]);
    }
    trace.hits = driver.snapshot().limit_hits;
    trace
}

fn stats(v: &[f64]) -> (f64, f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
    let max = v.iter().copied().fold(f64::MIN, f64::max);
    (mean, sd, max)
}

#[test]
fn safe_impedance_presses_steadily_on_the_soft_table() {
    let trace = run("contact-soft", &Config::default(), 8.0, None);
    let settled = &trace.contact_z[5000..];
    let (mean, sd, max) = stats(settled);
    eprintln!(
        "contact-soft at 10 kg / 600 Ns/m, last 3 s: contact force z mean {mean:.2} N, sd {sd:.3} N, max {max:.2} N; \
         flange z {:.4} m; limit hits {}",
        trace.z.last().expect("ran"),
        trace.hits
    );
    // The person presses about 15 N (sim README); the admittance passes it on without oscillating.
    assert!(mean > 8.0 && mean < 30.0, "mean contact force {mean}");
    assert!(sd < 1.0, "contact force oscillates: sd {sd}");
    assert!(settled.iter().all(|&f| f > 0.0), "contact lost");
}

/// On the stiff table (126 N/mm) the low safe impedance chatters (the paper's Fig. 6(c)); a plan raising the
/// damping to 4000 Ns/m once the tool has reached the table (at 3 s), rendered by the driver, keeps contact.
#[test]
fn stiff_table_needs_the_plans_damping() {
    let trace = run("contact-stiff", &Config::default(), 8.0, None);
    let (mean, sd, max) = stats(&trace.contact_z[5000..]);
    let lost = trace.contact_z[5000..].iter().filter(|&&f| f <= 0.0).count();
    eprintln!(
        "contact-stiff at 10 kg / 600 Ns/m, last 3 s: contact force z mean {mean:.2} N, sd {sd:.3} N, max {max:.2} N, \
         {lost} ms without contact"
    );
    // Whatever the oscillation, the force stays within the hand limit of ISO/TS 15066 (140 N quasi-static).
    assert!(max < 140.0, "max contact force {max}");
    assert!(lost > 100, "the low impedance was expected to chatter");

    let damped = run(
        "contact-stiff",
        &Config::default(),
        8.0,
        Some((10.0, 4000.0, 3.0)),
    );
    let (mean, sd, max) = stats(&damped.contact_z[5000..]);
    let lost = damped.contact_z[5000..].iter().filter(|&&f| f <= 0.0).count();
    eprintln!(
        "contact-stiff with a 10 kg / 4000 Ns/m plan, last 3 s: contact force z mean {mean:.2} N, sd {sd:.3} N, \
         max {max:.2} N, {lost} ms without contact"
    );
    assert_eq!(lost, 0, "contact kept");
    assert!(sd < 2.0, "sd {sd}");
}
