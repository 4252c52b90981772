//! The recorder and replay on an in-process bus.

use std::time::Duration;

use comanip_bus::{Bus, ConnectArgs, Shutdown};
use comanip_recorder::load::{LOAD_STREAMS, publish_load};
use comanip_recorder::{Config, Log, record};
use zenoh::Wait;

#[test]
fn records_what_is_published_and_skips_unknown_keys() {
    let bus = Bus::open(&ConnectArgs::in_process()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rec.mcap");
    let shutdown = Shutdown::new();
    let recorder = {
        let (bus, path, shutdown) = (bus.clone(), path.clone(), shutdown.clone());
        std::thread::spawn(move || record(&bus, &Config::default(), &path, &shutdown, None))
    };
    std::thread::sleep(Duration::from_millis(300));
    let stray = bus
        .session()
        .declare_publisher("comanip/cell1/no/such/stream")
        .wait()
        .unwrap();
    stray.put(vec![0u8, 1, 0, 0]).wait().unwrap();
    let sent = publish_load(&bus, 1000.0, 1.0, true, &Shutdown::new()).unwrap();
    assert_eq!(sent.sent, [1000; 8], "1 s at 1 kHz is 1000 ticks, stalls or not");
    std::thread::sleep(Duration::from_millis(200));
    shutdown.trigger();
    let report = recorder.join().unwrap().unwrap();
    let total: u64 = sent.sent.iter().sum();
    assert_eq!(report.dropped, 0);
    assert_eq!(report.unknown, 1);
    assert_eq!(report.written, total);
    assert_eq!(report.received, total + 1);
    assert_eq!(
        report.file.unknown_keys.get("comanip/cell1/no/such/stream"),
        Some(&1)
    );

    let log = Log::open(&path).unwrap();
    assert!(log.is_complete());
    let mut got: Vec<Vec<Vec<u8>>> = vec![Vec::new(); 8];
    log.for_each(|m| {
        let i = LOAD_STREAMS
            .iter()
            .position(|s| m.channel.topic == format!("/comanip/cell1/{}", s.name))
            .unwrap();
        got[i].push(m.data.to_vec());
        assert!(
            m.log_time > 1_600_000_000_000_000_000,
            "log time is the wall clock"
        );
        Ok(())
    })
    .unwrap();
    assert_eq!(got, sent.payloads);
    if let Ok(keep) = std::env::var("COMANIP_KEEP_MCAP") {
        std::fs::copy(&path, keep).unwrap();
    }
}
