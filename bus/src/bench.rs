//! The bus benchmark (`comanip bench bus`): CDR encode/decode cost and pub/sub round trips.
//!
//! Round trips run between two processes: this one pings on `comanip/<cell>/bench/ping`, a second process
//! ([`serve_pong`]) publishes every ping back on `comanip/<cell>/bench/pong` from its subscriber callback. The
//! command line starts the second process and, for the "busy" figures, low-priority CPU burners that keep both
//! cores from idling (on these VMs an idle core's wake-up adds about 100 us; REFERENCE section 6).
//!
//! How a round trip is timed ([`Wait`]): the clock starts before the ping's `put` and, for the reported
//! figures ([`Wait::Block`]), stops at the first instruction of the pong's subscriber callback (zenoh's
//! receive thread), with the pinging thread blocked on the pong channel meanwhile: the bus's round trip, as a
//! service that handles samples in its callback sees it, without the pinging thread's own futex wake-up.
//! Two comparison rows for 64 B: [`Wait::Wakeup`] stops the clock when the blocked pinging thread has woken
//! (the method of earlier reports: the wake-up is counted), [`Wait::BusyPoll`] polls the channel for
//! [`SPIN`] (yielding between polls) before blocking, as `z_ping`-style benchmarks keep their thread hot.
//! On this 2-core VM with other load, polling took the core from zenoh's receive threads and, in three of
//! four runs, lengthened the tail (p99 0.13-2.9 ms against 51-126 us blocking), so it is not the reported
//! method.

use std::fmt;
use std::time::{Duration, Instant};

use comanip_protocol::msgs::{ImpedancePlan, ImpedanceStep, PlannedTrajectory};
use comanip_protocol::ros::{Header, Point, Time, Vector3, WrenchStamped};
use comanip_protocol::{Priority, Qos, decode, encode, encode_into};
use serde::Serialize;

use crate::publisher::declare_publisher;
use crate::{Bus, BusError, RawPublisher, Subscription};

/// How long the pinging thread polls the pong channel before blocking ([`Wait::BusyPoll`]).
pub const SPIN: Duration = Duration::from_micros(200);

/// How the pinging thread waits for a pong and where the clock stops.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Wait {
    /// Block on the channel; time at the pong's callback (the reported figures).
    Block,
    /// Poll the channel for [`SPIN`], yielding between polls, then block; time at the pong's callback.
    BusyPoll,
    /// Block on the channel; time when the pinging thread has woken (earlier reports' method).
    Wakeup,
}

const BENCH_QOS: Qos = Qos {
    priority: Priority::DataHigh,
    express: true,
    drop_when_congested: false,
};

/// Median and 99th percentile of round trips of one payload size.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct RoundTrip {
    /// Payload size, bytes.
    pub payload_bytes: usize,
    /// Round trips measured.
    pub samples: usize,
    /// Median, us.
    pub p50_us: f64,
    /// 99th percentile, us.
    pub p99_us: f64,
    /// Pings that got no pong within a second.
    pub lost: usize,
}

/// Everything `comanip bench bus` measures; JSON keys name each figure with its unit.
#[derive(Debug, Clone, Default, Serialize)]
pub struct BusReport {
    /// Median time to encode a `WrenchStamped` into a reused buffer, ns.
    pub encode_wrench_ns: f64,
    /// Median time to decode and validate it, ns.
    pub decode_wrench_ns: f64,
    /// Size of the plan-sized payload: a 20-step plan with two planned trajectories, bytes.
    pub plan_payload_bytes: usize,
    /// Round trip of a 64-byte payload with idle CPUs: median, us.
    pub roundtrip_64b_idle_p50_us: f64,
    /// ... 99th percentile, us.
    pub roundtrip_64b_idle_p99_us: f64,
    /// Round trip of a plan-sized payload with idle CPUs: median, us.
    pub roundtrip_plan_idle_p50_us: f64,
    /// ... 99th percentile, us.
    pub roundtrip_plan_idle_p99_us: f64,
    /// Round trip of a 64-byte payload with busy CPUs: median, us.
    pub roundtrip_64b_busy_p50_us: f64,
    /// ... 99th percentile, us.
    pub roundtrip_64b_busy_p99_us: f64,
    /// Round trip of a plan-sized payload with busy CPUs: median, us.
    pub roundtrip_plan_busy_p50_us: f64,
    /// ... 99th percentile, us.
    pub roundtrip_plan_busy_p99_us: f64,
    /// Round trip of a 64-byte payload with idle CPUs, the pinging thread polling the pong channel for
    /// [`SPIN`] before blocking ([`Wait::BusyPoll`]): median, us.
    pub roundtrip_64b_idle_polling_p50_us: f64,
    /// ... 99th percentile, us.
    pub roundtrip_64b_idle_polling_p99_us: f64,
    /// The same with busy CPUs: median, us.
    pub roundtrip_64b_busy_polling_p50_us: f64,
    /// ... 99th percentile, us.
    pub roundtrip_64b_busy_polling_p99_us: f64,
    /// Round trip of a 64-byte payload with idle CPUs timed when the blocked pinging thread has woken
    /// ([`Wait::Wakeup`], the earlier method): median, us.
    pub roundtrip_64b_idle_wakeup_p50_us: f64,
    /// ... 99th percentile, us.
    pub roundtrip_64b_idle_wakeup_p99_us: f64,
    /// The same with busy CPUs: median, us.
    pub roundtrip_64b_busy_wakeup_p50_us: f64,
    /// ... 99th percentile, us.
    pub roundtrip_64b_busy_wakeup_p99_us: f64,
    /// How long the pinging thread polls before blocking in the `polling` figures, us.
    pub roundtrip_spin_us: f64,
    /// Round trips measured per figure.
    pub roundtrip_samples: usize,
    /// Pings lost over all runs.
    pub lost: usize,
}

