//! Running every service of a cell on threads over one bus.

use std::path::PathBuf;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use comanip_bus::{Bus, BusError, Shutdown};
use serde::Serialize;
use thiserror::Error;

use crate::monitor::{Monitor, Summary};

/// What runs in the cell. `None` leaves a service out (teach runs without intent, ergonomics and planner).
#[derive(Debug, Clone)]
pub struct CellOptions {
    /// The simulated robot.
    pub sim: comanip_sim_node::Config,
    /// A scenario to run instead of the one `sim.scenario` names (teach varies the bundled ones).
    pub scenario: Option<comanip_sim::Scenario>,
    /// F/T compensation.
    pub sensing: comanip_sensing::Config,
    /// Belief over goals.
    pub intent: Option<comanip_intent::Config>,
    /// Human arm.
    pub ergonomics: Option<comanip_ergonomics::Config>,
    /// GP-MPC.
    pub planner: Option<comanip_planner::Config>,
    /// The 1 kHz admittance driver.
    pub driver: comanip_driver::Config,
    /// Record every stream into this MCAP file.
    pub record: Option<PathBuf>,
    /// Recorder settings.
    pub recorder: comanip_recorder::Config,
}

/// A service failed or the cell could not start.
#[derive(Debug, Error)]
pub enum CellError {
    /// The bus failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// A service stopped with an error.
    #[error("{service}: {message}")]
    Service {
        /// Which.
        service: &'static str,
        /// Its error.
        message: String,
    },
    /// A service thread panicked.
    #[error("{0} panicked")]
    Panicked(&'static str),
    /// The planner's bounds lie outside the driver's envelope.
    #[error(transparent)]
    Envelope(#[from] comanip_driver::EnvelopeError),
}

/// One line of live status, once per wall second.
#[derive(Debug, Clone, Serialize)]
pub struct LiveStatus {
    /// Wall seconds since the start.
    pub wall_s: f64,
    /// The summary so far.
    pub summary: Summary,
}

/// What a cell run did.
#[derive(Debug, Clone, Serialize)]
pub struct CellReport {
    /// The sim's own report.
    pub sim: comanip_sim_node::SimReport,
    /// The monitor's summary.
    pub summary: Summary,
    /// The recorder's report, when recording.
    pub record: Option<comanip_recorder::RecordReport>,
    /// Wall seconds.
    pub wall_s: f64,
}

/// A service thread and its name.
pub(crate) type Handle = (&'static str, JoinHandle<Result<(), String>>);

/// Starts `f` on a thread named `name` and adds it to `handles`; a thread that cannot start is recorded as
/// one that failed at once.
pub(crate) fn spawn<F>(handles: &mut Vec<Handle>, name: &'static str, f: F)
where
    F: FnOnce() -> Result<(), String> + Send + 'static,
{
    let handle = std::thread::Builder::new().name(name.into()).spawn(f);
    match handle {
        Ok(h) => handles.push((name, h)),
        Err(e) => handles.push((
            name,
            std::thread::spawn(move || Err(format!("cannot start: {e}"))),
        )),
    }
}

/// Runs the cell until the scenario ends or `shutdown` is triggered; calls `on_status` once per wall second.
pub fn run_cell(
    bus: &Bus,
    options: &CellOptions,
    shutdown: &Shutdown,
    on_status: &mut dyn FnMut(&LiveStatus),
) -> Result<CellReport, CellError> {
    // Every plan the planner can make must be one the driver accepts unclipped.
    if let Some(planner) = &options.planner {
        planner.check_driver(&options.driver)?;
    }
    let start = Instant::now();
    let monitor = Monitor::start(bus)?;
    let services = Shutdown::new();
    let mut handles: Vec<Handle> = Vec::new();

    let record_handle = options.record.clone().map(|path| {
        let (b, c, s) = (bus.clone(), options.recorder.clone(), services.clone());
        std::thread::spawn(move || {
            comanip_recorder::record(&b, &c, &path, &s, None).map_err(|e| e.to_string())
        })
    });
    macro_rules! service {
        ($name:literal, $config:expr, $run:path) => {{
            let (b, c, s) = (bus.clone(), $config.clone(), services.clone());
            spawn(&mut handles, $name, move || {
                $run(&b, &c, &s).map_err(|e| e.to_string())
            });
        }};
    }
    service!("sensing", options.sensing, comanip_sensing::run);
    service!("driver", options.driver, comanip_driver::run);
    if let Some(c) = &options.intent {
        service!("intent", c, comanip_intent::run);
    }
    if let Some(c) = &options.ergonomics {
        service!("ergonomics", c, comanip_ergonomics::run);
    }
    if let Some(c) = &options.planner {
        service!("planner", c, comanip_planner::run);
    }
    // Let every service declare its subscriptions (and load its models) before the first step.
    let expected = 2
        + usize::from(options.intent.is_some())
        + usize::from(options.ergonomics.is_some())
        + usize::from(options.planner.is_some());
    let ready_by = Instant::now() + Duration::from_secs(20);
    while Instant::now() < ready_by {
        let alive = bus.alive_services(Duration::from_millis(100)).unwrap_or_default();
        let up = ["sensing", "driver", "intent", "ergonomics", "planner"]
            .iter()
            .filter(|s| alive.iter().any(|a| a == *s))
            .count();
        if up >= expected || handles.iter().any(|(_, h)| h.is_finished()) {
            break;
        }
    }
    std::thread::sleep(Duration::from_millis(200));

    let sim_handle = {
        let (b, c, s) = (bus.clone(), options.sim.clone(), shutdown.clone());
        let scenario = options.scenario.clone();
        std::thread::Builder::new()
            .name("sim".into())
            .spawn(move || {
                match scenario {
                    Some(sc) => comanip_sim_node::run_scenario(&b, sc, &c, &s),
                    None => comanip_sim_node::run(&b, &c, &s),
                }
                .map_err(|e| e.to_string())
            })
            .map_err(|e| CellError::Service {
                service: "sim",
                message: e.to_string(),
            })?
    };
    let mut next_status = Instant::now() + Duration::from_secs(1);
    while !sim_handle.is_finished() {
        std::thread::sleep(Duration::from_millis(20));
        if Instant::now() >= next_status {
            next_status += Duration::from_secs(1);
            on_status(&LiveStatus {
                wall_s: start.elapsed().as_secs_f64(),
                summary: monitor.summary(),
            });
        }
        if let Some((name, _)) = handles.iter().find(|(_, h)| h.is_finished()) {
            // A service died under the running sim: stop the sim too, and report below.
            eprintln!("cell: {name} stopped early; stopping the cell");
            shutdown.trigger();
        }
    }
    let sim = sim_handle.join().map_err(|_| CellError::Panicked("sim"))?;
    // Give the last messages a moment to reach the monitor and the recorder.
    std::thread::sleep(Duration::from_millis(200));
    services.trigger();
    let mut first_error = None;
    for (name, handle) in handles {
        match handle.join() {
            Ok(Ok(())) => {}
            Ok(Err(message)) => {
                first_error.get_or_insert(CellError::Service {
                    service: name,
                    message,
                });
            }
            Err(_) => {
                first_error.get_or_insert(CellError::Panicked(name));
            }
        }
    }
    let record = match record_handle {
        Some(h) => Some(
            h.join()
                .map_err(|_| CellError::Panicked("recorder"))?
                .map_err(|message| CellError::Service {
                    service: "recorder",
                    message,
                })?,
        ),
        None => None,
    };
    let sim = sim.map_err(|message| CellError::Service {
        service: "sim",
        message,
    })?;
    if let Some(e) = first_error {
        return Err(e);
    }
    Ok(CellReport {
        sim,
        summary: monitor.summary(),
        record,
        wall_s: start.elapsed().as_secs_f64(),
    })
}
