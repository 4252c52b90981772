//! Scenario files: every bundled one parses; an unknown key or an out-of-range value is refused
//! with an error naming it; files load from a path.

use comanip_sim::{Scenario, ScenarioError, Sim};

fn text(name: &str) -> String {
    std::fs::read_to_string(format!("{}/scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"))).expect("read")
}

#[test]
fn all_bundled_scenarios_load_and_build() {
    let names: Vec<&str> = Scenario::builtin_names().collect();
    assert_eq!(
        names,
        [
            "contact-soft",
            "contact-variance",
            "contact-stiff",
            "rail",
            "polishing",
            "peg-in-hole"
        ]
    );
    for name in names {
        let s = Scenario::builtin(name).expect(name);
        assert_eq!(s.name, name);
        let from_file = Scenario::from_path(format!("{}/scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR")))
            .expect("from path");
        assert_eq!(s, from_file);
        Sim::new(s).expect("builds");
    }
    let stiffness = |n: &str| {
        Scenario::builtin(n)
            .expect("builtin")
            .environment
            .contact()
            .expect("contact")
            .stiffness_n_per_mm
    };
    assert_eq!(stiffness("contact-soft"), 45.0);
    assert_eq!(stiffness("contact-stiff"), 126.0);
    let goals: Vec<String> = Scenario::builtin("peg-in-hole")
        .expect("builtin")
        .person
        .goals
        .iter()
        .map(|g| g.name.clone())
        .collect();
    assert_eq!(goals, ["left", "right"]);
}

#[test]
fn unknown_key_is_refused_by_name() {
    let bad = text("contact-soft").replacen("stiffness_n_per_mm = 45.0", "stifness_n_per_mm = 45.0", 1);
    let err = Scenario::from_toml_str(&bad, "bad.toml").expect_err("unknown key");
    let msg = err.to_string();
    println!("{msg}");
    assert!(matches!(err, ScenarioError::Parse { .. }));
    assert!(msg.contains("stifness_n_per_mm"), "{msg}");
    assert!(msg.contains("bad.toml"), "{msg}");

    // An unknown key at the top level and in the person's goals, too.
    for (from, to, key) in [
        ("seed = 1", "seed = 1\ncolour = \"red\"", "colour"),
        (
            "waypoints_m = [[0.7, 0.0, 0.36]]",
            "waypoints_m = [[0.7, 0.0, 0.36]]\nspeed = 3",
            "speed",
        ),
        ("kind = \"table\"", "kind = \"tabel\"", "tabel"),
    ] {
        let bad = text("contact-soft").replacen(from, to, 1);
        let msg = Scenario::from_toml_str(&bad, "bad.toml")
            .expect_err(key)
            .to_string();
        assert!(msg.contains(key), "{key}: {msg}");
    }
}

#[test]
fn out_of_range_values_are_refused_by_key() {
    for (from, to, key) in [
        (
            "stiffness_n_per_mm = 45.0",
            "stiffness_n_per_mm = -3.0",
            "environment.contact.stiffness_n_per_mm",
        ),
        (
            "bandwidth_hz = 15.0",
            "bandwidth_hz = 900.0",
            "robot.bandwidth_hz",
        ),
        ("max_force_n = 30.0", "max_force_n = 1e9", "person.max_force_n"),
        (
            "noise_force_n = 0.05",
            "noise_force_n = nan",
            "sensor.noise_force_n",
        ),
        (
            "servo_stiffness_n_per_mm = 500.0",
            "servo_stiffness_n_per_mm = 5000.0",
            "robot.servo_stiffness_n_per_mm",
        ),
        (
            "normal = [0.0, 0.0, 1.0]",
            "normal = [0.0, 0.0, 2.0]",
            "environment.normal",
        ),
        ("duration_s = 10.0", "duration_s = 0.0", "duration_s"),
    ] {
        let bad = text("contact-soft").replacen(from, to, 1);
        assert_ne!(bad, text("contact-soft"), "{from}");
        let err = Scenario::from_toml_str(&bad, "bad.toml").expect_err(key);
        println!("{err}");
        match &err {
            ScenarioError::OutOfRange { key: k, .. } => assert_eq!(k, key),
            other => panic!("{key}: expected OutOfRange, got {other}"),
        }
        assert!(err.to_string().contains(key));
    }
    // Cross-field checks name the key too.
    let bad =
        text("peg-in-hole").replacen("at_s = 4.0\ngoal = \"right\"", "at_s = 4.0\ngoal = \"middle\"", 1);
    let err = Scenario::from_toml_str(&bad, "bad.toml").expect_err("unknown goal");
    assert!(err.to_string().contains("person.schedule[1].goal"), "{err}");
    let bad = text("peg-in-hole").replacen("hole_half_width_m = 0.012", "hole_half_width_m = 0.009", 1);
    let err = Scenario::from_toml_str(&bad, "bad.toml").expect_err("peg too big");
    assert!(err.to_string().contains("environment.hole_half_width_m"), "{err}");
}

#[test]
fn missing_files_and_builtins_are_errors() {
    let err = Scenario::from_path("/nonexistent/x.toml").expect_err("missing");
    assert!(matches!(err, ScenarioError::Io { .. }));
    let err = Scenario::builtin("juggling").expect_err("unknown");
    assert!(err.to_string().contains("peg-in-hole"), "{err}");
    // A scenario edited in code is validated again by Sim::new.
    let mut s = Scenario::builtin("rail").expect("builtin");
    s.robot.delay_ms = 100_000;
    assert!(Sim::new(s).is_err());
}
