//! SIGINT and SIGTERM: the `.partial` files being written are removed (the registry in
//! [`crate::io::writer`]), one line says so on stderr, and the process exits with
//! 128 + the signal's number (130, 143), as a shell reports a process a signal ended.
//! A previous output under the same name is never touched: it is only ever replaced by
//! the rename that finishes a write.

/// Installs the handler: a thread that waits for the first SIGINT or SIGTERM. Without
/// it (or where it cannot be installed) a signal ends the process as the system does,
/// leaving any `.partial` file behind.
#[cfg(unix)]
pub fn install() {
    use signal_hook::consts::{SIGINT, SIGTERM};
    use signal_hook::iterator::Signals;

    let mut signals = match Signals::new([SIGINT, SIGTERM]) {
        Ok(signals) => signals,
        Err(e) => {
            eprintln!(
                "gyrostar: warning: no interrupt handler ({e}); an interruption leaves OUTPUT.partial behind"
            );
            return;
        }
    };
    let spawned = std::thread::Builder::new()
        .name("interrupt".into())
        .spawn(move || {
            if let Some(signal) = signals.forever().next() {
                let name = if signal == SIGINT {
                    "SIGINT"
                } else {
                    "SIGTERM"
                };
                crate::io::writer::remove_partials_then(|removed| {
                    eprintln!("{}", message(name, removed));
                    std::process::exit(128 + signal)
                })
            }
        });
    if let Err(e) = spawned {
        eprintln!("gyrostar: warning: no interrupt handler ({e})");
    }
}

/// Elsewhere the system's own handling stays.
#[cfg(not(unix))]
pub fn install() {}

/// The line printed on an interruption by `signal`, having removed `removed`.
pub fn message(signal: &str, removed: &[std::path::PathBuf]) -> String {
    if removed.is_empty() {
        return format!("gyrostar: interrupted ({signal})");
    }
    let names: Vec<String> = removed.iter().map(|p| p.display().to_string()).collect();
    format!(
        "gyrostar: interrupted ({signal}); removed {}",
        names.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_line_names_the_signal_and_the_files() {
        assert_eq!(message("SIGINT", &[]), "gyrostar: interrupted (SIGINT)");
        assert_eq!(
            message(
                "SIGTERM",
                &["a.mcap.partial".into(), "b.json.partial".into()]
            ),
            "gyrostar: interrupted (SIGTERM); removed a.mcap.partial, b.json.partial"
        );
    }
}
