//! The fuzz harness of issue #14 ("bad input never gives a wrong answer"): seeded
//! mutations of real simulated logs (a flight and its reconstruction, each zstd and
//! uncompressed) through `info`, `info --json`, `reconstruct` and `evaluate`, each run
//! with a time limit and classified by the rule in [`classify`]. `docs/fuzzing.md` says
//! what it does and how to run it; `tools/fuzz` runs the acceptance test.
//!
//! Environment: `GYROSTAR_FUZZ_MUTANTS` (2000), `GYROSTAR_FUZZ_SEED` (1414),
//! `GYROSTAR_FUZZ_WORKERS` (2), `GYROSTAR_FUZZ_TIMEOUT_S` (10), `GYROSTAR_FUZZ_KEEP`
//! (a directory: each failing mutant is kept there with its counterpart log and the
//! commands that fail), `GYROSTAR_FUZZ_ONLY` (comma-separated mutant indices: rerun
//! those alone).

mod bases;
mod classify;
mod compare;
mod layout;
mod mutate;
mod report;
mod run;

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::Value;

use bases::{Base, Role, Setup};
use classify::{Outcome, Verdict};
use mutate::Kind;

/// What a command's run is judged by.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Check {
    InfoJson,
    InfoText,
    Reconstruct,
    Evaluate,
}

/// One command run on every mutant of a role.
pub struct Cmd {
    pub label: &'static str,
    pub check: Check,
    pub args: &'static [&'static str],
}

/// The flight's and the reconstruction's names in every directory a command runs in.
pub const FLIGHT: &str = "flight.mcap";
pub const RECON: &str = "recon.mcap";

const EVALUATE: &[&str] = &[
    "evaluate",
    RECON,
    "--truth",
    FLIGHT,
    "--warm-up",
    "10",
    "--throw-tolerance",
    "30",
    "--json",
    "out.json",
    "-o",
    "out.mcap",
];

/// The commands a damaged flight goes through (`info --json` before `info`, whose
/// verdict leans on it).
pub const FLIGHT_COMMANDS: &[Cmd] = &[
    Cmd {
        label: "info --json",
        check: Check::InfoJson,
        args: &["info", "--json", FLIGHT],
    },
    Cmd {
        label: "info",
        check: Check::InfoText,
        args: &["info", FLIGHT],
    },
    Cmd {
        label: "reconstruct",
        check: Check::Reconstruct,
        args: &[
            "reconstruct",
            FLIGHT,
            "-o",
            "out.mcap",
            "--json",
            "--threads",
            "1",
        ],
    },
    Cmd {
        label: "evaluate (damaged truth)",
        check: Check::Evaluate,
        args: EVALUATE,
    },
];

/// The commands a damaged reconstruction goes through.
pub const RECON_COMMANDS: &[Cmd] = &[
    Cmd {
        label: "info --json",
        check: Check::InfoJson,
        args: &["info", "--json", RECON],
    },
    Cmd {
        label: "info",
        check: Check::InfoText,
        args: &["info", RECON],
    },
    Cmd {
        label: "evaluate (damaged recon)",
        check: Check::Evaluate,
        args: EVALUATE,
    },
];

/// What the undamaged log gives a command.
pub struct Expected {
    pub stdout: Value,
    pub out_json: Option<Value>,
    pub out_mcap: Option<compare::Decoded>,
    pub stderr: String,
}

/// The run's settings, from the environment.
pub struct Config {
    pub mutants: usize,
    pub seed: u64,
    pub workers: usize,
    pub timeout: Duration,
    pub keep: Option<PathBuf>,
    pub only: Option<Vec<usize>>,
}

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    match std::env::var(name) {
        Ok(text) => text
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("{name}={text} does not parse")),
        Err(_) => default,
    }
}

impl Config {
    pub fn from_env(default_mutants: usize) -> Config {
        Config {
            mutants: env_or("GYROSTAR_FUZZ_MUTANTS", default_mutants),
            seed: env_or("GYROSTAR_FUZZ_SEED", 1414),
            workers: env_or("GYROSTAR_FUZZ_WORKERS", 2usize).max(1),
            timeout: Duration::from_secs_f64(env_or("GYROSTAR_FUZZ_TIMEOUT_S", 10.0)),
            keep: std::env::var_os("GYROSTAR_FUZZ_KEEP").map(PathBuf::from),
            only: std::env::var("GYROSTAR_FUZZ_ONLY").ok().map(|text| {
                text.split(',')
                    .map(|i| i.trim().parse().expect("GYROSTAR_FUZZ_ONLY: indices"))
                    .collect()
            }),
        }
    }
}

/// One command's verdict on one mutant.
pub struct CmdResult {
    pub label: &'static str,
    pub args: &'static [&'static str],
    pub verdict: Verdict,
    pub elapsed_s: f64,
}

/// Everything about one mutant.
pub struct MutantResult {
    pub index: usize,
    pub base: &'static str,
    pub kind: Kind,
    pub description: String,
    pub commands: Vec<CmdResult>,
}

