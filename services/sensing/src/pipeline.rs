//! The pure sensing pipeline: plausibility, tool gravity compensation, tare, transform into the control frame,
//! low-pass. One [`Sensing::process`] per raw sample, allocation-free.
//!
//! Conventions (those of the sim, `sim/src/sensor.rs`): the raw wrench is what the tool puts on the flange
//! (contact + person + disturbance + payload weight), in the sensor frame, which rotates with the tool (the
//! orientation of `robot/state`), torques about the sensor origin, plus bias and drift. The output is the
//! external wrench on the tool without the payload weight, in the robot base frame, torque about the control
//! point (`tool.sensor_to_tcp_m` from the sensor origin).

use comanip_protocol::msgs::SensingFault;

use crate::config::Config;
use crate::filter::Butterworth2;
use crate::math::{Quat, V3, cross, norm, q_normalize, rotate, rotate_inv, scale, sub};

/// One raw F/T sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawSample {
    /// Stamp (robot clock), ns.
    pub stamp_ns: u64,
    /// `[fx, fy, fz, tx, ty, tz]`, sensor frame, N and N m.
    pub wrench: [f64; 6],
}

/// Why a raw sample was not forwarded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Implausible {
    /// A NaN or infinite value (the bus normally rejects these while decoding).
    NonFinite = 0,
    /// The force or torque norm is beyond `plausibility.max_force_n` / `max_torque_nm`.
    OutOfRange = 1,
    /// A channel is at its full scale.
    Saturated = 2,
    /// The force or torque changed by more than the jump limit since the last accepted sample.
    Jump = 3,
}

/// What became of a raw sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// The compensated wrench, control frame, torque about the control point.
    Wrench([f64; 6]),
    /// Accepted, but the start-up tare is not complete: nothing to forward yet.
    Taring,
    /// No robot orientation yet: gravity cannot be compensated.
    NoPose,
    /// Implausible: not forwarded.
    Rejected(Implausible),
}

/// Fault bits of [`SensingSnapshot::faults`]: bit `i` is the protocol's [`SensingFault`] `i` (names in
/// [`FAULT_NAMES`], as `SensingStatus.faults` reports them).
pub mod fault {
    use comanip_protocol::msgs::SensingFault;

    const fn bit(f: SensingFault) -> u32 {
        1 << f as u8
    }
    /// No raw sample within the stale timeout (set by the node's wall-clock watchdog).
    pub const STALE: u32 = bit(SensingFault::Stale);
    /// The start-up tare has not completed.
    pub const NOT_TARED: u32 = bit(SensingFault::NotTared);
    /// No robot state seen (no orientation for gravity compensation).
    pub const NO_ROBOT_STATE: u32 = bit(SensingFault::NoRobotState);
    /// A non-finite sample was seen in the window.
    pub const NON_FINITE: u32 = bit(SensingFault::ImplausibleNonFinite);
    /// An out-of-range sample was seen in the window.
    pub const OUT_OF_RANGE: u32 = bit(SensingFault::ImplausibleOutOfRange);
    /// A saturated sample was seen in the window.
    pub const SATURATED: u32 = bit(SensingFault::ImplausibleSaturated);
    /// A jump was seen in the window.
    pub const JUMP: u32 = bit(SensingFault::ImplausibleJump);
    /// The bus rejected samples it could not decode or validate (NaN) in the window (set by the node).
    pub const DECODE_REJECTED: u32 = bit(SensingFault::DecodeRejected);
    /// A tare was refused in the window: the force was above `tare_max_force_n`.
    pub const TARE_REFUSED_FORCE: u32 = bit(SensingFault::TareRefusedForce);
    /// A tare was refused in the window: the tool moved.
    pub const TARE_REFUSED_MOTION: u32 = bit(SensingFault::TareRefusedMotion);
}

/// Names of the fault bits, bit `i` at index `i`.
pub const FAULT_NAMES: [&str; SensingFault::ALL.len()] = {
    let mut names = [""; SensingFault::ALL.len()];
    let mut i = 0;
    while i < names.len() {
        names[i] = SensingFault::ALL[i].name();
        i += 1;
    }
    names
};