impl fmt::Display for BusReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "CDR WrenchStamped   encode {:>8.0} ns   decode+validate {:>8.0} ns",
            self.encode_wrench_ns, self.decode_wrench_ns
        )?;
        writeln!(
            f,
            "round trip between two processes on loopback, {} samples each (us; timed to the pong's callback; \
             polling: {:.0} us before blocking; wake-up: timed when the pinger has woken):",
            self.roundtrip_samples, self.roundtrip_spin_us
        )?;
        writeln!(f, "{:<22} {:>10} {:>10}", "payload / CPUs", "p50", "p99")?;
        let rows = [
            (
                "64 B, idle",
                self.roundtrip_64b_idle_p50_us,
                self.roundtrip_64b_idle_p99_us,
            ),
            (
                &*format!("plan {} B, idle", self.plan_payload_bytes),
                self.roundtrip_plan_idle_p50_us,
                self.roundtrip_plan_idle_p99_us,
            ),
            (
                "64 B, busy",
                self.roundtrip_64b_busy_p50_us,
                self.roundtrip_64b_busy_p99_us,
            ),
            (
                &*format!("plan {} B, busy", self.plan_payload_bytes),
                self.roundtrip_plan_busy_p50_us,
                self.roundtrip_plan_busy_p99_us,
            ),
            (
                "64 B, idle, polling",
                self.roundtrip_64b_idle_polling_p50_us,
                self.roundtrip_64b_idle_polling_p99_us,
            ),
            (
                "64 B, busy, polling",
                self.roundtrip_64b_busy_polling_p50_us,
                self.roundtrip_64b_busy_polling_p99_us,
            ),
            (
                "64 B, idle, wake-up",
                self.roundtrip_64b_idle_wakeup_p50_us,
                self.roundtrip_64b_idle_wakeup_p99_us,
            ),
            (
                "64 B, busy, wake-up",
                self.roundtrip_64b_busy_wakeup_p50_us,
                self.roundtrip_64b_busy_wakeup_p99_us,
            ),
        ];
        for (name, p50, p99) in rows {
            writeln!(f, "{name:<22} {p50:>10.1} {p99:>10.1}")?;
        }
        write!(f, "lost pings: {}", self.lost)
    }
}

/// A TCP endpoint on loopback with a port the OS just reported free (`tcp/127.0.0.1:PORT`), for a benchmark's
/// own router.
pub fn free_loopback_endpoint() -> std::io::Result<String> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    Ok(format!("tcp/127.0.0.1:{port}"))
}

/// The 1-minute load average from `/proc/loadavg` (None off Linux), printed beside timing figures.
pub fn load_average_1min() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// The `q`-quantile of `samples` (sorted in place), nearest rank.
pub fn quantile(samples: &mut [f64], q: f64) -> f64 {
    if samples.is_empty() {
        return f64::NAN;
    }
    samples.sort_by(f64::total_cmp);
    let rank = ((q * samples.len() as f64).ceil() as usize).clamp(1, samples.len());
    samples[rank - 1]
}

/// Median encode and decode(+validate) times of a `WrenchStamped`, ns, over `n` repetitions in batches.
pub fn cdr_wrench_ns(n: usize) -> (f64, f64) {
    let mut msg = WrenchStamped {
        header: Header::new(
            Time {
                sec: 12,
                nanosec: 345,
            },
            "ft_sensor",
        ),
        ..Default::default()
    };
    msg.wrench.force = Vector3::new(1.0, 2.0, -30.0);
    let mut buffer = Vec::with_capacity(128);
    let batch = 1000;
    let (mut enc, mut dec) = (Vec::new(), Vec::new());
    for _ in 0..(n / batch).max(1) {
        let t = Instant::now();
        for i in 0..batch {
            msg.wrench.torque.x = i as f64;
            let _ = encode_into(std::hint::black_box(&msg), &mut buffer);
        }
        enc.push(t.elapsed().as_nanos() as f64 / batch as f64);
        let t = Instant::now();
        for _ in 0..batch {
            let _ = std::hint::black_box(decode::<WrenchStamped>(std::hint::black_box(&buffer)));
        }
        dec.push(t.elapsed().as_nanos() as f64 / batch as f64);
    }
    (quantile(&mut enc, 0.5), quantile(&mut dec, 0.5))
}

