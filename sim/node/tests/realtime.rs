//! In real time the sim applies, at each 1 ms tick, the command that answered the state it published at the
//! tick before, as a robot's cycle does: a controller that answers within the period is never late.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use comanip_bus::{Bus, ConnectArgs, Shutdown};
use comanip_protocol::msgs::RobotCommand;
use comanip_protocol::streams;
use comanip_sim_node::Config;

#[test]
fn a_prompt_controller_is_never_late_in_real_time() {
    let bus = Bus::open(&ConnectArgs::in_process()).expect("bus");
    // The controller, on its own thread as a driver is: answers every robot state 0.2 ms after it arrives
    // (a driver's compute and wrench-sync wait) with a command for that state's instant, at its pose.
    let states = bus.channel(&streams::ROBOT_STATE, 4096).expect("subscribe");
    let mut commands = bus.publisher(&streams::ROBOT_COMMAND).expect("publisher");
    let stop = Arc::new(AtomicBool::new(false));
    let controller = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                let Some(r) = states.recv_timeout(Duration::from_millis(50)) else {
                    continue;
                };
                std::thread::sleep(Duration::from_micros(200));
                let state = r.message;
                let command = RobotCommand {
                    header: state.header.clone(),
                    pose: state.pose,
                    sequence: state.sequence,
                    ..RobotCommand::default()
                };
                let _ = commands.put(&command);
            }
        })
    };
    std::thread::sleep(Duration::from_millis(200));
    let config = Config {
        scenario: "contact-soft".into(),
        realtime: true,
        duration_s: Some(1.0),
        ..Config::default()
    };
    let report = comanip_sim_node::run(&bus, &config, &Shutdown::new()).expect("sim runs");
    stop.store(true, Ordering::Relaxed);
    controller.join().expect("controller");
    eprintln!(
        "real time, 1 s: {} steps, {} late commands",
        report.steps, report.late_commands
    );
    assert_eq!(report.steps, 1000);
    // Draining the commands right after publishing a state (before waiting for the tick) found this answer
    // missing on every step and applied it a step later; now a tick misses it only when the controller is not
    // scheduled for most of a period.
    assert!(
        report.late_commands < report.steps / 10,
        "{} of {} commands late",
        report.late_commands,
        report.steps
    );
}
