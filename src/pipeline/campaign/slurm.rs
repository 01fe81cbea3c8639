//! The campaign as Slurm jobs: `shards.sbatch` (a job array, one task per shard: the
//! task runs `gyrostar campaign run --shard $SLURM_ARRAY_TASK_ID`), `merge.sbatch` (the
//! merge) and `submit.sh`, which asks gyrostar which shards have no result yet, submits
//! only those as the array (`--array` ranges), and submits the merge with
//! `--dependency=afterany` on it. Run `submit.sh` again after a failure and only the
//! failed shards go back in the queue. Slurm does the scheduling; nothing here waits,
//! polls or retries.

use std::path::{Path, PathBuf};

use super::Campaign;
use crate::error::{Error, Result};
use crate::io::writer::write_file;

/// What `slurm` is asked.
#[derive(Clone, Debug)]
pub struct SlurmOptions {
    /// Where the scripts and the task logs go.
    pub dir: PathBuf,
    /// The campaign's output directory.
    pub out: PathBuf,
    /// The gyrostar binary the tasks run (it must be reachable from the compute nodes).
    pub gyrostar: PathBuf,
    /// CPUs per array task (`--cpus-per-task`; the run's `--threads`).
    pub cpus_per_task: usize,
    /// Each task's time limit (`--time`), Slurm's syntax.
    pub time: String,
    /// Memory per task (`--mem`), Slurm's syntax.
    pub mem: Option<String>,
    /// At most this many tasks at once (`--array=…%N`).
    pub max_running: Option<usize>,
    /// Partition, account and QOS, where the cluster needs them.
    pub partition: Option<String>,
    pub account: Option<String>,
    pub qos: Option<String>,
    /// Further `#SBATCH` options, each as `--name=value`.
    pub extra: Vec<String>,
}

/// The scripts written.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SlurmScripts {
    pub submit: PathBuf,
    pub shards: PathBuf,
    pub merge: PathBuf,
    pub logs: PathBuf,
    pub table: PathBuf,
    pub runs: usize,
}

/// Slurm's default `MaxArraySize` (task ids 0–1000).
const DEFAULT_MAX_ARRAY_SIZE: usize = 1001;

/// Quotes `s` for a POSIX shell.
fn quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+=:,@%".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

fn absolute(path: &Path) -> Result<PathBuf> {
    std::path::absolute(path).map_err(|e| Error::io(path, e))
}

