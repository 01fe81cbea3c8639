//! Running one command on a mutant: the binary under a time limit (killed when it runs
//! over: a hang) and an address-space limit (`ulimit -v`, so that a huge allocation fails
//! at once, as it would on a smaller machine, instead of taking the shared machine's
//! memory), one rayon thread, no backtraces; stdout and stderr kept.

use std::fs::File;
use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The child's address-space limit, KiB (4 GiB: ten times what any command needs here).
const ADDRESS_SPACE_KIB: u64 = 4 << 20;

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    Exited(i32),
    Signal(i32),
    TimedOut,
}

/// One finished run.
pub struct Run {
    pub status: Status,
    pub stdout: Vec<u8>,
    pub stderr: String,
    pub elapsed: Duration,
}

/// Runs `bin args` in `dir` with the limits above.
pub fn run(bin: &Path, dir: &Path, args: &[&str], timeout: Duration) -> Run {
    let stdout_path = dir.join("stdout.txt");
    let stderr_path = dir.join("stderr.txt");
    let stdout = File::create(&stdout_path).expect("stdout file");
    let stderr = File::create(&stderr_path).expect("stderr file");
    let start = Instant::now();
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "ulimit -v {ADDRESS_SPACE_KIB} && exec \"$0\" \"$@\""
        ))
        .arg(bin)
        .args(args)
        .current_dir(dir)
        .env("RAYON_NUM_THREADS", "1")
        .env("RUST_BACKTRACE", "0")
        .stdin(Stdio::null())
        .stdout(stdout)
        .stderr(stderr)
        .spawn()
        .expect("spawn gyrostar");
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait for gyrostar") {
            break match (status.code(), status.signal()) {
                (Some(code), _) => Status::Exited(code),
                (None, Some(signal)) => Status::Signal(signal),
                (None, None) => Status::Signal(0),
            };
        }
        if start.elapsed() > timeout {
            // SIGKILL to the child itself: `exec` made it gyrostar, not the shell.
            let _ = child.kill();
            let _ = child.wait();
            break Status::TimedOut;
        }
        std::thread::sleep(Duration::from_millis(2));
    };
    let elapsed = start.elapsed();
    Run {
        status,
        stdout: std::fs::read(&stdout_path).unwrap_or_default(),
        stderr: String::from_utf8_lossy(&std::fs::read(&stderr_path).unwrap_or_default())
            .into_owned(),
        elapsed,
    }
}
