//! The deployment's configuration files parse and validate without Docker: every zenoh JSON5 file under
//! `deploy/zenoh/` and `tests/deploy/` through the same path `--zenoh-config` takes, and every service TOML under
//! `deploy/config/` through that service's own `Config::load`. A typo in the stack's files fails here, in
//! seconds, rather than as a container that never becomes healthy.

use std::path::{Path, PathBuf};

use comanip_bus::{ConnectArgs, Mode};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn files(dir: &str, ext: &str) -> Vec<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(repo().join(dir))
        .unwrap_or_else(|e| panic!("read {dir}: {e}"))
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == ext))
        .collect();
    found.sort();
    found
}

#[test]
fn every_zenoh_config_of_the_stack_parses() {
    let mut checked = 0;
    for path in files("deploy/zenoh", "json5")
        .into_iter()
        .chain(files("tests/deploy", "json5"))
    {
        let args = ConnectArgs {
            config: Some(path.clone()),
            ..ConnectArgs::default()
        };
        let config = args
            .zenoh_config(Mode::Client)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        // The transmit queue the 1 kHz streams rely on (bus::TX_QUEUE) must be there in the shipped files too.
        if path.starts_with(repo().join("deploy")) {
            for (key, value) in comanip_bus::TX_QUEUE {
                let got = config
                    .get_json(key)
                    .unwrap_or_else(|e| panic!("{}: {key}: {e}", path.display()));
                assert_eq!(got, value, "{}: {key}", path.display());
            }
        }
        checked += 1;
    }
    assert!(checked >= 3, "only {checked} zenoh files found");
}

#[test]
fn every_service_config_of_the_stack_validates() {
    let mut checked = Vec::new();
    for path in files("deploy/config", "toml") {
        let name = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or_default()
            .to_owned();
        let result: Result<(), String> = match name.split('-').next().unwrap_or_default() {
            "sensing" => comanip_sensing::Config::load(&path)
                .map(drop)
                .map_err(|e| e.to_string()),
            "ergonomics" => comanip_ergonomics::Config::load(&path)
                .map(drop)
                .map_err(|e| e.to_string()),
            "intent" => comanip_intent::Config::load(&path)
                .map(drop)
                .map_err(|e| e.to_string()),
            "planner" => comanip_planner::Config::load(&path)
                .map(drop)
                .map_err(|e| e.to_string()),
            "driver" => comanip_driver::Config::load(&path)
                .map(drop)
                .map_err(|e| e.to_string()),
            "recorder" => comanip_recorder::Config::load(&path)
                .map(drop)
                .map_err(|e| e.to_string()),
            "sim" => comanip_sim_node::Config::load(&path)
                .map(drop)
                .map_err(|e| e.to_string()),
            // The dashboard's crate (Rerun) is kept out of the tests' build; `comanip run dashboard` loads it.
            "dashboard" => continue,
            other => panic!("{}: no service named {other}", path.display()),
        };
        result.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        checked.push(name);
    }
    assert!(checked.len() >= 8, "only {checked:?} checked");
}

/// The stack's planner plans only what the stack's driver accepts unclipped: its bounds (mass, damping, force
/// reference, validity, steps, lookahead) lie within the driver's envelope, checked by the same function
/// `comanip run planner driver` and the demo call.
#[test]
fn the_stack_planner_lies_within_the_stack_driver_envelope() {
    let planner =
        comanip_planner::Config::load(&repo().join("deploy/config/planner.toml")).expect("planner.toml");
    let driver =
        comanip_driver::Config::load(&repo().join("deploy/config/driver.toml")).expect("driver.toml");
    planner
        .check_driver(&driver)
        .unwrap_or_else(|e| panic!("deploy/config: {e}"));
    // The check can fail: a driver whose mass bounds exclude the planner's is refused, naming the keys.
    let mut narrow = driver.clone();
    narrow.bounds.mass_kg = [planner.mpc.bounds.mass_min + 1.0, 50.0];
    let e = planner.check_driver(&narrow).expect_err("narrow envelope");
    assert_eq!(e.driver_key, "bounds.mass_kg");
}
