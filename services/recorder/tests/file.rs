//! The MCAP file: ros2 profile, schemas, channels, times, rosbag2 metadata; reading a file cut short; recover.
#![allow(clippy::unwrap_used)] // test helpers outside #[test] functions may unwrap too

use comanip_protocol::streams;
use comanip_recorder::load::{LOAD_STREAMS, load_message};
use comanip_recorder::{Config, Log, Recording, Written, info, recover};

fn key(i: usize) -> String {
    LOAD_STREAMS[i].key("cell1").unwrap()
}

/// Writes `n` ticks of the eight load streams, 1 ms apart, flushing every `flush_every` ticks.
fn write_file(path: &std::path::Path, n: u64, flush_every: u64) -> Recording<comanip_recorder::SyncFile> {
    let mut rec = Recording::create(path, &Config::default()).unwrap();
    for k in 0..n {
        for i in 0..8 {
            let w = rec
                .write(
                    &key(i),
                    &load_message(i, k),
                    5_000_000_000 + k * 1_000_000 + i as u64,
                )
                .unwrap();
            assert_eq!(w, Written::Recorded);
        }
        if (k + 1) % flush_every == 0 {
            rec.flush().unwrap();
        }
    }
    rec
}

#[test]
fn a_file_has_the_ros2_profile_schemas_times_and_metadata() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.mcap");
    let mut rec = write_file(&path, 500, 200);
    assert_eq!(
        rec.write("comanip/cell1/not/a/stream", &[0, 1, 0, 0], 1).unwrap(),
        Written::UnknownKey
    );
    assert_eq!(
        rec.write("other/cell1/ft/raw", &[0, 1, 0, 0], 1).unwrap(),
        Written::UnknownKey
    );
    let summary = rec.finish().unwrap();
    assert_eq!(summary.messages, 4000);
    assert_eq!(summary.unknown_keys.len(), 2);
    assert_eq!(summary.channels.len(), 8);

    let bytes = std::fs::read(&path).unwrap();
    let s = mcap::read::Summary::read(&bytes).unwrap().expect("a summary");
    assert_eq!(s.channels.len(), 8);
    for c in s.channels.values() {
        let info = streams::find(&c.topic).unwrap();
        assert_eq!(c.topic, format!("/comanip/cell1/{}", info.name));
        assert_eq!(c.message_encoding, "cdr");
        let schema = c.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "ros2msg");
        assert_eq!(schema.name, info.def.name);
        assert_eq!(
            schema.data.as_ref(),
            comanip_protocol::schema_text(info.def).as_bytes()
        );
    }
    assert_eq!(s.stats.as_ref().unwrap().message_count, 4000);
    assert!(!s.chunk_indexes.is_empty());
    assert!(s.chunk_indexes.iter().all(|c| c.compression == "zstd"));
    // The rosbag2 metadata record lists every topic with its count.
    assert_eq!(s.metadata_indexes.len(), 1);
    let meta = mcap::read::metadata(&bytes, &s.metadata_indexes[0]).unwrap();
    assert_eq!(meta.name, "rosbag2");
    let yaml = &meta.metadata["serialized_metadata"];
    assert!(yaml.contains("message_count: 4000"), "{yaml}");
    assert_eq!(yaml.matches("message_count: 500").count(), 8, "{yaml}");
    assert!(yaml.contains("name: \"/comanip/cell1/ft/raw\""));

    // log_time is what was given, publish_time the header stamp.
    let log = Log::open(&path).unwrap();
    assert_eq!(log.profile().as_deref(), Some("ros2"));
    let mut n = 0u64;
    let outcome = log
        .for_each(|m| {
            let i = LOAD_STREAMS
                .iter()
                .position(|s| m.channel.topic.ends_with(s.name))
                .unwrap();
            let k = u64::from(m.sequence);
            assert_eq!(m.log_time, 5_000_000_000 + k * 1_000_000 + i as u64);
            assert_eq!(m.publish_time, k * 1_000_000);
            assert_eq!(m.data.as_ref(), load_message(i, k).as_slice());
            n += 1;
            Ok(())
        })
        .unwrap();
    assert!(outcome.complete && outcome.stopped.is_none());
    assert_eq!(n, 4000);

    let table = info(&path).unwrap();
    assert!(table.complete);
    assert_eq!(table.messages, 4000);
    assert!(
        (table.duration_s - 0.499_000_007).abs() < 1e-9,
        "{}",
        table.duration_s
    );
    for c in &table.channels {
        assert_eq!(c.messages, 500);
        assert!((c.rate_hz - 1000.0).abs() < 1e-6, "{}", c.rate_hz);
    }
    assert!(table.to_string().contains("/comanip/cell1/robot/state"));
}

