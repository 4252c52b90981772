//! The bus benchmark (`comanip bench bus`): CDR encode/decode cost and pub/sub round trips.
//!
//! Round trips run between two processes: this one pings on `comanip/<cell>/bench/ping`, a second process
//! ([`serve_pong`]) publishes every ping back on `comanip/<cell>/bench/pong` from its subscriber callback. The
//! command line starts the second process and, for the "busy" figures, low-priority CPU burners that keep both
//! cores from idling (on a small VM an idle core's wake-up adds to every round trip).
//!
//! How a round trip is timed ([`Wait`]): the clock starts before the ping's `put` and, for the reported
//! figures ([`Wait::Block`]), stops at the first instruction of the pong's subscriber callback (zenoh's
//! receive thread), with the pinging thread blocked on the pong channel meanwhile: the bus's round trip, as a
//! service that handles samples in its callback sees it, without the pinging thread's own futex wake-up.
//! Two comparison rows for 64 B: [`Wait::Wakeup`] stops the clock when the blocked pinging thread has woken
//! (the method of earlier reports: the wake-up is counted), [`Wait::BusyPoll`] polls the channel for
//! [`SPIN`] (yielding between polls) before blocking, as `z_ping`-style benchmarks keep their thread hot.
//!
//! Two more references, measured in the same run with the rows interleaved ([`interleaved_round_trips`]) so
//! that every row sees the same machine state: the same round trip over zenoh's low-latency unicast transport
//! ([`LOWLATENCY_CFG`], a second session pair: it has no QoS priorities, so comanip does not use it by
//! default), and the machine's floor, a raw UDP datagram out and back between the same two processes
//! ([`UdpPinger`] against [`serve_udp_echo`]) with as many thread wake-ups as the zenoh round trip.
//!
//! What they showed on the 2-core VM (5000 / 3000 samples per row, one run each, 2026-12-16; us, 64 B):
//!
//! | setting | zenoh p50 / p99 idle | busy | low-latency busy | UDP floor busy |
//! |---|---|---|---|---|
//! | default (tcp) | 111 / 159 | 105 / 3083 | 86 / 2353 | 14 / 34 |
//! | `--link unixsock` | 102 / 157 | 120 / 1121 | 82 / 145 | 14 / 31 |
//! | `--link udp` | 126 / 184 | 110 / 169 | 96 / 156 | 14 / 30 |
//! | `chrt -f 10` (SCHED_FIFO; burners normal) | 132 / 177 | 136 / 180 | 112 / 145 | 28 / 45 |
//! | `taskset -c 1` (all on one core, burners too) | 98 / 138 | 101 / 135 | 93 / 134 | 15 / 32 |
//!
//! So the millisecond tail under load is scheduling (zenoh's several threads against the burners across
//! cores): it goes with real-time priority or one core. The median is zenoh's own cost per round trip on this
//! VM, 85-135 us on every link, 6-10 times the raw socket's, even with every thread on one core.

use std::fmt;
use std::net::{Ipv4Addr, SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use comanip_protocol::msgs::{ImpedancePlan, ImpedanceStep, PlannedTrajectory};
use comanip_protocol::ros::{Header, Point, Time, Vector3, WrenchStamped};
use comanip_protocol::{Priority, Qos, decode, encode, encode_into};
use serde::Serialize;

use crate::publisher::{Declared, declare_publisher, source_gid};
use crate::subscriber;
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
    /// Pings lost over all runs of the default transport.
    pub lost: usize,
    /// Round trip of a 64-byte payload with idle CPUs over zenoh's low-latency unicast transport
    /// ([`LOWLATENCY_CFG`] at both ends): median, us.
    pub roundtrip_64b_idle_lowlatency_p50_us: f64,
    /// ... 99th percentile, us.
    pub roundtrip_64b_idle_lowlatency_p99_us: f64,
    /// The same for a plan-sized payload: median, us.
    pub roundtrip_plan_idle_lowlatency_p50_us: f64,
    /// ... 99th percentile, us.
    pub roundtrip_plan_idle_lowlatency_p99_us: f64,
    /// Round trip of a 64-byte payload with busy CPUs over the low-latency transport: median, us.
    pub roundtrip_64b_busy_lowlatency_p50_us: f64,
    /// ... 99th percentile, us.
    pub roundtrip_64b_busy_lowlatency_p99_us: f64,
    /// The same for a plan-sized payload: median, us.
    pub roundtrip_plan_busy_lowlatency_p50_us: f64,
    /// ... 99th percentile, us.
    pub roundtrip_plan_busy_lowlatency_p99_us: f64,
    /// Pings lost over all runs of the low-latency transport.
    pub lowlatency_lost: usize,
    /// The machine's floor: a raw UDP round trip of 64 bytes between the same two processes
    /// ([`UdpPinger`] against [`serve_udp_echo`]) with idle CPUs: median, us.
    pub floor_udp_64b_idle_p50_us: f64,
    /// ... 99th percentile, us.
    pub floor_udp_64b_idle_p99_us: f64,
    /// The same with busy CPUs: median, us.
    pub floor_udp_64b_busy_p50_us: f64,
    /// ... 99th percentile, us.
    pub floor_udp_64b_busy_p99_us: f64,
    /// Datagrams lost (no echo within a second) over both UDP runs.
    pub floor_udp_lost: usize,
    /// `roundtrip_64b_idle_p50_us` over `floor_udp_64b_idle_p50_us` (dimensionless).
    pub zenoh_over_floor_64b_idle_p50: f64,
    /// `roundtrip_64b_busy_p50_us` over `floor_udp_64b_busy_p50_us` (dimensionless).
    pub zenoh_over_floor_64b_busy_p50: f64,
    /// `roundtrip_64b_idle_lowlatency_p50_us` over `floor_udp_64b_idle_p50_us` (dimensionless).
    pub zenoh_over_floor_64b_idle_lowlatency_p50: f64,
    /// `roundtrip_64b_busy_lowlatency_p50_us` over `floor_udp_64b_busy_p50_us` (dimensionless).
    pub zenoh_over_floor_64b_busy_lowlatency_p50: f64,
}

