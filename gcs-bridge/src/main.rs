//! `gcs-bridge [--config FILE.toml] [--tlog FILE] ENDPOINT...`: route MAVLink
//! between boats and ground stations. See the crate docs and `--help`.

use std::process::ExitCode;

use clap::Parser;
use gcs_bridge::bridge::Bridge;
use gcs_bridge::config::{Args, BridgeConfig};

fn main() -> ExitCode {
    let args = Args::parse();
    fleet_link::logging::init();
    let config = match BridgeConfig::from_args(&args) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("gcs-bridge: {e}");
            return ExitCode::from(2);
        }
    };
    // One thread: every socket is non-blocking and the routing is cheap, so
    // a second thread would only add wake-ups between the two.
    let runtime = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            eprintln!("gcs-bridge: cannot start the tokio runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    runtime.block_on(async {
        let bridge = match Bridge::open(&config).await {
            Ok(b) => b,
            Err(e) => {
                eprintln!("gcs-bridge: {e}");
                return ExitCode::FAILURE;
            }
        };
        let names: Vec<String> = config.endpoints.iter().map(|t| t.to_string()).collect();
        eprintln!(
            "gcs-bridge: routing between {} (UDP bound at {:?})",
            names.join(", "),
            bridge.endpoint().local_udp_addrs()
        );
        bridge.run(stop_signal()).await;
        ExitCode::SUCCESS
    })
}

/// Completes on SIGINT or SIGTERM.
async fn stop_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match (
            signal(SignalKind::terminate()),
            signal(SignalKind::interrupt()),
        ) {
            (Ok(mut term), Ok(mut int)) => {
                tokio::select! {
                    _ = term.recv() => {}
                    _ = int.recv() => {}
                }
            }
            _ => std::future::pending().await,
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}
