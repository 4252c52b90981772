//! The sim's bus loop.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use comanip_bus::{Bus, BusError, Shutdown};
use comanip_protocol::msgs::RobotCommand;
use comanip_protocol::ros::{Clock, Time};
use comanip_protocol::streams;
use comanip_sim::{Pacer, Scenario, ScenarioError, Sim, SimError};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::convert;

/// The `tf` stream is published every this many 1 kHz steps (100 Hz).
const TF_EVERY_STEPS: u64 = 10;

/// Settings of the sim node (`comanip sim`, `comanip run sim`). Every key is optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// A bundled scenario's name (`peg-in-hole`, `contact-soft`, ...) or a path to a scenario TOML file.
    /// Default `peg-in-hole`.
    pub scenario: String,
    /// Overrides the scenario's seed.
    pub seed: Option<u64>,
    /// Step on the wall clock at 1 kHz instead of in lockstep. Default false.
    pub realtime: bool,
    /// Simulated seconds to run; default: the scenario's `duration_s`. 0 < value <= 3600.
    pub duration_s: Option<f64>,
    /// In lockstep, the longest wall time to wait for the command answering a step, ms; after it the sim steps
    /// with the last command and counts a late command. Default 50, range (0, 10000].
    pub lockstep_timeout_ms: f64,
    /// In lockstep, run at most this many times faster than real time (so services that plan on the wall clock,
    /// like the MPC, keep up); none: as fast as the cell answers. Range (0, 1000].
    pub max_speed: Option<f64>,
    /// Keep running (holding the last state, publishing nothing new) after the scenario ends, until shut
    /// down, instead of returning. Default false.
    pub linger: bool,
    /// The frame ids of `robot/state`, `ft/raw` and the `tf` stream (`[tf]`).
    pub tf: TfFrames,
}

/// The cell's coordinate frames as the sim names them (`[tf]` in its config): the ids in the headers of
/// `robot/state` and `ft/raw`, and the frames of the `tf` stream (ROS 2's `/tf` in ROS 2 mode), 100 Hz:
/// `base -> flange` (the robot's measured pose), `flange -> sensor` (the F/T sensor, at the flange),
/// `flange -> tool` (the tip, at the scenario's `tool.tip_offset_m`) and `base -> hand` (the handle the
/// person holds, oriented as the base). The sim's world frame is the robot's base frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TfFrames {
    /// Publish the `tf` stream. Default true.
    pub publish: bool,
    /// The robot's base frame: the parent of the others and the frame of `robot/state`. Default `base`.
    pub base: String,
    /// The flange, whose pose `robot/state` carries. Default `flange`.
    pub flange: String,
    /// The F/T sensor, the frame of `ft/raw`. Default `ft_sensor`.
    pub sensor: String,
    /// The tool tip. Default `tool_tip`.
    pub tool: String,
    /// The person's hand. Default `hand`.
    pub hand: String,
}

impl Default for TfFrames {
    fn default() -> Self {
        Self {
            publish: true,
            base: convert::BASE_FRAME.into(),
            flange: "flange".into(),
            sensor: convert::SENSOR_FRAME.into(),
            tool: "tool_tip".into(),
            hand: "hand".into(),
        }
    }
}

impl TfFrames {
    fn validate(&self) -> Result<(), Error> {
        let frames = [
            ("tf.base", &self.base),
            ("tf.flange", &self.flange),
            ("tf.sensor", &self.sensor),
            ("tf.tool", &self.tool),
            ("tf.hand", &self.hand),
        ];
        for (i, (key, id)) in frames.iter().enumerate() {
            let valid = !id.is_empty()
                && id.len() <= 128
                && !id.starts_with('/')
                && id.chars().all(|c| c.is_ascii_alphanumeric() || "_/".contains(c));
            if !valid {
                return Err(Error::Config {
                    key,
                    value: format!("{id:?}"),
                    allowed: "a tf2 frame id: 1-128 of [A-Za-z0-9_/], not starting with '/'",
                });
            }
            if frames[..i].iter().any(|(_, other)| other == id) {
                return Err(Error::Config {
                    key,
                    value: format!("{id:?}"),
                    allowed: "every frame of [tf] must have its own id",
                });
            }
        }
        Ok(())
    }
}