/// A row of the round-trip table: its name, then p50 and p99 of the default and the low-latency transport.
type Row<'a> = (&'a str, (f64, f64), (f64, f64));

impl fmt::Display for BusReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "CDR WrenchStamped   encode {:>8.0} ns   decode+validate {:>8.0} ns",
            self.encode_wrench_ns, self.decode_wrench_ns
        )?;
        writeln!(
            f,
            "round trip between two processes on loopback, {} samples each, rows interleaved (us; zenoh timed to \
             the pong's callback, UDP to the pinger's return from recv; polling: {:.0} us before blocking; \
             wake-up: timed when the pinger has woken):",
            self.roundtrip_samples, self.roundtrip_spin_us
        )?;
        writeln!(
            f,
            "{:<42} {:>21} {:>21}",
            "", "zenoh default", "zenoh low-latency"
        )?;
        writeln!(
            f,
            "{:<42} {:>10} {:>10} {:>10} {:>10}",
            "payload / CPUs", "p50", "p99", "p50", "p99"
        )?;
        let plan_idle = format!("plan {} B, idle", self.plan_payload_bytes);
        let plan_busy = format!("plan {} B, busy", self.plan_payload_bytes);
        let none = (f64::NAN, f64::NAN);
        let rows: [Row<'_>; 10] = [
            (
                "64 B, idle",
                (self.roundtrip_64b_idle_p50_us, self.roundtrip_64b_idle_p99_us),
                (
                    self.roundtrip_64b_idle_lowlatency_p50_us,
                    self.roundtrip_64b_idle_lowlatency_p99_us,
                ),
            ),
            (
                &plan_idle,
                (self.roundtrip_plan_idle_p50_us, self.roundtrip_plan_idle_p99_us),
                (
                    self.roundtrip_plan_idle_lowlatency_p50_us,
                    self.roundtrip_plan_idle_lowlatency_p99_us,
                ),
            ),
            (
                "64 B, busy",
                (self.roundtrip_64b_busy_p50_us, self.roundtrip_64b_busy_p99_us),
                (
                    self.roundtrip_64b_busy_lowlatency_p50_us,
                    self.roundtrip_64b_busy_lowlatency_p99_us,
                ),
            ),
            (
                &plan_busy,
                (self.roundtrip_plan_busy_p50_us, self.roundtrip_plan_busy_p99_us),
                (
                    self.roundtrip_plan_busy_lowlatency_p50_us,
                    self.roundtrip_plan_busy_lowlatency_p99_us,
                ),
            ),
            (
                "64 B, idle, polling",
                (
                    self.roundtrip_64b_idle_polling_p50_us,
                    self.roundtrip_64b_idle_polling_p99_us,
                ),
                none,
            ),
            (
                "64 B, busy, polling",
                (
                    self.roundtrip_64b_busy_polling_p50_us,
                    self.roundtrip_64b_busy_polling_p99_us,
                ),
                none,
            ),
            (
                "64 B, idle, wake-up",
                (
                    self.roundtrip_64b_idle_wakeup_p50_us,
                    self.roundtrip_64b_idle_wakeup_p99_us,
                ),
                none,
            ),
            (
                "64 B, busy, wake-up",
                (
                    self.roundtrip_64b_busy_wakeup_p50_us,
                    self.roundtrip_64b_busy_wakeup_p99_us,
                ),
                none,
            ),
            (
                "raw UDP (the machine's floor), 64 B, idle",
                (self.floor_udp_64b_idle_p50_us, self.floor_udp_64b_idle_p99_us),
                none,
            ),
            (
                "raw UDP (the machine's floor), 64 B, busy",
                (self.floor_udp_64b_busy_p50_us, self.floor_udp_64b_busy_p99_us),
                none,
            ),
        ];
        let cell = |x: f64| {
            if x.is_nan() {
                format!("{:>10}", "-")
            } else {
                format!("{x:>10.1}")
            }
        };
        for (name, (p50, p99), (ll50, ll99)) in rows {
            writeln!(
                f,
                "{name:<42} {} {} {} {}",
                cell(p50),
                cell(p99),
                cell(ll50),
                cell(ll99)
            )?;
        }
        writeln!(
            f,
            "zenoh 64 B p50 over the UDP floor's: idle {:.1}x (low-latency {:.1}x), busy {:.1}x (low-latency {:.1}x)",
            self.zenoh_over_floor_64b_idle_p50,
            self.zenoh_over_floor_64b_idle_lowlatency_p50,
            self.zenoh_over_floor_64b_busy_p50,
            self.zenoh_over_floor_64b_busy_lowlatency_p50
        )?;
        write!(
            f,
            "lost pings: {} (low-latency {}, UDP {})",
            self.lost, self.lowlatency_lost, self.floor_udp_lost
        )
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
    let pong = RawPublisher::new(Declared {
        inner: declare_publisher(bus.session(), key.clone(), &BENCH_QOS)?,
        key,
        gid: source_gid(bus.session()),
        graph: None,
        alias: None,
    });
    // On the session's plain keys in either mode: the benchmark's streams are no ROS topics.
    subscriber::raw(bus.session(), bench_key(bus, "ping"), false, move |sample| {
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

/// The `--cfg KEY:VALUE` overrides that select zenoh's low-latency unicast transport (no QoS priorities, which it
/// does not support); both ends of a link must carry them.
pub const LOWLATENCY_CFG: [&str; 2] = [
    "transport/unicast/lowlatency:true",
    "transport/unicast/qos/enabled:false",
];

/// How long a ping waits for its pong before it counts as lost.
pub const PING_TIMEOUT: Duration = Duration::from_secs(1);

/// Pings each row of [`interleaved_round_trips`] sends before moving to the next row.
pub const CHUNK: usize = 250;

/// The pinging end of a round trip over the bus: publishes pings and receives the pongs of a [`serve_pong`].
pub struct Pinger {
    ping: RawPublisher,
    /// Pongs with the instant their callback started.
    pongs: flume::Receiver<(Instant, Vec<u8>)>,
    _subscription: Subscription,
}

impl Pinger {
    /// Declares the ping publisher and the pong subscriber on `bus`.
    pub fn new(bus: &Bus) -> Result<Self, BusError> {
        let key = bench_key(bus, "ping");
        let ping = RawPublisher::new(Declared {
            inner: declare_publisher(bus.session(), key.clone(), &BENCH_QOS)?,
            key,
            gid: source_gid(bus.session()),
            graph: None,
            alias: None,
        });
        let (tx, pongs) = flume::bounded(1024);
        let subscription = subscriber::raw(bus.session(), bench_key(bus, "pong"), false, move |sample| {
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
    /// [`Wait::Wakeup`], to the pinging thread's return from the channel). None when no pong came in `timeout`.
    pub fn round_trip(&self, payload: &[u8], timeout: Duration, wait: Wait) -> Option<Duration> {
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

/// Binds a UDP socket on 127.0.0.1 (a port the OS picks) and echoes every datagram to its sender from a thread
/// of its own blocked in `recv_from`, for as long as the process runs; returns the socket's address. The
/// machine's floor for [`UdpPinger`].
pub fn serve_udp_echo() -> std::io::Result<SocketAddr> {
    let socket = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0))?;
    let address = socket.local_addr()?;
    std::thread::Builder::new()
        .name("udp-echo".into())
        .spawn(move || {
            let mut buffer = vec![0u8; 65_536];
            loop {
                match socket.recv_from(&mut buffer) {
                    Ok((n, from)) => {
                        let _ = socket.send_to(&buffer[..n], from);
                    }
                    // Nothing here is expected to fail; do not spin if something does.
                    Err(_) => std::thread::sleep(Duration::from_millis(1)),
                }
            }
        })?;
    Ok(address)
}

/// The pinging end of a raw UDP round trip against a [`serve_udp_echo`]: no middleware, one socket each side.
pub struct UdpPinger {
    socket: UdpSocket,
    /// The receive buffer, kept between pings (grown to the largest payload seen).
    buffer: std::cell::RefCell<Vec<u8>>,
}

impl UdpPinger {
    /// A socket on 127.0.0.1 connected to the echo at `echo`.
    pub fn new(echo: SocketAddr) -> std::io::Result<Self> {
        let socket = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0))?;
        socket.connect(echo)?;
        Ok(Self {
            socket,
            buffer: std::cell::RefCell::new(Vec::new()),
        })
    }

    /// One datagram out and back: the time from before the `send` to the pinging thread's return from the
    /// blocking `recv` of the matching echo (as many thread wake-ups as a zenoh [`Wait::Block`] round trip: the
    /// echo thread's and this one's). None when none came in `timeout`.
    pub fn round_trip(&self, payload: &[u8], timeout: Duration) -> Option<Duration> {
        let mut buffer = self.buffer.borrow_mut();
        if buffer.len() < payload.len() + 1 {
            buffer.resize(payload.len() + 1, 0);
        }
        self.socket.set_read_timeout(Some(timeout)).ok()?;
        let start = Instant::now();
        self.socket.send(payload).ok()?;
        loop {
            let n = self.socket.recv(&mut buffer).ok()?;
            let elapsed = start.elapsed();
            if n == payload.len() && buffer[..8] == payload[..8] {
                return Some(elapsed);
            }
            // An echo of an earlier ping that timed out: wait on for this one, within the timeout.
            let left = timeout.checked_sub(elapsed).filter(|d| !d.is_zero())?;
            self.socket.set_read_timeout(Some(left)).ok()?;
        }
    }
}

/// What one row of [`interleaved_round_trips`] pings.
#[derive(Clone, Copy)]
pub enum Probe<'a> {
    /// A zenoh session's [`Pinger`], waiting as the [`Wait`] says.
    Zenoh(&'a Pinger, Wait),
    /// Raw UDP.
    Udp(&'a UdpPinger),
}

impl Probe<'_> {
    fn round_trip(&self, payload: &[u8]) -> Option<Duration> {
        match self {
            Probe::Zenoh(pinger, wait) => pinger.round_trip(payload, PING_TIMEOUT, *wait),
            Probe::Udp(pinger) => pinger.round_trip(payload, PING_TIMEOUT),
        }
    }
}

/// `samples` round trips of each `(probe, payload_bytes)` row (payloads at least 8 bytes), the rows taking
/// turns [`CHUNK`] pings at a time so that all of them see the same machine state. Each row first sends a tenth
/// more pings that warm up caches and routes and are not counted; pings follow each other without a pause.
pub fn interleaved_round_trips(rows: &[(Probe<'_>, usize)], samples: usize) -> Vec<RoundTrip> {
    let warmup = samples / 10;
    let total = samples + warmup;
    let mut payloads: Vec<Vec<u8>> = rows.iter().map(|&(_, n)| vec![0xa5u8; n.max(8)]).collect();
    let mut times: Vec<Vec<f64>> = rows.iter().map(|_| Vec::with_capacity(samples)).collect();
    let mut lost = vec![0; rows.len()];
    // Unique over all rows, so that a late pong of one row never matches another's ping.
    let mut sequence = 0u64;
    let mut done = 0;
    while done < total {
        let n = CHUNK.min(total - done);
        for (r, (probe, _)) in rows.iter().enumerate() {
            for i in done..done + n {
                sequence += 1;
                payloads[r][..8].copy_from_slice(&sequence.to_le_bytes());
                match probe.round_trip(&payloads[r]) {
                    Some(t) if i >= warmup => times[r].push(t.as_secs_f64() * 1e6),
                    Some(_) => {}
                    None => lost[r] += 1,
                }
            }
        }
        done += n;
    }
    payloads
        .iter()
        .zip(&mut times)
        .zip(lost)
        .map(|((payload, times), lost)| RoundTrip {
            payload_bytes: payload.len(),
            samples: times.len(),
            p50_us: quantile(times, 0.5),
            p99_us: quantile(times, 0.99),
            lost,
        })
        .collect()
}
