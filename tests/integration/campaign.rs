//! `gyrostar campaign`: the plan's grid and shard order, the refusals, one shard against
//! `--all` (the same result file, byte for byte, on another thread count), the merged
//! table, summary and plot, and the Slurm scripts with their resubmission of the missing
//! shards. The real Slurm run is tools/slurm-campaign-test, in `.ci/run`.
//!
//! Default tier: the runs are 10-minute white-noise flights (about 1 s each here).

use std::path::Path;

use crate::common::{gyrostar, run_ok, temp_dir};

/// A two-point, one-seed campaign of short flights, written to `dir/NAME.json`.
fn tiny(dir: &Path, name: &str, description: &str) -> std::path::PathBuf {
    let path = dir.join(format!("{name}.json"));
    let text = format!(
        r#"{{
  "name": "{name}",
  "description": "{description}",
  "base": {{"preset": "white-noise", "duration_s": 600}},
  "vary": [{{"parameter": "simulate.gyro_box_a.gain_sigma", "values": [7e-5, 1e-3]}}],
  "seeds": [3],
  "chain": {{"evaluate": {{"throw_s": 45, "throw_tolerance_s": 15, "warm_up_s": 60}}}},
  "plot": {{"figure": "ukf_estimate_rms_arcsec", "parameter": "simulate.gyro_box_a.gain_sigma",
           "reference": {{"value": 54, "label": "the requirement"}}}}
}}
"#
    );
    std::fs::write(&path, text).expect("write a file");
    path
}