impl MutantResult {
    pub fn failures(&self) -> impl Iterator<Item = &CmdResult> {
        self.commands.iter().filter(|c| c.verdict.0.is_failure())
    }
}

/// The names of a role's damaged log and of its undamaged counterpart.
fn names(role: Role) -> (&'static str, &'static str) {
    match role {
        Role::Flight => (FLIGHT, RECON),
        Role::Recon => (RECON, FLIGHT),
    }
}

fn commands(role: Role) -> &'static [Cmd] {
    match role {
        Role::Flight => FLIGHT_COMMANDS,
        Role::Recon => RECON_COMMANDS,
    }
}

/// Puts `bytes` in `dir` under the role's name and links the undamaged counterpart.
pub fn stage(setup: &Setup, dir: &Path, role: Role, bytes: &[u8]) {
    let (damaged, other) = names(role);
    for name in [damaged, other] {
        let _ = std::fs::remove_file(dir.join(name));
    }
    std::fs::write(dir.join(damaged), bytes).expect("write mutant");
    std::os::unix::fs::symlink(setup.counterpart(role), dir.join(other)).expect("link counterpart");
}

/// Runs `cmd` in `dir` (its outputs removed first).
pub fn execute(setup: &Setup, dir: &Path, cmd: &Cmd) -> run::Run {
    for name in ["out.mcap", "out.json"] {
        let _ = std::fs::remove_file(dir.join(name));
    }
    run::run(&setup.bin, dir, cmd.args, setup.timeout)
}

/// What a successful run wrote, decoded.
pub fn observe(dir: &Path, cmd: &Cmd, run: &run::Run) -> Result<Expected, String> {
    let stdout = match cmd.check {
        Check::InfoJson | Check::Reconstruct => compare::json(&run.stdout)?,
        Check::InfoText | Check::Evaluate => {
            Value::String(String::from_utf8_lossy(&run.stdout).into_owned())
        }
    };
    let writes_json = cmd.args.contains(&"out.json");
    let writes_mcap = cmd.args.contains(&"out.mcap");
    let out_json = if writes_json {
        let bytes = std::fs::read(dir.join("out.json")).map_err(|e| format!("out.json: {e}"))?;
        Some(compare::json(&bytes)?)
    } else {
        None
    };
    let out_mcap = if writes_mcap {
        Some(compare::decode(&dir.join("out.mcap")).map_err(|e| format!("out.mcap: {e}"))?)
    } else {
        None
    };
    Ok(Expected {
        stdout,
        out_json,
        out_mcap,
        stderr: run.stderr.clone(),
    })
}

/// The first difference between what a run wrote and what the undamaged log gives.
fn difference(expected: &Expected, got: &Expected) -> Option<String> {
    if let Some(d) = compare::json_diff(&expected.stdout, &got.stdout) {
        return Some(format!("stdout {d}"));
    }
    if let (Some(a), Some(b)) = (&expected.out_json, &got.out_json)
        && let Some(d) = compare::json_diff(a, b)
    {
        return Some(format!("out.json {d}"));
    }
    match (&expected.out_mcap, &got.out_mcap) {
        (Some(a), Some(b)) => compare::diff(a, b).map(|d| format!("out.mcap: {d}")),
        _ => None,
    }
}

/// Judges one run of `cmd` on a mutant of `base`; `json` is the same mutant's
/// `info --json` verdict (for `info`, which prints the same report as text).
fn judge(
    base: &Base,
    dir: &Path,
    cmd_index: usize,
    run: &run::Run,
    json: Option<&Verdict>,
) -> Verdict {
    let cmd = &commands(base.role)[cmd_index];
    if let Some(verdict) = classify::failed_run(run) {
        return verdict;
    }
    let expected = &base.expected[cmd_index];
    let warning = classify::new_warning(run, &expected.stderr, names(base.role).0);
    let got = match observe(dir, cmd, run) {
        Ok(got) => got,
        Err(e) => return classify::equal_or_not(Some(e), warning),
    };
    let Some(different) = difference(expected, &got) else {
        return (Outcome::CleanEqual, String::new());
    };
    match (cmd.check, warning) {
        (Check::InfoJson, Some(warning)) => {
            match classify::intact_part(&got.stdout, &expected.stdout) {
                Ok(()) => (Outcome::WarnedIntact, warning),
                Err(e) => (Outcome::WarnedDifferent, format!("{e}; {warning}")),
            }
        }
        (Check::InfoText, Some(warning)) if json.is_some_and(|v| v.0 == Outcome::WarnedIntact) => {
            (Outcome::WarnedIntact, warning)
        }
        (_, warning) => classify::equal_or_not(Some(different), warning),
    }
}

/// Runs every command of `base`'s role on `bytes` in `dir`.
pub fn run_case(setup: &Setup, base: &Base, dir: &Path, bytes: &[u8]) -> Vec<CmdResult> {
    stage(setup, dir, base.role, bytes);
    let mut out: Vec<CmdResult> = Vec::new();
    for (i, cmd) in commands(base.role).iter().enumerate() {
        let run = execute(setup, dir, cmd);
        let json = out
            .iter()
            .find(|c| c.label == "info --json")
            .map(|c| &c.verdict);
        let verdict = judge(base, dir, i, &run, json);
        out.push(CmdResult {
            label: cmd.label,
            args: cmd.args,
            verdict,
            elapsed_s: run.elapsed.as_secs_f64(),
        });
    }
    out
}

