//! `autopilot --config boat.toml`: see the `boat` crate.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;

/// The autopilot of one survey boat on its own hardware.
#[derive(Debug, Parser)]
#[command(name = "autopilot", version)]
struct Args {
    /// The boat's TOML file (`[boat]`, `[gps]`, `[echosounder]`, `[[link]]`).
    #[arg(long, required_unless_present = "print_vessel")]
    config: Option<PathBuf>,
    /// Write the seed's vessel model (AAUSHIP) as TOML to stdout and exit:
    /// a file to edit and name in `[boat] vessel`.
    #[arg(long, conflicts_with = "config")]
    print_vessel: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    if args.print_vessel {
        print!("{}", boat::config::vessel_template());
        return ExitCode::SUCCESS;
    }
    let Some(config_path) = args.config else {
        eprintln!("autopilot: --config is needed");
        return ExitCode::from(2);
    };
    fleet_link::logging::init();
    let config = match boat::config::BoatConfig::read(&config_path) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("autopilot: {e}");
            return ExitCode::from(2);
        }
    };
    let rt = match tokio::runtime::Runtime::new() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("autopilot: cannot start the runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match rt.block_on(boat::run::run(config)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("autopilot: {e:#}");
            ExitCode::FAILURE
        }
    }
}
