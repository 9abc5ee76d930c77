//! The `frog-eval` binary: see `frog_eval::cli`.

use clap::Parser;
use frog_eval::cli::{run, Cli};

fn main() {
    let cli = Cli::parse();
    let level = match (cli.eval.quiet, cli.verbose) {
        (true, _) => "error",
        (false, 0) => "warn",
        (false, 1) => "info",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .init();
    if let Err(err) = run(cli) {
        eprintln!("frog-eval: error: {:#}", err.error);
        std::process::exit(err.code);
    }
}