/// Mutant `index`'s base and kind: the kinds in turn, the bases rotating under them, so
/// that any 16 consecutive mutants cover every kind and 64 every pair that applies.
fn assignment(setup: &Setup, index: usize) -> (usize, Kind) {
    let kind = Kind::ALL[index % Kind::ALL.len()];
    let n = setup.bases.len();
    let first = (index / Kind::ALL.len() + index) % n;
    let base = (0..n)
        .map(|k| (first + k) % n)
        .find(|&b| kind.applies_to(&setup.bases[b].layout))
        .expect("every kind applies to some base");
    (base, kind)
}

/// Builds and runs mutant `index` in `dir`.
pub fn run_mutant(setup: &Setup, config: &Config, index: usize, dir: &Path) -> MutantResult {
    let (b, kind) = assignment(setup, index);
    let base = &setup.bases[b];
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    rng.set_stream(index as u64);
    let mutation = mutate::mutate(kind, &base.bytes, &base.layout, &mut rng);
    let commands = run_case(setup, base, dir, &mutation.bytes);
    let result = MutantResult {
        index,
        base: base.name,
        kind,
        description: mutation.description,
        commands,
    };
    if let Some(keep) = &config.keep
        && result.failures().next().is_some()
    {
        report::keep(setup, config, base, &result, &mutation.bytes, keep);
    }
    result
}

/// Runs the configured mutants on `config.workers` threads; results in index order.
pub fn fuzz(setup: &Setup, config: &Config) -> (Vec<MutantResult>, Duration) {
    let indices: Vec<usize> = match &config.only {
        Some(only) => only.clone(),
        None => (0..config.mutants).collect(),
    };
    let next = AtomicUsize::new(0);
    let results = Mutex::new(Vec::new());
    let start = Instant::now();
    std::thread::scope(|scope| {
        for worker in 0..config.workers {
            let (next, results, indices) = (&next, &results, &indices);
            scope.spawn(move || {
                let dir = setup.dir.path().join(format!("worker-{worker}"));
                std::fs::create_dir_all(&dir).expect("worker directory");
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&index) = indices.get(i) else { break };
                    let result = run_mutant(setup, config, index, &dir);
                    let mut all = results.lock().expect("results");
                    all.push(result);
                    if all.len() % 100 == 0 {
                        eprintln!(
                            "fuzz: {} of {} mutants, {:.0} s",
                            all.len(),
                            indices.len(),
                            start.elapsed().as_secs_f64()
                        );
                    }
                }
            });
        }
    });
    let mut results = results.into_inner().expect("results");
    results.sort_by_key(|r| r.index);
    (results, start.elapsed())
}

/// Runs the harness and fails, after printing the counts and each failure, if any mutant
/// breaks the rule.
fn fuzz_and_check(setup: &Setup, config: &Config) {
    let (results, elapsed) = fuzz(setup, config);
    print!("{}", report::render(setup, config, &results, elapsed));
    let failures: usize = results.iter().map(|r| r.failures().count()).sum();
    assert_eq!(
        failures, 0,
        "{failures} runs broke the rule (listed above with their seed and index)"
    );
}

/// The harness checks itself: the undamaged logs are clean-equal through every command,
/// and a log cut in half is, to `info`, a warning and the intact part (README, `info`).
fn self_check(setup: &Setup) {
    let dir = setup.dir.path().join("self-check");
    std::fs::create_dir_all(&dir).expect("self-check directory");
    for base in &setup.bases {
        for c in run_case(setup, base, &dir, &base.bytes) {
            assert_eq!(
                c.verdict.0,
                Outcome::CleanEqual,
                "{} on the undamaged {}: {}",
                c.label,
                base.name,
                c.verdict.1
            );
        }
    }
    let base = &setup.bases[0];
    let half = &base.bytes[..base.bytes.len() / 2];
    let results = run_case(setup, base, &dir, half);
    for c in results.iter().filter(|c| c.label.starts_with("info")) {
        assert_eq!(
            c.verdict.0,
            Outcome::WarnedIntact,
            "{} on {} cut in half: {}",
            c.label,
            base.name,
            c.verdict.1
        );
    }
}

#[test]
fn fuzz_smoke_thirty_mutants() {
    let config = Config {
        mutants: 30,
        only: None,
        ..Config::from_env(30)
    };
    let setup = Setup::new(config.timeout);
    self_check(&setup);
    fuzz_and_check(&setup, &config);
}

#[test]
#[ignore = "acceptance: 2000 mutants through info, reconstruct and evaluate (~8 min on 2 cores)"]
fn fuzz_acceptance() {
    let config = Config::from_env(2000);
    let setup = Setup::new(config.timeout);
    self_check(&setup);
    fuzz_and_check(&setup, &config);
}
