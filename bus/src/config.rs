//! The connection flags shared by every comanip command, and the zenoh configuration they make.

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use comanip_protocol::streams::DEFAULT_CELL;

use crate::BusError;

/// Where a cell's router listens unless told otherwise; peers connect there by default.
pub const DEFAULT_ROUTER_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// Transmit queue settings of comanip's default configuration (a `--zenoh-config` file should carry the same).
///
/// The queue of a priority holds `size` batches of up to 64 KiB, allocated when used; a message that finds none
/// free waits up to `wait_before_drop` µs and is then dropped (every 1 kHz stream drops rather than blocks). The
/// cell's 1 kHz sensor streams put about 0.65 MB/s on `data_high`, so each batch holds about 0.1 s of them on a
/// stalled link; the priorities of commands, plans and sensors get four batches instead of zenoh's two. The wait
/// stays zenoh's 1 ms: the longest a 1 kHz publisher is held, and only once its queue is full.
pub const TX_QUEUE: [(&str, &str); 4] = [
    ("transport/link/tx/queue/size/real_time", "4"),
    ("transport/link/tx/queue/size/interactive_high", "4"),
    ("transport/link/tx/queue/size/data_high", "4"),
    (
        "transport/link/tx/queue/congestion_control/drop/wait_before_drop",
        "1000",
    ),
];

/// Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Mode {
    /// Talks to other peers directly (found through a router's gossip) and to routers.
    Peer,
    /// Talks only to the router it connects to.
    Client,
    /// Routes for others: the cell's router.
    Router,
}

impl Mode {
    fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

/// Connection flags, flattened into every comanip command (`#[command(flatten)]`).
///
/// Precedence: the zenoh JSON5 file given by `--zenoh-config` (or, without one, comanip's defaults), then `--mode`,
/// `--connect`, `--listen`, `--multicast`, then each `--cfg KEY:VALUE` in order.
#[derive(Debug, Clone, Default, Args)]
pub struct ConnectArgs {
    /// A zenoh configuration file (JSON5). Without one: a peer on loopback, multicast scouting off, connecting
    /// to the cell router at tcp/127.0.0.1:7447 when it runs.
    // Its own id: the field name `config` would share clap's id with `comanip run SERVICE --config FILE`, and
    // the global flag would then take the service's TOML file as the zenoh configuration.
    #[arg(
        id = "zenoh_config",
        long = "zenoh-config",
        env = "COMANIP_ZENOH_CONFIG",
        value_name = "FILE",
        global = true
    )]
    pub config: Option<PathBuf>,
    /// Session mode.
    #[arg(short = 'm', long, env = "COMANIP_MODE", global = true)]
    pub mode: Option<Mode>,
    /// Endpoints to connect to, e.g. tcp/10.0.0.2:7447 (repeatable, or comma-separated in the variable).
    #[arg(
        short = 'e',
        long = "connect",
        env = "COMANIP_CONNECT",
        value_delimiter = ',',
        value_name = "ENDPOINT",
        global = true
    )]
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. tcp/0.0.0.0:7447 (repeatable, or comma-separated in the variable).
    #[arg(
        short = 'l',
        long = "listen",
        env = "COMANIP_LISTEN",
        value_delimiter = ',',
        value_name = "ENDPOINT",
        global = true
    )]
    pub listen: Vec<String>,
    /// Enable zenoh's UDP multicast scouting (off by default, so nothing outside the machine is contacted).
    #[arg(long, global = true)]
    pub multicast: bool,
    /// Any zenoh configuration key, as KEY:VALUE with a JSON5 value, e.g. --cfg 'transport/link/tx/lease:2000'.
    #[arg(long = "cfg", value_name = "KEY:VALUE", global = true)]
    pub cfg: Vec<String>,
    /// The cell's name: every key expression is comanip/<cell>/...
    #[arg(long, env = "COMANIP_CELL", default_value = DEFAULT_CELL, global = true)]
    pub cell: String,
    /// Speak ROS 2 (rmw_zenoh) on domain N (0-232): every stream is the topic /comanip/<cell>/<stream> on
    /// rmw_zenoh's key, and the process is a node in the ROS graph. Off by default; every process of a cell
    /// must use the same setting.
    #[arg(
        long = "ros-domain",
        env = "COMANIP_ROS_DOMAIN",
        value_name = "N",
        global = true
    )]
    pub ros_domain: Option<u32>,
}

