//! The `gyrostar` command: parses the command line, runs it, maps errors to exit codes
//! (1; clap's own 2 for a command line it refuses; 130 and 143 for SIGINT and SIGTERM,
//! which remove the outputs being written: `cli::interrupt`).

use clap::Parser;

fn main() {
    let cli = gyrostar::cli::Cli::parse();
    gyrostar::cli::interrupt::install();
    if let Err(error) = gyrostar::cli::run(cli) {
        // One line, naming what went wrong and where; details on the following lines.
        eprintln!("gyrostar: error: {error}");
        let mut source = std::error::Error::source(&error);
        while let Some(cause) = source {
            let text = cause.to_string();
            if !error.to_string().contains(&text) {
                eprintln!("  caused by: {text}");
            }
            source = cause.source();
        }
        std::process::exit(1);
    }
}