/// Size of a plan-sized payload: a 20-step plan with two 21-point trajectories, encoded.
pub fn plan_payload_bytes() -> usize {
    let trajectory = PlannedTrajectory {
        mode: "goal".into(),
        belief: 0.5,
        position: vec![Point::default(); 21],
        position_variance: vec![Vector3::default(); 21],
    };
    let plan = ImpedancePlan {
        step_dt: 0.02,
        valid_for: 0.1,
        steps: vec![
            ImpedanceStep {
                mass: [10.0; 6],
                damping: [1000.0; 6],
                ..Default::default()
            };
            20
        ],
        trajectories: vec![trajectory.clone(), trajectory],
        ..Default::default()
    };
    encode(&plan).map_or(0, |b| b.len())
}

fn bench_key(bus: &Bus, what: &str) -> String {
    format!("comanip/{}/bench/{what}", bus.cell())
}

/// Answers every ping with a pong carrying the same payload, until the returned subscription is dropped.
pub fn serve_pong(bus: &Bus) -> Result<Subscription, BusError> {
    let key = bench_key(bus, "pong");
    let pong = RawPublisher::new(declare_publisher(bus.session(), key.clone(), &BENCH_QOS)?, key);
    bus.subscribe_raw(&bench_key(bus, "ping"), move |sample| {
        let _ = pong.put(&sample.payload);
    })
}

/// Sends pings until the first pong returns (routes between fresh sessions take a while), at most `timeout`.
pub fn wait_for_pong(bus: &Bus, timeout: Duration) -> Result<bool, BusError> {
    let run = Pinger::new(bus)?;
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if run
            .round_trip(&[0u8; 16], Duration::from_millis(100), Wait::Block)
            .is_some()
        {
            return Ok(true);
        }
    }
    Ok(false)
}

struct Pinger {
    ping: RawPublisher,
    /// Pongs with the instant their callback started.
    pongs: flume::Receiver<(Instant, Vec<u8>)>,
    _subscription: Subscription,
}

impl Pinger {
    fn new(bus: &Bus) -> Result<Self, BusError> {
        let key = bench_key(bus, "ping");
        let ping = RawPublisher::new(declare_publisher(bus.session(), key.clone(), &BENCH_QOS)?, key);
        let (tx, pongs) = flume::bounded(1024);
        let subscription = bus.subscribe_raw(&bench_key(bus, "pong"), move |sample| {
            let arrived = Instant::now();
            let _ = tx.try_send((arrived, sample.payload));
        })?;
        Ok(Self {
            ping,
            pongs,
            _subscription: subscription,
        })
    }

    /// One ping; the time from before the `put` to the start of the matching pong's callback (or, with
    /// [`Wait::Wakeup`], to the pinging thread's return from the channel).
    fn round_trip(&self, payload: &[u8], timeout: Duration, wait: Wait) -> Option<Duration> {
        while self.pongs.try_recv().is_ok() {}
        let start = Instant::now();
        self.ping.put(payload).ok()?;
        let deadline = start + timeout;
        let spin_until = match wait {
            Wait::BusyPoll => start + SPIN,
            Wait::Block | Wait::Wakeup => start,
        };
        loop {
            let (arrived, pong) = match self.pongs.try_recv() {
                Ok(p) => p,
                Err(flume::TryRecvError::Disconnected) => return None,
                Err(flume::TryRecvError::Empty) if Instant::now() < spin_until => {
                    // Yield rather than spin in place: the core stays out of idle, but zenoh's receive
                    // thread (or the pong process) can run on it when the other core is taken.
                    std::thread::yield_now();
                    continue;
                }
                Err(flume::TryRecvError::Empty) => {
                    let left = deadline.checked_duration_since(Instant::now())?;
                    self.pongs.recv_timeout(left).ok()?
                }
            };
            if pong.len() == payload.len() && pong[..8] == payload[..8] {
                return Some(match wait {
                    Wait::Wakeup => start.elapsed(),
                    Wait::Block | Wait::BusyPoll => arrived.saturating_duration_since(start),
                });
            }
        }
    }
}

/// `samples` round trips of a `payload_bytes` payload (at least 8) against a running [`serve_pong`], the
/// pinging thread waiting as `wait` says.
pub fn round_trips(
    bus: &Bus,
    payload_bytes: usize,
    samples: usize,
    wait: Wait,
) -> Result<RoundTrip, BusError> {
    let pinger = Pinger::new(bus)?;
    let mut payload = vec![0xa5u8; payload_bytes.max(8)];
    let mut times = Vec::with_capacity(samples);
    let mut lost = 0;
    for i in 0..samples + samples / 10 {
        payload[..8].copy_from_slice(&(i as u64).to_le_bytes());
        match pinger.round_trip(&payload, Duration::from_secs(1), wait) {
            // The first tenth warms up caches and routes and is not counted.
            Some(t) if i >= samples / 10 => times.push(t.as_secs_f64() * 1e6),
            Some(_) => {}
            None => lost += 1,
        }
    }
    Ok(RoundTrip {
        payload_bytes: payload.len(),
        samples: times.len(),
        p50_us: quantile(&mut times, 0.5),
        p99_us: quantile(&mut times, 0.99),
        lost,
    })
}
