//! `comanip router`: a zenoh session in router mode, the cell's router.

use anyhow::{Context, Result};
use comanip_bus::{Bus, ConnectArgs, DEFAULT_ROUTER_ENDPOINT, Mode};

pub fn run(connect: &ConnectArgs) -> Result<()> {
    let bus = Bus::open_as(connect, Mode::Router).context("starting the router")?;
    let _alive = bus.declare_alive("router")?;
    let listening = match (&connect.config, connect.listen.is_empty()) {
        (_, false) => connect.listen.join(", "),
        (Some(file), true) => format!("the endpoints of {}", file.display()),
        (None, true) => DEFAULT_ROUTER_ENDPOINT.to_owned(),
    };
    eprintln!(
        "comanip router {} for cell `{}` listening on {listening}",
        bus.session().zid(),
        bus.cell()
    );
    super::park_forever()
}