/// Why a requested tare was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TareRefusal {
    /// The force (with the old bias removed) was above `tare_max_force_n`: someone pushes, or the tool touches.
    Force,
    /// The tool moved faster than `tare_max_speed_m_s`.
    Motion,
}

/// The last tare's outcome, for the log and `sensing/status`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TareEvent {
    /// A tare completed: the old and the new bias (sensor frame).
    Accepted {
        /// Bias before.
        old_bias: [f64; 6],
        /// Bias now.
        new_bias: [f64; 6],
    },
    /// A requested tare was refused; the bias is unchanged.
    Refused {
        /// Why.
        reason: TareRefusal,
        /// The force (old bias removed) of the sample that refused it, N.
        force_n: f64,
        /// The tool's speed then, m/s.
        speed_m_s: f64,
        /// The bias kept.
        bias: [f64; 6],
    },
}

/// Counters and state of the pipeline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensingSnapshot {
    /// Bias removed (sensor frame), from the last tare.
    pub bias: [f64; 6],
    /// Raw samples processed.
    pub samples: u64,
    /// Samples not forwarded as implausible.
    pub rejected: u64,
    /// Rejections per [`Implausible`] kind.
    pub rejected_by_kind: [u64; 4],
    /// Tares completed.
    pub tares: u64,
    /// Requested tares refused (force above `tare_max_force_n`, or the tool moving).
    pub tares_refused: u64,
    /// The bias before the last completed tare (sensor frame).
    pub previous_bias: [f64; 6],
    /// Fault bits ([`fault`]): conditions now plus implausible kinds seen since the last
    /// [`Sensing::take_window_faults`].
    pub faults: u32,
}

#[derive(Debug, Clone, Copy)]
struct Tare {
    target: u32,
    count: u32,
    sum: [f64; 6],
    /// A requested tare (not the start-up one): refused under load or motion rather than taken.
    checked: bool,
}

/// The pipeline. Build with [`Sensing::new`]; feed it the robot orientation ([`Sensing::set_pose`]) and every
/// raw sample ([`Sensing::process`]).
#[derive(Debug, Clone)]
pub struct Sensing {
    config: Config,
    orientation: Option<Quat>,
    speed: f64,
    bias: [f64; 6],
    tared: bool,
    tare: Option<Tare>,
    filters: [Butterworth2; 6],
    filter_primed: bool,
    last_accepted: Option<[f64; 6]>,
    consecutive_jumps: u32,
    window_faults: u32,
    stale: bool,
    samples: u64,
    rejected: u64,
    rejected_by_kind: [u64; 4],
    tares: u64,
    tares_refused: u64,
    previous_bias: [f64; 6],
    last_tare: Option<TareEvent>,
}

impl Sensing {
    /// A pipeline with `config` (validate it first); the start-up tare averages the first
    /// `config.tare_samples` samples.
    pub fn new(config: &Config) -> Self {
        let filter = Butterworth2::new(config.cutoff_hz, config.sample_rate_hz);
        Self {
            config: config.clone(),
            orientation: None,
            speed: 0.0,
            bias: [0.0; 6],
            tared: false,
            tare: Some(Tare {
                target: config.tare_samples,
                count: 0,
                sum: [0.0; 6],
                checked: false,
            }),
            filters: [filter; 6],
            filter_primed: false,
            last_accepted: None,
            consecutive_jumps: 0,
            window_faults: 0,
            stale: false,
            samples: 0,
            rejected: 0,
            rejected_by_kind: [0; 4],
            tares: 0,
            tares_refused: 0,
            previous_bias: [0.0; 6],
            last_tare: None,
        }
    }