impl ConnectArgs {
    /// The cell name, with the default for a `Default`-constructed value.
    pub fn cell(&self) -> &str {
        if self.cell.is_empty() {
            DEFAULT_CELL
        } else {
            &self.cell
        }
    }

    /// Flags for a session that stays within this process (no listen, no connect): the demo and tests.
    pub fn in_process() -> Self {
        Self {
            cfg: vec!["listen/endpoints:[]".into(), "connect/endpoints:[]".into()],
            ..Self::default()
        }
    }

    /// The zenoh configuration these flags describe. `default_mode` applies when neither the file nor `--mode`
    /// sets one (`comanip router` passes [`Mode::Router`]).
    pub fn zenoh_config(&self, default_mode: Mode) -> Result<zenoh::Config, BusError> {
        let mut config = match &self.config {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|e| BusError::Config(format!("{}: {e}", path.display())))?,
            None => {
                let mut c = zenoh::Config::default();
                let listen = match default_mode {
                    Mode::Router => format!("[\"{DEFAULT_ROUTER_ENDPOINT}\"]"),
                    Mode::Peer => "[\"tcp/127.0.0.1:0\"]".to_owned(),
                    Mode::Client => "[]".to_owned(),
                };
                let connect = if default_mode == Mode::Router {
                    "[]".to_owned()
                } else {
                    format!("[\"{DEFAULT_ROUTER_ENDPOINT}\"]")
                };
                set(&mut c, "mode", &format!("\"{}\"", default_mode.as_str()))?;
                set(&mut c, "scouting/multicast/enabled", "false")?;
                set(&mut c, "listen/endpoints", &listen)?;
                set(&mut c, "connect/endpoints", &connect)?;
                // Peers keep trying to reach the router in the background instead of failing to open: a service
                // may start before its router.
                set(&mut c, "connect/timeout_ms", "{ router: -1, peer: 0, client: 0 }")?;
                set(
                    &mut c,
                    "connect/exit_on_failure",
                    "{ router: false, peer: false, client: true }",
                )?;
                for (key, value) in TX_QUEUE {
                    set(&mut c, key, value)?;
                }
                c
            }
        };
        if let Some(mode) = self.mode {
            set(&mut config, "mode", &format!("\"{}\"", mode.as_str()))?;
        }
        if !self.connect.is_empty() {
            set(&mut config, "connect/endpoints", &json_list(&self.connect))?;
        }
        if !self.listen.is_empty() {
            set(&mut config, "listen/endpoints", &json_list(&self.listen))?;
        }
        if self.multicast {
            set(&mut config, "scouting/multicast/enabled", "true")?;
        }
        for kv in &self.cfg {
            let (key, value) = kv
                .split_once(':')
                .ok_or_else(|| BusError::Config(format!("--cfg `{kv}`: expected KEY:VALUE")))?;
            set(&mut config, key, value)?;
        }
        Ok(config)
    }
}

fn set(config: &mut zenoh::Config, key: &str, value: &str) -> Result<(), BusError> {
    config
        .insert_json5(key, value)
        .map_err(|e| BusError::Config(format!("key `{key}` = `{value}`: {e}")))
}

fn json_list(items: &[String]) -> String {
    let quoted: Vec<String> = items.iter().map(|s| format!("{:?}", s)).collect();
    format!("[{}]", quoted.join(","))
}