#[test]
fn a_file_cut_anywhere_reads_back_its_complete_chunks_and_recovers_whole() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("whole.mcap");
    // Flushed every 100 ticks: 10 chunks of 800 messages, like a recorder killed before it could finish.
    let rec = write_file(&path, 1000, 100);
    // A SIGKILL: the writer never finishes (dropping it would write the summary).
    std::mem::forget(rec);
    let bytes = std::fs::read(&path).unwrap();
    // Without finish(), the file ends after its last chunk: every message is there but no summary.
    let log = Log::open(&path).unwrap();
    assert!(!log.is_complete());
    // Cut at many points: what reads back is always a whole number of chunks, in order, byte-identical.
    for cut in [
        bytes.len(),
        bytes.len() - 1,
        bytes.len() * 3 / 4,
        bytes.len() / 2,
        bytes.len() / 5,
        200,
    ] {
        let cut_path = dir.path().join(format!("cut{cut}.mcap"));
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        let log = Log::open(&cut_path).unwrap();
        let mut per_channel = [0u64; 8];
        let outcome = log
            .for_each(|m| {
                let i = LOAD_STREAMS
                    .iter()
                    .position(|s| m.channel.topic.ends_with(s.name))
                    .unwrap();
                assert_eq!(u64::from(m.sequence), per_channel[i]);
                assert_eq!(m.data.as_ref(), load_message(i, per_channel[i]).as_slice());
                per_channel[i] += 1;
                Ok(())
            })
            .unwrap();
        assert_eq!(
            outcome.messages % 800,
            0,
            "cut {cut}: {} messages",
            outcome.messages
        );
        assert!(per_channel.iter().all(|&n| n == per_channel[0]));
        if cut == bytes.len() {
            assert_eq!(outcome.messages, 8000);
        }
        if cut >= bytes.len() / 2 {
            assert!(outcome.messages >= 3200, "cut {cut}: {}", outcome.messages);
        }

        let out = dir.path().join(format!("cut{cut}.recovered.mcap"));
        let report = recover(&cut_path, &out).unwrap();
        assert_eq!(report.written.messages, outcome.messages);
        let fixed = Log::open(&out).unwrap();
        assert!(fixed.is_complete());
        let fixed_bytes = std::fs::read(&out).unwrap();
        let s = mcap::read::Summary::read(&fixed_bytes)
            .unwrap()
            .expect("a summary");
        assert_eq!(s.stats.unwrap().message_count, outcome.messages);
        let mut again = [0u64; 8];
        fixed
            .for_each(|m| {
                let i = LOAD_STREAMS
                    .iter()
                    .position(|s| m.channel.topic.ends_with(s.name))
                    .unwrap();
                assert_eq!(u64::from(m.sequence), again[i]);
                assert_eq!(m.publish_time, again[i] * 1_000_000);
                assert_eq!(m.data.as_ref(), load_message(i, again[i]).as_slice());
                again[i] += 1;
                Ok(())
            })
            .unwrap();
        assert_eq!(again, per_channel);
    }
}

#[test]
fn not_an_mcap_file_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.mcap");
    std::fs::write(&path, b"hello").unwrap();
    assert!(Log::open(&path).is_err());
    assert!(info(&dir.path().join("missing.mcap")).is_err());
    assert!(recover(&path, &path).is_err());
}