    /// The latest tool orientation `[x, y, z, w]` (base frame) and linear speed (m/s), from `robot/state`.
    pub fn set_pose(&mut self, orientation: [f64; 4], speed_m_s: f64) {
        if orientation.iter().all(|v| v.is_finite()) {
            self.orientation = Some(q_normalize(orientation));
        }
        self.speed = if speed_m_s.is_finite() {
            speed_m_s
        } else {
            f64::INFINITY
        };
    }

    /// Starts a tare over the next `samples` accepted samples (at rest, nobody touching the tool); the output
    /// keeps using the old bias meanwhile. Once the start-up tare is done, a sample whose force (old bias
    /// removed) is above `tare_max_force_n`, or taken while the tool moves faster than `tare_max_speed_m_s`,
    /// refuses the tare: the bias stays as it was ([`Sensing::last_tare`]).
    pub fn request_tare(&mut self, samples: u32) {
        self.tare = Some(Tare {
            target: samples.max(1),
            count: 0,
            sum: [0.0; 6],
            checked: self.tared,
        });
    }

    /// The outcome of the last tare, if any.
    pub fn last_tare(&self) -> Option<TareEvent> {
        self.last_tare
    }

    /// Whether a tare is collecting samples.
    pub fn taring(&self) -> bool {
        self.tare.is_some()
    }

    /// Marks the sensor stale or fresh (the node's wall-clock watchdog).
    pub fn set_stale(&mut self, stale: bool) {
        self.stale = stale;
    }

    /// Adds fault bits found outside the pipeline (such as [`fault::DECODE_REJECTED`]) to this window.
    pub fn add_window_faults(&mut self, bits: u32) {
        self.window_faults |= bits;
    }

    /// The payload's weight and its torque about the sensor origin, sensor frame, for orientation `q`.
    pub fn payload_wrench(&self, q: Quat) -> [f64; 6] {
        let t = &self.config.tool;
        let weight = rotate_inv(q, scale(t.gravity_m_s2, t.mass_kg));
        let torque = cross(t.com_m, weight);
        [weight[0], weight[1], weight[2], torque[0], torque[1], torque[2]]
    }

    fn plausible(&mut self, w: &[f64; 6]) -> Result<(), Implausible> {
        if w.iter().any(|v| !v.is_finite()) {
            return Err(Implausible::NonFinite);
        }
        let p = &self.config.plausibility;
        let f: V3 = [w[0], w[1], w[2]];
        let t: V3 = [w[3], w[4], w[5]];
        if norm(f) > p.max_force_n || norm(t) > p.max_torque_nm {
            return Err(Implausible::OutOfRange);
        }
        let saturated =
            (0..3).any(|i| f[i].abs() >= p.saturation_force_n[i] || t[i].abs() >= p.saturation_torque_nm[i]);
        if saturated {
            return Err(Implausible::Saturated);
        }
        if let Some(last) = self.last_accepted {
            let df = norm(sub(f, [last[0], last[1], last[2]]));
            let dt = norm(sub(t, [last[3], last[4], last[5]]));
            if df > p.max_jump_force_n || dt > p.max_jump_torque_nm {
                self.consecutive_jumps += 1;
                if self.consecutive_jumps < p.jump_accept_after {
                    return Err(Implausible::Jump);
                }
                // The level has stayed away for long enough: a real step, accept it.
            }
        }
        self.consecutive_jumps = 0;
        Ok(())
    }

