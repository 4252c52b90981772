//! One module per subcommand; each only turns arguments into library calls.

pub mod bench;
pub mod check;
pub mod dashboard;
pub mod demo;
pub mod echo;
pub mod experiment;
pub mod info;
pub mod mcap;
pub mod plot;
pub mod publish;
pub mod record;
pub mod replay;
pub mod router;
pub mod run;
pub mod services;
pub mod topics;

/// Blocks until the process is asked to stop (SIGINT or SIGTERM end it with their default action).
pub fn park_forever() -> ! {
    loop {
        std::thread::park();
    }
}