impl Default for Config {
    fn default() -> Self {
        Self {
            scenario: "peg-in-hole".into(),
            seed: None,
            realtime: false,
            duration_s: None,
            lockstep_timeout_ms: 50.0,
            max_speed: None,
            linger: false,
            tf: TfFrames::default(),
        }
    }
}

/// Why the sim node stopped or could not start.
#[derive(Debug, Error)]
pub enum Error {
    /// A config key is out of range.
    #[error("sim config: `{key}` = {value}: {allowed}")]
    Config {
        /// Key.
        key: &'static str,
        /// Offending value.
        value: String,
        /// What is allowed.
        allowed: &'static str,
    },
    /// The config file is not valid TOML or has an unknown key.
    #[error("sim config: {0}")]
    Parse(String),
    /// The scenario could not be loaded.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The simulator could not start.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The bus failed.
    #[error(transparent)]
    Bus(#[from] BusError),
}

impl Config {
    /// Parses and validates a TOML config.
    pub fn from_toml_str(text: &str) -> Result<Self, Error> {
        let config: Self = toml::from_str(text).map_err(|e| Error::Parse(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// Reads, parses and validates a TOML config file.
    pub fn load(path: &std::path::Path) -> Result<Self, Error> {
        let text =
            std::fs::read_to_string(path).map_err(|e| Error::Parse(format!("{}: {e}", path.display())))?;
        Self::from_toml_str(&text)
    }

    /// Checks every key's range.
    pub fn validate(&self) -> Result<(), Error> {
        if let Some(d) = self.duration_s
            && !(d > 0.0 && d <= 3600.0)
        {
            return Err(Error::Config {
                key: "duration_s",
                value: d.to_string(),
                allowed: "must be in (0, 3600] s",
            });
        }
        if let Some(v) = self.max_speed
            && !(v > 0.0 && v <= 1000.0)
        {
            return Err(Error::Config {
                key: "max_speed",
                value: v.to_string(),
                allowed: "must be in (0, 1000]",
            });
        }
        let t = self.lockstep_timeout_ms;
        if !(t > 0.0 && t <= 10_000.0) {
            return Err(Error::Config {
                key: "lockstep_timeout_ms",
                value: t.to_string(),
                allowed: "must be in (0, 10000] ms",
            });
        }
        self.tf.validate()
    }

    /// The scenario this config names, with the seed override applied.
    pub fn load_scenario(&self) -> Result<Scenario, Error> {
        let scenario = if Scenario::builtin_names().any(|n| n == self.scenario) {
            Scenario::builtin(&self.scenario)?
        } else {
            Scenario::from_path(PathBuf::from(&self.scenario))?
        };
        Ok(match self.seed {
            Some(seed) => scenario.with_seed(seed),
            None => scenario,
        })
    }
}

/// What a sim run did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SimReport {
    /// Steps simulated.
    pub steps: u64,
    /// Simulated seconds.
    pub simulated_s: f64,
    /// Wall seconds.
    pub wall_s: f64,
    /// Commands received.
    pub commands: u64,
    /// Steps for which the answering command came late (lockstep: after the timeout; real time: not within
    /// the period) or not at all.
    pub late_commands: u64,
    /// Commands the sim refused as invalid.
    pub rejected_commands: u64,
}

/// Runs the scenario on the bus until it ends (or `shutdown`). See the crate docs for lockstep and real time.
pub fn run(bus: &Bus, config: &Config, shutdown: &Shutdown) -> Result<SimReport, Error> {
    config.validate()?;
    run_scenario(bus, config.load_scenario()?, config, shutdown)
}

/// Like [`run`], with a scenario given as a value (teach varies the bundled ones); `config.scenario` and
/// `config.seed` are ignored.
pub fn run_scenario(
    bus: &Bus,
    scenario: Scenario,
    config: &Config,
    shutdown: &Shutdown,
) -> Result<SimReport, Error> {
    config.validate()?;
    scenario.validate()?;
    let duration_s = config.duration_s.unwrap_or(scenario.duration_s);
    let mut sim = Sim::new(scenario)?;
    let _alive = bus.declare_alive("sim")?;
    let mut ft_pub = bus.publisher(&streams::FT_RAW)?;
    let mut state_pub = bus.publisher(&streams::ROBOT_STATE)?;
    let mut truth_pub = bus.publisher(&streams::SIM_TRUTH)?;
    let mut clock_pub = bus.publisher(&streams::SIM_CLOCK)?;
    let frames = &config.tf;
    let mut tf_pub = if frames.publish {
        Some(bus.publisher(&streams::TF)?)
    } else {
        None
    };
    // Built once; each publication rewrites its stamps and transforms in place.
    let mut tf = convert::tf_message(frames);
    let tip_offset = sim.scenario().tool.tip_offset_m;
    let commands = bus.channel(&streams::ROBOT_COMMAND, 4096)?;
    let received = Arc::new(AtomicU64::new(0));

    let mut report = SimReport::default();
    let mut last = sim.initial_command();
    let mut converter = convert::CommandConverter::new();
    let mut last_stamp = Time::default();
    let timeout = Duration::from_secs_f64(config.lockstep_timeout_ms * 1e-3);
    let start = Instant::now();
    let mut pacer = Pacer::new(comanip_sim::MonotonicClock::new(), Duration::from_millis(1));
    let steps = (duration_s * 1000.0).round() as u64;
    // Publish the initial state so the services can start from it.
    let mut stamp = Time::from_nanos(0);
    state_pub.put(&convert::robot_state(&sim.robot_state(), stamp, 0, &frames.base))?;
    while report.steps < steps && !shutdown.is_triggered() {
        // The command answering the state at `stamp`: in lockstep wait for it; in real time, as a robot's
        // 1 kHz cycle does, wait for the next tick and take the newest that arrived in the period (draining
        // before the wait gave the driver no time: the command of step k was applied two steps later).
        if config.realtime {
            pacer.wait();
        }
        let deadline = Instant::now() + timeout;
        let mut answered = false;
        loop {
            let next = if config.realtime {
                commands.try_recv()
            } else {
                let left = deadline.saturating_duration_since(Instant::now());
                if answered || left.is_zero() {
                    commands.try_recv()
                } else {
                    commands.recv_timeout(left)
                }
            };
            let Some(cmd) = next else { break };
            received.fetch_add(1, Ordering::Relaxed);
            let cmd: RobotCommand = cmd.message;
            if cmd.header.stamp >= last_stamp {
                last_stamp = cmd.header.stamp;
                last = converter.command(&cmd, &sim.robot_state());
            }
            if cmd.header.stamp >= stamp {
                answered = true;
            }
        }
        if !answered {
            report.late_commands += 1;
        }
        // (In real time, paced above.)
        if !config.realtime
            && let Some(speed) = config.max_speed
        {
            let due = start + Duration::from_secs_f64(sim.time_s() / speed);
            if let Some(ahead) = due.checked_duration_since(Instant::now())
                && ahead > Duration::from_millis(1)
            {
                std::thread::sleep(ahead);
            }
        }
        let out = sim.step(&last);
        report.steps += 1;
        stamp = Time::from_nanos(out.time_ns());
        ft_pub.put(&convert::ft_raw(&out.ft_raw, stamp, &frames.sensor))?;
        truth_pub.put(&convert::truth(&out.truth, stamp))?;
        clock_pub.put(&Clock { clock: stamp })?;
        if let Some(tf_pub) = tf_pub.as_mut()
            && out.step % TF_EVERY_STEPS == 0
        {
            convert::update_tf(&mut tf, &out.robot, tip_offset, out.truth.hand, stamp);
            tf_pub.put(&tf)?;
        }
        // The state last: in lockstep it is what the driver answers.
        state_pub.put(&convert::robot_state(&out.robot, stamp, out.step, &frames.base))?;
    }
    report.simulated_s = sim.time_s();
    report.wall_s = start.elapsed().as_secs_f64();
    report.commands = received.load(Ordering::Relaxed);
    report.rejected_commands = sim.rejected_commands();
    if config.linger {
        shutdown.wait();
    }
    Ok(report)
}