    /// Processes one raw sample. Allocates nothing.
    pub fn process(&mut self, sample: &RawSample) -> Outcome {
        self.samples += 1;
        let raw = sample.wrench;
        if let Err(kind) = self.plausible(&raw) {
            self.rejected += 1;
            self.rejected_by_kind[kind as usize] += 1;
            self.window_faults |= match kind {
                Implausible::NonFinite => fault::NON_FINITE,
                Implausible::OutOfRange => fault::OUT_OF_RANGE,
                Implausible::Saturated => fault::SATURATED,
                Implausible::Jump => fault::JUMP,
            };
            return Outcome::Rejected(kind);
        }
        self.last_accepted = Some(raw);
        let Some(q) = self.orientation else {
            return Outcome::NoPose;
        };

        // Gravity compensation: what is left is bias plus the external wrench (sensor frame).
        let payload = self.payload_wrench(q);
        let mut compensated = [0.0; 6];
        for i in 0..6 {
            compensated[i] = raw[i] - payload[i];
        }

        if let Some(tare) = &mut self.tare {
            let moving = self.speed > self.config.tare_max_speed_m_s;
            let external = norm([
                compensated[0] - self.bias[0],
                compensated[1] - self.bias[1],
                compensated[2] - self.bias[2],
            ]);
            let refusal = if !tare.checked {
                None
            } else if external > self.config.tare_max_force_n {
                Some(TareRefusal::Force)
            } else if moving {
                Some(TareRefusal::Motion)
            } else {
                None
            };
            if let Some(reason) = refusal {
                self.tare = None;
                self.tares_refused += 1;
                self.window_faults |= match reason {
                    TareRefusal::Force => fault::TARE_REFUSED_FORCE,
                    TareRefusal::Motion => fault::TARE_REFUSED_MOTION,
                };
                self.last_tare = Some(TareEvent::Refused {
                    reason,
                    force_n: external,
                    speed_m_s: self.speed,
                    bias: self.bias,
                });
            } else {
                // The start-up tare leaves out samples taken while the tool moves.
                if !moving {
                    for (sum, c) in tare.sum.iter_mut().zip(compensated) {
                        *sum += c;
                    }
                    tare.count += 1;
                }
                if tare.count >= tare.target {
                    let n = f64::from(tare.count);
                    self.previous_bias = self.bias;
                    for i in 0..6 {
                        self.bias[i] = tare.sum[i] / n;
                    }
                    self.tare = None;
                    self.tared = true;
                    self.tares += 1;
                    self.last_tare = Some(TareEvent::Accepted {
                        old_bias: self.previous_bias,
                        new_bias: self.bias,
                    });
                }
            }
        }
        if !self.tared {
            return Outcome::Taring;
        }

        // Into the control frame: rotate into the base frame, torque about the control point.
        let f_s: V3 = [
            compensated[0] - self.bias[0],
            compensated[1] - self.bias[1],
            compensated[2] - self.bias[2],
        ];
        let t_s: V3 = [
            compensated[3] - self.bias[3],
            compensated[4] - self.bias[4],
            compensated[5] - self.bias[5],
        ];
        let t_tcp = sub(t_s, cross(self.config.tool.sensor_to_tcp_m, f_s));
        let f_b = rotate(q, f_s);
        let t_b = rotate(q, t_tcp);
        let control = [f_b[0], f_b[1], f_b[2], t_b[0], t_b[1], t_b[2]];

        if !self.filter_primed {
            for (filter, &x) in self.filters.iter_mut().zip(&control) {
                filter.reset_to(x);
            }
            self.filter_primed = true;
        }
        let mut out = [0.0; 6];
        for i in 0..6 {
            out[i] = self.filters[i].update(control[i]);
        }
        Outcome::Wrench(out)
    }

    /// Counters and faults now (the implausible kinds since the last [`Sensing::take_window_faults`]).
    pub fn snapshot(&self) -> SensingSnapshot {
        let mut faults = self.window_faults;
        if self.stale {
            faults |= fault::STALE;
        }
        if !self.tared {
            faults |= fault::NOT_TARED;
        }
        if self.orientation.is_none() {
            faults |= fault::NO_ROBOT_STATE;
        }
        SensingSnapshot {
            bias: self.bias,
            samples: self.samples,
            rejected: self.rejected,
            rejected_by_kind: self.rejected_by_kind,
            tares: self.tares,
            tares_refused: self.tares_refused,
            previous_bias: self.previous_bias,
            faults,
        }
    }

    /// The snapshot, then starts a new reporting window for the implausible-sample faults.
    pub fn take_window_faults(&mut self) -> SensingSnapshot {
        let s = self.snapshot();
        self.window_faults = 0;
        s
    }
}