fn text(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

fn stderr(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// Runs gyrostar, insisting that it fails with every one of `expect` in its message
/// (and no panic).
fn fails_with(args: &[&str], expect: &[&str]) {
    let out = gyrostar(args);
    let message = stderr(&out);
    assert!(
        !out.status.success(),
        "gyrostar {} succeeded",
        args.join(" ")
    );
    assert!(!message.contains("panicked"), "{message}");
    for e in expect {
        assert!(
            message.contains(e),
            "gyrostar {}: `{e}` not in: {message}",
            args.join(" ")
        );
    }
}

#[test]
fn the_plan_is_the_grid_in_shard_order() {
    let dir = temp_dir();
    let path = dir.path().join("grid.json");
    std::fs::write(
        &path,
        r#"{
            "name": "grid",
            "base": {"preset": "white-noise", "duration_s": 600},
            "vary": [
                {"parameter": "simulate.star_camera.outlier_fraction", "values": [0.0, 0.1]},
                {"parameter": "simulate.gyro_box_a.noise.white_noise_arcsec_s",
                 "range": {"from": 10, "to": 40, "steps": 3}}
            ],
            "seeds": [5, 9]
        }"#,
    )
    .expect("write a file");
    let out = run_ok(&[
        "campaign",
        "plan",
        path.to_str().expect("a UTF-8 path"),
        "--json",
    ]);
    let plan: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let runs = plan["runs"].as_array().expect("a list");
    assert_eq!(runs.len(), 2 * 3 * 2);
    assert_eq!(plan["points"], 6);
    // Point-major, the first parameter slowest, the seeds innermost.
    let key = |r: &serde_json::Value| {
        (
            r["parameters"]["simulate.star_camera.outlier_fraction"]
                .as_f64()
                .expect("a number"),
            r["parameters"]["simulate.gyro_box_a.noise.white_noise_arcsec_s"]
                .as_f64()
                .expect("a number"),
            r["seed"].as_u64().expect("an integer"),
        )
    };
    assert_eq!(key(&runs[0]), (0.0, 10.0, 5));
    assert_eq!(key(&runs[1]), (0.0, 10.0, 9));
    assert_eq!(key(&runs[2]), (0.0, 25.0, 5));
    assert_eq!(key(&runs[6]), (0.1, 10.0, 5));
    assert_eq!(key(&runs[11]), (0.1, 40.0, 9));
    for (k, r) in runs.iter().enumerate() {
        assert_eq!(r["shard"], k);
        assert_eq!(r["point"], k / 2);
    }
    assert_eq!(plan["sha256"].as_str().expect("text").len(), 64);

    // zip: the i-th values together.
    let text = std::fs::read_to_string(&path)
        .expect("read a file")
        .replace(
            r#""seeds": [5, 9]"#,
            r#""seeds": {"count": 3, "first": 10}, "grid": "zip""#,
        )
        .replace(r#""values": [0.0, 0.1]"#, r#""values": [0.0, 0.1, 0.2]"#);
    std::fs::write(&path, text).expect("write a file");
    let out = run_ok(&[
        "campaign",
        "plan",
        path.to_str().expect("a UTF-8 path"),
        "--json",
    ]);
    let plan: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(plan["points"], 3);
    let runs = plan["runs"].as_array().expect("a list");
    assert_eq!(runs.len(), 9);
    assert_eq!(key(&runs[8]), (0.2, 40.0, 12));
}

#[test]
fn bad_campaigns_are_refused_naming_the_field() {
    let dir = temp_dir();
    let path = tiny(dir.path(), "bad", "");
    let original = std::fs::read_to_string(&path).expect("read a file");
    let refused = |replace: (&str, &str), expect: &[&str]| {
        let changed = original.replace(replace.0, replace.1);
        assert_ne!(
            changed, original,
            "the test's edit {replace:?} changed nothing"
        );
        std::fs::write(&path, changed).expect("write a file");
        fails_with(
            &["campaign", "plan", path.to_str().expect("a UTF-8 path")],
            expect,
        );
    };
    refused(
        ("gyro_box_a.gain_sigma", "gyro_box_a.gain_sigm"),
        &["bad.json", "gain_sigm", "unknown field"],
    );
    refused(
        ("simulate.gyro_box_a.gain_sigma", "gain_sigma"),
        &["bad.json", "parameter `gain_sigma`", "not a setting"],
    );
    refused(("[7e-5, 1e-3]", "[-1, 1e-3]"), &["bad.json", "simulate"]);
    refused(("[7e-5, 1e-3]", "[]"), &["bad.json", "no values"]);
    refused(("\"seeds\": [3]", "\"seeds\": []"), &["seeds"]);
    refused(
        ("\"chain\": {", "\"chain\": {\"fit\": [\"gains\"], "),
        &["chain.fit", "calibrate"],
    );
    refused(("\"name\"", "\"nam\""), &["bad.json", "nam"]);
    refused(
        ("\"name\": \"bad\"", "\"name\": \"../bad\""),
        &["bad.json: name", "../bad"],
    );

    std::fs::write(&path, &original).expect("write a file");
    fails_with(
        &[
            "campaign",
            "run",
            path.to_str().expect("a UTF-8 path"),
            "--shard",
            "2",
        ],
        &["shard 2 is not in the plan: it has 2 runs"],
    );
}

#[test]
fn one_shard_equals_all_and_the_merge_holds_every_run() {
    let dir = temp_dir();
    let path = tiny(dir.path(), "tiny", "first");
    let p = path.to_str().expect("a UTF-8 path");
    let all = dir.path().join("all");
    let one = dir.path().join("one");
    let (all_s, one_s) = (
        all.to_str().expect("a UTF-8 path"),
        one.to_str().expect("a UTF-8 path"),
    );
    run_ok(&[
        "campaign",
        "run",
        p,
        "--all",
        "--out",
        all_s,
        "--threads",
        "2",
    ]);
    run_ok(&[
        "campaign",
        "run",
        p,
        "--shard",
        "1",
        "--out",
        one_s,
        "--threads",
        "1",
    ]);
    let result = |out: &Path, shard: usize| {
        std::fs::read(out.join(format!("shards/shard-{shard:05}/result.json")))
            .expect("read a file")
    };
    assert_eq!(
        result(&all, 1),
        result(&one, 1),
        "shard 1's result depends on how it ran"
    );
    // Only the report is kept.
    let shard_dir = all.join("shards/shard-00001");
    assert!(shard_dir.join("report.json").is_file());
    assert!(!shard_dir.join("flight.mcap").exists() && !shard_dir.join("recon.mcap").exists());

    // A second --all keeps what is done.
    let again = run_ok(&["campaign", "run", p, "--all", "--out", all_s, "--json"]);
    let again: serde_json::Value = serde_json::from_slice(&again.stdout).expect("JSON");
    assert_eq!(again["kept"], serde_json::json!([0, 1]));
    assert_eq!(again["ran"], serde_json::json!([]));

    let table = dir.path().join("table");
    run_ok(&[
        "campaign",
        "merge",
        p,
        "--out",
        all_s,
        "-o",
        table.to_str().expect("a UTF-8 path"),
    ]);
    let csv = std::fs::read_to_string(dir.path().join("table.csv")).expect("read a file");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    for column in [
        "shard",
        "point",
        "seed",
        "simulate.gyro_box_a.gain_sigma",
        "parent_difference_rms_arcsec",
        "star_camera_difference_rms_arcsec",
        "solutions_rejected_fraction",
        "gyrostar_version",
        "campaign_sha256",
    ] {
        assert!(header.contains(&column), "no column {column} in {header:?}");
    }
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2);
    let col = |name: &str| header.iter().position(|h| *h == name).expect("the column");
    assert_eq!(rows[1][col("simulate.gyro_box_a.gain_sigma")], "0.001");
    // The rejected fraction is the counts' ratio.
    for row in &rows {
        let n: f64 = row[col("solutions")].parse().expect("a number");
        let rejected: f64 = row[col("solutions_rejected")].parse().expect("a number");
        let fraction: f64 = row[col("solutions_rejected_fraction")]
            .parse()
            .expect("a number");
        assert_eq!(fraction, rejected / n);
    }
    let parent: f64 = rows[0][col("parent_difference_rms_arcsec")]
        .parse()
        .expect("a number");
    assert!(parent > 3.0 && parent < 30.0, "parent difference {parent}″");
    // The row is the shard's own result.
    let r: serde_json::Value = serde_json::from_slice(&result(&all, 0)).expect("JSON");
    assert_eq!(
        r["figures"]["parent_difference_rms_arcsec"]
            .as_f64()
            .expect("a number"),
        parent
    );
    let summary: serde_json::Value = serde_json::from_slice(
        &std::fs::read(dir.path().join("table.summary.json")).expect("read"),
    )
    .expect("JSON");
    assert_eq!(summary["merged"], 2);
    assert_eq!(summary["gyrostar_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(
        summary["points"][0]["figures"]["parent_difference_rms_arcsec"]["mean"],
        parent
    );
    // The file's plot: its figure, and its reference line dashed with its label.
    assert_eq!(summary["plot"]["figure"], "ukf_estimate_rms_arcsec");
    let svg = std::fs::read_to_string(dir.path().join("table.svg")).expect("read a file");
    assert!(
        svg.starts_with("<?xml") && svg.contains("<circle"),
        "no runs drawn"
    );
    assert!(
        svg.contains("the requirement") && svg.contains("stroke-dasharray"),
        "no reference line"
    );
    let parquet = std::fs::read(dir.path().join("table.parquet")).expect("read a file");
    assert_eq!(&parquet[..4], b"PAR1");

    // A directory missing shard 0 is refused, naming it; --allow-missing merges the rest.
    let t2 = dir.path().join("partial");
    let t2_s = t2.to_str().expect("a UTF-8 path");
    fails_with(
        &["campaign", "merge", p, "--out", one_s, "-o", t2_s],
        &["1 of 2 shards have no result: shard 0"],
    );
    assert!(
        !dir.path().join("partial.csv").exists(),
        "a refused merge wrote a table"
    );
    let merge = ["campaign", "merge", p, "--out", one_s, "-o", t2_s];
    let out = run_ok(&[&merge[..], &["--allow-missing", "--json"]].concat());
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(summary["merged"], 1);
    assert_eq!(summary["missing"][0][0], 0);

    // The results belong to the file they were run from: an edited file is another campaign.
    let edited = std::fs::read_to_string(&path)
        .expect("read a file")
        .replace("first", "second");
    std::fs::write(&path, edited).expect("write a file");
    fails_with(
        &[
            "campaign",
            "merge",
            p,
            "--out",
            all_s,
            "-o",
            table.to_str().expect("a UTF-8 path"),
        ],
        &["the result of another campaign file"],
    );
}

#[test]
fn slurm_scripts_run_the_array_and_resubmit_only_missing_shards() {
    let dir = temp_dir();
    let path = tiny(dir.path(), "arr", "");
    let p = path.to_str().expect("a UTF-8 path");
    let out = dir.path().join("runs");
    let scripts = dir.path().join("scripts");
    run_ok(&[
        "campaign",
        "slurm",
        p,
        "-o",
        scripts.to_str().expect("a UTF-8 path"),
        "--out",
        out.to_str().expect("a UTF-8 path"),
        "--cpus-per-task",
        "2",
        "--time",
        "00:10:00",
        "--partition",
        "debug",
        "--max-running",
        "8",
        "--sbatch=--constraint=cpu",
    ]);
    let shards = std::fs::read_to_string(scripts.join("shards.sbatch")).expect("read a file");
    for line in [
        "#SBATCH --cpus-per-task=2",
        "#SBATCH --time=00:10:00",
        "#SBATCH --partition=debug",
        "#SBATCH --constraint=cpu",
        "/logs/shard-%a.%A.out",
        "campaign run",
        "--shard \"$SLURM_ARRAY_TASK_ID\"",
    ] {
        assert!(
            shards.contains(line),
            "shards.sbatch has no `{line}`:\n{shards}"
        );
    }
    let merge = std::fs::read_to_string(scripts.join("merge.sbatch")).expect("read a file");
    assert!(merge.contains("campaign merge") && merge.contains("--job-name=gyrostar-arr-merge"));
    let submit = std::fs::read_to_string(scripts.join("submit.sh")).expect("read a file");
    assert!(submit.contains("--missing --array-ranges"));
    assert!(submit.contains("--dependency=\"afterany:$array_job\""));
    assert!(submit.contains("--array=\"$ranges%8\""));
    for script in ["shards.sbatch", "merge.sbatch", "submit.sh"] {
        let check = std::process::Command::new("bash")
            .arg("-n")
            .arg(scripts.join(script))
            .output()
            .expect("run bash");
        assert!(
            check.status.success(),
            "{script}: {}",
            String::from_utf8_lossy(&check.stderr)
        );
    }
    // What submit.sh submits: every shard, then the one without a result.
    let missing = |expect: &str| {
        let o = run_ok(&[
            "campaign",
            "plan",
            p,
            "--out",
            out.to_str().expect("a UTF-8 path"),
            "--missing",
            "--array-ranges",
        ]);
        assert_eq!(text(&o).trim(), expect);
    };
    missing("0-1");
    run_ok(&[
        "campaign",
        "run",
        p,
        "--shard",
        "1",
        "--out",
        out.to_str().expect("a UTF-8 path"),
    ]);
    missing("0");
}
