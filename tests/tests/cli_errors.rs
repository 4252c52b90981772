//! A user error is reported once: the message and each of its causes a single time, exit status 1.

use std::process::{Command, Stdio};

#[test]
fn a_bad_condition_file_names_the_key_once() {
    let dir = std::env::temp_dir().join(format!("comanip-cli-errors-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for name in ["low-impedance", "chance", "well-damped"] {
        std::fs::write(
            dir.join(format!("{name}.toml")),
            "[mpc.bounds]\nmass_min = 5.0\nmass_max = 5.0\n",
        )
        .unwrap();
    }
    let out = Command::new(comanip_tests::comanip_bin())
        .env_remove("COMANIP_CONNECT")
        .args(["experiment", "contact", "--trials", "1", "--conditions-dir"])
        .arg(&dir)
        .stdin(Stdio::null())
        .output()
        .expect("run comanip experiment");
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bounds.mass_max"), "{err}");
    assert_eq!(
        err.matches("bounds.mass_max").count(),
        1,
        "the cause repeated: {err}"
    );
}
