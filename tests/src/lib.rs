//! Helpers shared by the end-to-end tests: locating the `comanip` binary, free loopback endpoints, and child
//! processes that are killed when a test ends, passes or fails.
#![deny(missing_docs)]

use std::net::TcpListener;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The release `comanip` binary next to this test's target directory (built by `cargo build --release`, which
/// `scripts/test.sh` runs before the tests).
pub fn comanip_bin() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/release/deps/<test> -> target/release/comanip
    let dir = exe.parent().and_then(|d| d.parent()).expect("target dir");
    let bin = dir.join("comanip");
    assert!(
        bin.exists(),
        "{} is missing: build it first with `cargo build --release -p comanip` (scripts/test.sh does)",
        bin.display()
    );
    bin
}

/// `comanip` with the given connection endpoint and cell, ready for more arguments.
pub fn comanip(endpoint: &str, cell: &str) -> Command {
    let mut c = Command::new(comanip_bin());
    c.env_remove("COMANIP_CONNECT")
        .env_remove("COMANIP_LISTEN")
        .env_remove("COMANIP_ZENOH_CONFIG");
    c.args(["--cell", cell, "-e", endpoint]);
    c.stdin(Stdio::null());
    c
}

/// A loopback TCP endpoint on a port that was free a moment ago.
pub fn free_endpoint() -> String {
    let port = TcpListener::bind("127.0.0.1:0")
        .expect("bind")
        .local_addr()
        .expect("addr")
        .port();
    format!("tcp/127.0.0.1:{port}")
}

/// A child process killed (SIGKILL) and reaped when dropped.
#[derive(Debug)]
pub struct Proc(pub Child);

impl Proc {
    /// Spawns `command`.
    pub fn spawn(command: &mut Command) -> Self {
        Self(command.spawn().expect("spawn comanip"))
    }

    /// Kills the process now (SIGKILL) and waits for it.
    pub fn kill(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }

    /// Waits for the process to exit, at most `timeout`; kills it and returns `None` on timeout.
    pub fn wait_timeout(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if let Ok(Some(status)) = self.0.try_wait() {
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        self.kill();
        None
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

/// A `comanip router` on a fresh loopback endpoint, for one test; returns it and the endpoint.
pub fn router() -> (Proc, String) {
    let endpoint = free_endpoint();
    let mut c = Command::new(comanip_bin());
    c.args(["router", "-l", &endpoint])
        .stdin(Stdio::null())
        .stderr(Stdio::null());
    let proc = Proc::spawn(&mut c);
    // The router listens within a few ms; connecting peers retry anyway.
    std::thread::sleep(Duration::from_millis(200));
    (proc, endpoint)
}
