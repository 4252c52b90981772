//! Replays a run's MCAP log (robot state and compensated wrench) through the intent estimator with the
//! settings given, offline, and prints per goal segment how often the belief in the true goal (from
//! `sim/truth`) was at least 0.9, when it first got there, how often it dropped below 0.5, and its value at the end.
//!
//! `cargo run --release -p comanip-intent --example belief_replay -- MODEL.json RUN.mcap [KEY=VALUE...]`,
//! the keys those of `intent.toml` (e.g. `sensor_noise_variance_n2=9 log_floor=-8`).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout)]

use comanip_intent::{Config, IntentEstimator, pose_vector};
use comanip_models::ModelSet;
use comanip_protocol::decode;
use comanip_protocol::msgs::{RobotState, SimTruth};
use comanip_protocol::ros::WrenchStamped;

/// One stretch of the run with one true goal.
struct Segment {
    goal: usize,
    start_s: f64,
    samples: usize,
    held: usize,
    first_s: Option<f64>,
    drops: usize,
    low: bool,
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (model, log) = (&args[0], &args[1]);
    let mut toml = format!("model = {model:?}\n");
    for kv in &args[2..] {
        let (k, v) = kv.split_once('=').expect("KEY=VALUE");
        toml.push_str(&format!("{k} = {v}\n"));
    }
    let config = Config::from_toml_str(&toml).expect("intent config");
    let set = ModelSet::load(&config.model).expect("model");
    let mut estimator = IntentEstimator::from_model_set(
        &set,
        config.belief_settings(),
        config.include_model_noise,
        config.max_state_age_s,
    )
    .expect("estimator");
    let bytes = std::fs::read(log).expect("read the log");
    let mut messages: Vec<(u64, String, Vec<u8>)> = mcap::MessageStream::new(&bytes)
        .expect("mcap")
        .map(|m| {
            let m = m.expect("message");
            (m.log_time, m.channel.topic.clone(), m.data.into_owned())
        })
        .collect();
    messages.sort_by_key(|m| m.0);
    let n = estimator.modes();
    let mut p = vec![0.0; n];
    let mut goal: Option<u32> = None;
    let mut segments: Vec<Segment> = Vec::new();
    for (_, topic, data) in &messages {
        if topic.ends_with("/sim/truth") {
            let t: SimTruth = decode(data).expect("truth");
            if goal != Some(t.goal_index) {
                goal = Some(t.goal_index);
                segments.push(Segment {
                    goal: t.goal_index as usize,
                    start_s: t.header.stamp.as_secs_f64(),
                    samples: 0,
                    held: 0,
                    first_s: None,
                    drops: 0,
                    low: false,
                });
            }
        } else if topic.ends_with("/robot/state") {
            let s: RobotState = decode(data).expect("state");
            estimator.observe_state(s.header.stamp.as_nanos(), &pose_vector(&s.pose));
        } else if topic.ends_with("/sensing/wrench") {
            let w: WrenchStamped = decode(data).expect("wrench");
            estimator.observe_wrench(w.header.stamp.as_nanos(), &w.wrench.to_array());
            estimator.probabilities_into(&mut p);
            if let Some(s) = segments.last_mut() {
                let pg = p[s.goal];
                s.samples += 1;
                if pg >= 0.9 {
                    s.held += 1;
                    s.first_s.get_or_insert(w.header.stamp.as_secs_f64() - s.start_s);
                }
                let low = pg < 0.5;
                if low && !s.low {
                    s.drops += 1;
                }
                s.low = low;
            }
        }
    }
    for s in &segments {
        println!(
            "goal {} from {:.2} s: belief >= 0.9 {:.1} % of {} samples, first after {:?} s, {} drops below 0.5",
            estimator.names()[s.goal],
            s.start_s,
            100.0 * s.held as f64 / s.samples.max(1) as f64,
            s.samples,
            s.first_s.map(|f| (f * 100.0).round() / 100.0),
            s.drops
        );
    }
    println!("belief at end {p:?}");
}