/// Writes the three scripts into `options.dir`.
pub fn write_scripts(campaign: &Campaign, options: &SlurmOptions) -> Result<SlurmScripts> {
    if campaign.runs.len() > DEFAULT_MAX_ARRAY_SIZE {
        eprintln!(
            "warning: {} shards: array task ids above {} exceed Slurm's default MaxArraySize (check `scontrol show config | grep MaxArraySize`)",
            campaign.runs.len(),
            DEFAULT_MAX_ARRAY_SIZE - 1
        );
    }
    for option in &options.extra {
        if !option.starts_with("--") || option.contains('\n') {
            return Err(Error::Config {
                field: "--sbatch".into(),
                reason: format!("`{option}` is not one `--name=value` sbatch option"),
            });
        }
    }
    std::fs::create_dir_all(&options.dir).map_err(|e| Error::io(&options.dir, e))?;
    let dir = absolute(&options.dir)?;
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).map_err(|e| Error::io(&logs, e))?;
    let campaign_path = absolute(&campaign.path)?;
    let out = absolute(&options.out)?;
    let gyrostar = absolute(&options.gyrostar)?;
    let table = out.join("table");
    let name = format!("gyrostar-{}", campaign.file.name);

    let mut common = Vec::new();
    for (flag, value) in [
        ("partition", &options.partition),
        ("account", &options.account),
        ("qos", &options.qos),
    ] {
        if let Some(v) = value {
            common.push(format!("#SBATCH --{flag}={}", quote(v)));
        }
    }
    common.extend(options.extra.iter().map(|o| format!("#SBATCH {o}")));
    let common: String = common.iter().map(|line| format!("{line}\n")).collect();
    let header = format!(
        "#!/bin/bash\n# Written by `gyrostar campaign slurm` for {} (sha256 {}).\n",
        campaign_path.display(),
        campaign.sha256
    );
    let (g, c, o) = (
        quote(&gyrostar.display().to_string()),
        quote(&campaign_path.display().to_string()),
        quote(&out.display().to_string()),
    );

    let shards = dir.join("shards.sbatch");
    let mem = options
        .mem
        .as_ref()
        .map(|m| format!("#SBATCH --mem={}\n", quote(m)))
        .unwrap_or_default();
    let shards_text = format!(
        "{header}#SBATCH --job-name={job}\n{common}#SBATCH --cpus-per-task={cpus}\n#SBATCH --time={time}\n{mem}#SBATCH --output={logs}/shard-%a.%A.out\n#SBATCH --error={logs}/shard-%a.%A.err\n# The array (which shards) is given by submit.sh.\nset -euo pipefail\nexec {g} campaign run {c} --out {o} --shard \"$SLURM_ARRAY_TASK_ID\" --threads \"${{SLURM_CPUS_PER_TASK:-1}}\"\n",
        job = quote(&name),
        cpus = options.cpus_per_task,
        time = quote(&options.time),
        logs = quote(&logs.display().to_string()),
    );
    let merge = dir.join("merge.sbatch");
    let merge_text = format!(
        "{header}#SBATCH --job-name={job}\n{common}#SBATCH --cpus-per-task=1\n#SBATCH --time=00:30:00\n#SBATCH --output={logs}/merge.%j.out\n#SBATCH --error={logs}/merge.%j.err\nset -euo pipefail\nexec {g} campaign merge {c} --out {o} -o {t}\n",
        job = quote(&format!("{name}-merge")),
        logs = quote(&logs.display().to_string()),
        t = quote(&table.display().to_string()),
    );
    let submit = dir.join("submit.sh");
    let throttle = options
        .max_running
        .map(|n| format!("%{n}"))
        .unwrap_or_default();
    let submit_text = format!(
        r#"#!/bin/bash
# Written by `gyrostar campaign slurm` for {campaign} (sha256 {sha}).
# Submits the shards that have no result yet as one job array, then the merge after
# them. Run it again after a failure: only the shards without a result go back.
set -euo pipefail
here=$(cd "$(dirname "${{BASH_SOURCE[0]}}")" && pwd)
ranges=$({g} campaign plan {c} --out {o} --missing --array-ranges)
dependency=()
if [[ -n "$ranges" ]]; then
    array_job=$(sbatch --parsable --array="$ranges{throttle}" "$here/shards.sbatch")
    array_job=${{array_job%%;*}}
    echo "submitted shards $ranges as job $array_job"
    dependency=(--dependency="afterany:$array_job")
else
    echo "every shard has its result"
fi
merge_job=$(sbatch --parsable "${{dependency[@]}}" "$here/merge.sbatch")
merge_job=${{merge_job%%;*}}
echo "submitted the merge as job $merge_job"
"#,
        campaign = campaign_path.display(),
        sha = campaign.sha256,
    );
    write_file(&shards, shards_text.as_bytes(), &[&campaign.path])?;
    write_file(&merge, merge_text.as_bytes(), &[&campaign.path])?;
    write_file(&submit, submit_text.as_bytes(), &[&campaign.path])?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        for path in [&shards, &merge, &submit] {
            std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755))
                .map_err(|e| Error::io(path, e))?;
        }
    }
    Ok(SlurmScripts {
        submit,
        shards,
        merge,
        logs,
        table,
        runs: campaign.runs.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoting() {
        assert_eq!(quote("/a/b-c.json"), "/a/b-c.json");
        assert_eq!(quote("a b"), "'a b'");
        assert_eq!(quote("it's"), r"'it'\''s'");
        assert_eq!(quote(""), "''");
    }
}
