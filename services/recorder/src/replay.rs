//! Replay: publishes a recorded file back onto the bus with its original timing (by log time, scaled by a
//! rate), so intent and the planner can run on recorded data.

use std::collections::HashMap;
use std::fmt;
use std::path::Path;
use std::time::{Duration, Instant};

use comanip_bus::{Bus, RawPublisher, Shutdown};
use comanip_protocol::streams;
use serde::Serialize;
use zenoh::key_expr::KeyExpr;

use crate::{Error, Log};

/// How to replay.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayOptions {
    /// Speed: 2.0 plays twice as fast. Allowed (0, 1000].
    pub rate: f64,
    /// Start again from the beginning at the end, until shutdown.
    pub looped: bool,
    /// Only streams whose key in the replaying cell (`comanip/<cell>/<stream>`) intersects this key expression.
    pub keys: Option<String>,
    /// Wait this long after declaring the publishers before the first message, so zenoh's routes to
    /// subscribers in other processes are up (they take 7-120 ms; a message sent before is lost).
    pub warmup: Duration,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        Self {
            rate: 1.0,
            looped: false,
            keys: None,
            warmup: Duration::from_millis(500),
        }
    }
}

/// What a replay did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayReport {
    /// Messages published (all loops).
    pub published: u64,
    /// Messages on channels that are no comanip stream or that the key filter excludes, per pass.
    pub skipped: u64,
    /// Passes through the file.
    pub passes: u64,
    /// Wall time, s.
    pub wall_s: f64,
    /// Median of how late a message was sent after its scheduled time, us.
    pub late_p50_us: f64,
    /// 99th percentile of the lateness, us.
    pub late_p99_us: f64,
    /// Largest lateness, us.
    pub late_max_us: f64,
    /// Messages published per topic in the replaying cell.
    pub per_key: Vec<(String, u64)>,
}

impl fmt::Display for ReplayReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "published {} messages in {:.2} s ({} passes), skipped {}",
            self.published, self.wall_s, self.passes, self.skipped
        )?;
        writeln!(
            f,
            "send lateness: p50 {:.0} us, p99 {:.0} us, max {:.0} us",
            self.late_p50_us, self.late_p99_us, self.late_max_us
        )?;
        for (key, n) in &self.per_key {
            writeln!(f, "  {key:<40} {n:>9}")?;
        }
        Ok(())
    }
}

struct Item {
    publisher: usize,
    log_time: u64,
    data: Vec<u8>,
}

/// Sleeps until `target` in slices of at most 2 ms (checking `shutdown` between them); returns whether
/// `shutdown` was triggered. Short sleeps overshoot by tens of microseconds on Linux, within the 1 ms replay
/// promises, without a spinning core; one long sleep was seen to overshoot by 80 ms on a loaded machine.
fn sleep_until(target: Instant, shutdown: &Shutdown) -> bool {
    loop {
        if shutdown.is_triggered() {
            return true;
        }
        let now = Instant::now();
        if now >= target {
            return false;
        }
        std::thread::sleep((target - now).min(Duration::from_millis(2)));
    }
}

/// Replays the file at `path` on `bus` (in the bus's cell, whatever cell it was recorded in) until its end, or
/// until `shutdown` when looping.
pub fn replay(
    bus: &Bus,
    path: &Path,
    options: &ReplayOptions,
    shutdown: &Shutdown,
) -> Result<ReplayReport, Error> {
    if !(options.rate > 0.0 && options.rate <= 1000.0) {
        return Err(Error::Config {
            key: "replay.rate",
            value: options.rate.to_string(),
            allowed: "must be in (0, 1000]",
        });
    }
    let filter = match &options.keys {
        Some(p) => Some(KeyExpr::try_from(p.clone()).map_err(|e| Error::KeyExpr {
            pattern: p.clone(),
            reason: e.to_string(),
        })?),
        None => None,
    };
    let log = Log::open(path)?;
    let mut publishers: Vec<RawPublisher> = Vec::new();
    let mut keys: Vec<String> = Vec::new();
    // Channel id to publisher index, or None for a channel that is not replayed.
    let mut by_channel: HashMap<u16, Option<usize>> = HashMap::new();
    let mut items: Vec<Item> = Vec::new();
    let mut skipped = 0u64;
    let mut error: Option<Error> = None;
    log.for_each(|m| {
        let slot = *by_channel.entry(m.channel.id).or_insert_with(|| {
            let info = streams::find(&m.channel.topic)?;
            let key = info.key(bus.cell()).ok()?;
            if let Some(f) = &filter {
                let k = KeyExpr::try_from(key.clone()).ok()?;
                if !f.intersects(&k) {
                    return None;
                }
            }
            match bus.raw_publisher(info) {
                Ok(p) => {
                    publishers.push(p);
                    keys.push(key);
                    Some(publishers.len() - 1)
                }
                Err(e) => {
                    error.get_or_insert(e.into());
                    None
                }
            }
        });
        match slot {
            Some(publisher) => items.push(Item {
                publisher,
                log_time: m.log_time,
                data: m.data.to_vec(),
            }),
            None => skipped += 1,
        }
        Ok(())
    })?;
    if let Some(e) = error {
        return Err(e);
    }
    let mut counts = vec![0u64; publishers.len()];
    let mut lateness_us: Vec<f64> = Vec::with_capacity(items.len());
    let started = Instant::now();
    let mut passes = 0u64;
    if !items.is_empty() && !shutdown.wait_timeout(options.warmup) {
        let first = items.iter().map(|i| i.log_time).min().unwrap_or(0);
        'passes: loop {
            passes += 1;
            let t0 = Instant::now();
            for item in &items {
                let offset =
                    Duration::from_secs_f64(item.log_time.saturating_sub(first) as f64 * 1e-9 / options.rate);
                let target = t0 + offset;
                let now = Instant::now();
                if target > now && sleep_until(target, shutdown) {
                    break 'passes;
                }
                publishers[item.publisher].put(&item.data)?;
                let late = Instant::now().saturating_duration_since(target).as_secs_f64() * 1e6;
                lateness_us.push(late);
                counts[item.publisher] += 1;
            }
            if !options.looped || shutdown.is_triggered() {
                break;
            }
        }
    }
    let wall_s = started.elapsed().as_secs_f64();
    lateness_us.sort_by(f64::total_cmp);
    let pick = |q: f64| -> f64 {
        if lateness_us.is_empty() {
            0.0
        } else {
            lateness_us[((lateness_us.len() - 1) as f64 * q).round() as usize]
        }
    };
    Ok(ReplayReport {
        published: counts.iter().sum(),
        skipped,
        passes,
        wall_s,
        late_p50_us: pick(0.5),
        late_p99_us: pick(0.99),
        late_max_us: pick(1.0),
        per_key: keys.into_iter().zip(counts).collect(),
    })
}
