//! The `gyrostar` command: parses the command line, runs it, maps errors to exit codes
//! (1; clap's own 2 for a command line it refuses; 130 and 143 for SIGINT and SIGTERM,
//! which remove the outputs being written: `cli::interrupt`).

use clap::Parser;

fn main() {
    let cli = gyrostar::cli::Cli::parse();
    gyrostar::cli::interrupt::install();
    // A panic is a bug; if one escapes, it still ends in one line that names the command
    // and its files (the outputs being written are removed as the stack unwinds).
    let panic_message = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
    let slot = panic_message.clone();
    std::panic::set_hook(Box::new(move |info| {
        if let Ok(mut m) = slot.lock() {
            *m = info.to_string();
        }
    }));
    let outcome = std::panic::catch_unwind(move || gyrostar::cli::run(cli));
    let result = outcome.unwrap_or_else(|_| {
        let args: Vec<String> = std::env::args().skip(1).collect();
        let message = panic_message.lock().map(|m| m.clone()).unwrap_or_default();
        // `gyrostar … | head`: stdout closed early is how a pipe ends, not a bug; the
        // outputs were removed as the stack unwound. Quiet, as SIGPIPE would be.
        if message.contains("failed printing to stdout") && message.contains("Broken pipe") {
            std::process::exit(141);
        }
        eprintln!(
            "gyrostar: error: internal error (a bug: please report it) running `{}`: {}",
            args.join(" "),
            message.replace('\n', " ")
        );
        std::process::exit(101);
    });
    if let Err(error) = result {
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
