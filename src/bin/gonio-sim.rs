//! `gonio-sim`: the simulated goniometer stage on a pseudo-terminal.

use clap::Parser;
use oneshot_brdf::sim::clock::ScaledClock;
use oneshot_brdf::sim::firmware::{MotionFaults, StageParams};
use oneshot_brdf::sim::server::{LinkFaults, SimConfig, SimServer};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Run the simulated OneShot GT-2 goniometer stage on a pseudo-terminal.
///
/// Prints the port's path on the first line of standard output, then serves the stage
/// protocol (firmware-protocol/PROTOCOL.md) until interrupted (Ctrl-C). Connect with
/// `gonio-calibrate --port <path>` or type commands in a terminal program, e.g.
/// `picocom -b 115200 <path>` then `/1 0 id`.
///
/// Fault rates are probabilities per reply (disconnect: per request).
#[derive(Parser, Debug)]
#[command(
    name = "gonio-sim",
    version,
    about,
    long_about,
    verbatim_doc_comment,
    allow_negative_numbers = true
)]
struct Args {
    /// Path of the symbolic link to publish the port at (stable across simulated
    /// reconnects).
    #[arg(long, default_value = "/tmp/gonio-sim.tty")]
    link: PathBuf,
    /// Device time per real time: 1 = real time, 100 = moves a hundred times faster.
    #[arg(long, default_value_t = 1.0)]
    time_scale: f64,
    /// Seed of every random draw (noise and faults).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Number of tilt axes (1 or 2).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=2))]
    axes: u8,
    /// RMS positioning noise after each move, millidegrees.
    #[arg(long, default_value_t = 0.05)]
    position_noise_mdeg: f64,
    /// Backlash dead band, millidegrees.
    #[arg(long, default_value_t = 2.0)]
    backlash_mdeg: f64,
    /// Probability of dropping a reply.
    #[arg(long, default_value_t = 0.0)]
    drop_reply: f64,
    /// Probability of removing one byte from a reply.
    #[arg(long, default_value_t = 0.0)]
    drop_byte: f64,
    /// Probability of corrupting one byte of a reply (bad checksum).
    #[arg(long, default_value_t = 0.0)]
    corrupt: f64,
    /// Probability of delaying a reply by --delay-ms.
    #[arg(long, default_value_t = 0.0)]
    delay: f64,
    /// Delay of a delayed reply, milliseconds.
    #[arg(long, default_value_t = 300)]
    delay_ms: u64,
    /// Probability of sending a reply twice.
    #[arg(long, default_value_t = 0.0)]
    duplicate: f64,
    /// Probability of a spurious alert before a reply.
    #[arg(long, default_value_t = 0.0)]
    spurious_alert: f64,
    /// Probability of unplugging after a request.
    #[arg(long, default_value_t = 0.0)]
    disconnect: f64,
    /// An unplug also power-cycles the stage (loses the reference).
    #[arg(long)]
    disconnect_loses_home: bool,
    /// Probability that a move stalls.
    #[arg(long, default_value_t = 0.0)]
    stall: f64,
    /// Probability that a move trips a limit switch.
    #[arg(long, default_value_t = 0.0)]
    limit_trip: f64,
    /// Probability of a driver fault during a move.
    #[arg(long, default_value_t = 0.0)]
    driver_fault: f64,
    /// Protocol version to announce (to test hosts against other versions).
    #[arg(long, default_value_t = oneshot_brdf::protocol::PROTOCOL_VERSION)]
    protocol_version: u32,
}

fn main() -> ExitCode {
    // A closed stdout ends the process quietly, as Unix tools do.
    // SAFETY: resetting a signal's disposition to the default before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let a = Args::parse();
    for (name, p) in [
        ("drop-reply", a.drop_reply),
        ("drop-byte", a.drop_byte),
        ("corrupt", a.corrupt),
        ("delay", a.delay),
        ("duplicate", a.duplicate),
        ("spurious-alert", a.spurious_alert),
        ("disconnect", a.disconnect),
        ("stall", a.stall),
        ("limit-trip", a.limit_trip),
        ("driver-fault", a.driver_fault),
    ] {
        if !(0.0..=1.0).contains(&p) {
            eprintln!("error: --{name} is a probability, between 0 and 1; got {p}");
            return ExitCode::from(2);
        }
    }
    if !(a.time_scale.is_finite() && a.time_scale > 0.0) {
        eprintln!("error: --time-scale must be positive, got {}", a.time_scale);
        return ExitCode::from(2);
    }
    let defaults = StageParams::default();
    let per_mdeg = defaults.usteps_per_deg as f64 / 1000.0;
    let cfg = SimConfig {
        params: StageParams {
            axes: a.axes,
            position_noise_usteps: a.position_noise_mdeg * per_mdeg,
            backlash_usteps: a.backlash_mdeg * per_mdeg,
            protocol: a.protocol_version,
            ..defaults
        },
        motion_faults: MotionFaults {
            stall: a.stall,
            limit: a.limit_trip,
            driver: a.driver_fault,
        },
        link: LinkFaults {
            drop_reply: a.drop_reply,
            drop_byte: a.drop_byte,
            corrupt: a.corrupt,
            delay: a.delay,
            delay_ms: a.delay_ms,
            duplicate: a.duplicate,
            spurious_alert: a.spurious_alert,
            disconnect: a.disconnect,
            disconnect_loses_home: a.disconnect_loses_home,
            reconnect_ms: 200,
        },
        seed: a.seed,
        link_path: Some(a.link.clone()),
    };
    let server = match SimServer::start(cfg, Arc::new(ScaledClock::new(a.time_scale))) {
        Ok(s) => s,
        Err(e) => {
            eprintln!(
                "error: cannot start the simulated stage at {}: {e} (is the folder writable?)",
                a.link.display()
            );
            return ExitCode::from(2);
        }
    };
    println!("{}", server.path().display());
    eprintln!(
        "gonio-sim: serving the simulated GT-2 stage at {} (Ctrl-C to stop)",
        server.path().display()
    );
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = stop.clone();
    if ctrlc::set_handler(move || s2.store(true, Ordering::SeqCst)).is_err() {
        eprintln!("warning: cannot install the Ctrl-C handler; kill the process to stop");
    }
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let stats = server.handle().stats();
    drop(server);
    eprintln!("gonio-sim: stopped after {} requests", stats.requests);
    ExitCode::SUCCESS
}
