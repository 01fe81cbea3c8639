//! `gyrostar campaign plan|run|slurm|merge CAMPAIGN.json`: Monte-Carlo campaigns over a
//! grid of settings and seeds (docs/campaign.md); the work is in
//! [`crate::pipeline::campaign`].

use std::path::PathBuf;

use crate::cli::print_json;
use crate::error::{Error, Result};
use crate::pipeline::campaign::merge::{MergeOptions, merge};
use crate::pipeline::campaign::run::{missing_shards, run_all, run_shard};
use crate::pipeline::campaign::slurm::{SlurmOptions, write_scripts};
use crate::pipeline::campaign::{Campaign, array_ranges};
use crate::pipeline::thread_pool;

/// Arguments of `gyrostar campaign`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub command: CampaignCommand,
}

#[derive(Debug, clap::Subcommand)]
pub enum CampaignCommand {
    /// List the runs (shard, point, seed, parameters); every point's configs are checked.
    Plan(PlanArgs),
    /// Run one shard (`--shard I`), or every shard on this machine's cores (`--all`).
    Run(RunArgs),
    /// Write an sbatch job-array script, a merge job and submit.sh into DIR.
    Slurm(SlurmArgs),
    /// Merge the shards' results: TABLE.parquet, TABLE.csv, TABLE.summary.json, TABLE.svg.
    Merge(MergeArgs),
}

#[derive(Debug, clap::Args)]
pub struct PlanArgs {
    /// The campaign file.
    pub campaign: PathBuf,
    /// The campaign's output directory (default: the file's `output_dir`, else
    /// NAME.campaign beside the file).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Only the shards with no result yet in the output directory.
    #[arg(long)]
    pub missing: bool,
    /// Print the shards as Slurm `--array` ranges (`0-3,7`), nothing else.
    #[arg(long)]
    pub array_ranges: bool,
    /// Print the plan as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The campaign file.
    pub campaign: PathBuf,
    /// The campaign's output directory.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The shard to run (0-based; a Slurm array task's `$SLURM_ARRAY_TASK_ID`).
    #[arg(long, conflicts_with = "all", required_unless_present = "all")]
    pub shard: Option<usize>,
    /// Run every shard, several at once on this machine's cores; those with a result
    /// already are kept unless --force.
    #[arg(long)]
    pub all: bool,
    /// With --all, run again the shards that have a result.
    #[arg(long, requires = "all")]
    pub force: bool,
    /// Worker threads (default: all cores). The results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print the result (or --all's summary) as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, clap::Args)]
pub struct SlurmArgs {
    /// The campaign file.
    pub campaign: PathBuf,
    /// Where the scripts and the tasks' logs go.
    #[arg(short = 'o', long = "output")]
    pub dir: PathBuf,
    /// The campaign's output directory (on a file system the compute nodes share).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The gyrostar binary the tasks run (default: this one).
    #[arg(long)]
    pub gyrostar: Option<PathBuf>,
    /// CPUs per array task.
    #[arg(long, default_value_t = 1)]
    pub cpus_per_task: usize,
    /// Each task's time limit, in Slurm's syntax.
    #[arg(long, default_value = "01:00:00")]
    pub time: String,
    /// Memory per task, in Slurm's syntax (4G).
    #[arg(long)]
    pub mem: Option<String>,
    /// At most this many array tasks at once.
    #[arg(long)]
    pub max_running: Option<usize>,
    #[arg(long)]
    pub partition: Option<String>,
    #[arg(long)]
    pub account: Option<String>,
    #[arg(long)]
    pub qos: Option<String>,
    /// A further #SBATCH option for both jobs (`--sbatch=--constraint=cpu`); repeatable.
    #[arg(long = "sbatch", allow_hyphen_values = true)]
    pub extra: Vec<String>,
}

#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// The campaign file.
    pub campaign: PathBuf,
    /// The campaign's output directory.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The table: TABLE.parquet, TABLE.csv, TABLE.summary.json and TABLE.svg are written.
    #[arg(short = 'o', long = "output")]
    pub table: PathBuf,
    /// Merge the shards that have results, listing the others, instead of refusing.
    #[arg(long)]
    pub allow_missing: bool,
    /// The figure to plot (a table column, parent_difference_rms_arcsec).
    #[arg(long)]
    pub plot_figure: Option<String>,
    /// The parameter to plot it against (a varied parameter).
    #[arg(long)]
    pub plot_parameter: Option<String>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `gyrostar campaign`.
pub fn run(args: &Args) -> Result<()> {
    match &args.command {
        CampaignCommand::Plan(a) => plan(a),
        CampaignCommand::Run(a) => run_command(a),
        CampaignCommand::Slurm(a) => slurm(a),
        CampaignCommand::Merge(a) => merge_command(a),
    }
}

fn plan(args: &PlanArgs) -> Result<()> {
    let campaign = Campaign::open(&args.campaign)?;
    let out = campaign.output_dir(args.out.as_deref());
    let shards: Vec<usize> = if args.missing {
        missing_shards(&campaign, &out)?
    } else {
        campaign.runs.iter().map(|r| r.shard).collect()
    };
    if args.array_ranges {
        println!("{}", array_ranges(&shards));
    } else if args.json {
        let mut plan = campaign.plan_json();
        plan["shards"] = serde_json::json!(shards);
        print_json(&plan)?;
    } else if args.missing {
        println!(
            "{} of {} shards have no result in {}: {}",
            shards.len(),
            campaign.runs.len(),
            out.display(),
            array_ranges(&shards)
        );
    } else {
        print!("{}", campaign.plan_text());
    }
    Ok(())
}

fn run_command(args: &RunArgs) -> Result<()> {
    let campaign = Campaign::open(&args.campaign)?;
    let out = campaign.output_dir(args.out.as_deref());
    let pool = thread_pool(args.threads)?;
    if let Some(shard) = args.shard {
        let started = std::time::Instant::now();
        let result = pool.install(|| run_shard(&campaign, &out, shard))?;
        eprintln!(
            "shard {shard} done in {:.1} s",
            started.elapsed().as_secs_f64()
        );
        if args.json {
            return print_json(&result);
        }
        let figures: Vec<String> = result
            .figures
            .iter()
            .map(|(k, v)| match v {
                Some(v) => format!("{k} {v:.3}"),
                None => format!("{k} unavailable"),
            })
            .collect();
        println!(
            "shard {shard} (point {}, seed {}): {}",
            result.point,
            result.seed,
            figures.join(", ")
        );
        return Ok(());
    }
    let summary = pool.install(|| run_all(&campaign, &out, args.force, true))?;
    if args.json {
        print_json(&summary)?;
    } else {
        println!(
            "campaign {}: {} runs; ran {}, kept {} with results, {} failed, in {:.1} s ({})",
            campaign.file.name,
            summary.runs,
            summary.ran.len(),
            summary.kept.len(),
            summary.failed.len(),
            summary.elapsed_s,
            out.display()
        );
        for (shard, error) in &summary.failed {
            println!("shard {shard} failed: {error}");
        }
    }
    if summary.failed.is_empty() {
        Ok(())
    } else {
        Err(Error::Config {
            field: args.campaign.display().to_string(),
            reason: format!(
                "{} shards failed: {}",
                summary.failed.len(),
                array_ranges(&summary.failed.iter().map(|f| f.0).collect::<Vec<_>>())
            ),
        })
    }
}

fn slurm(args: &SlurmArgs) -> Result<()> {
    let campaign = Campaign::open(&args.campaign)?;
    let gyrostar = match &args.gyrostar {
        Some(path) => path.clone(),
        None => std::env::current_exe().map_err(|e| Error::io("gyrostar", e))?,
    };
    if args.cpus_per_task == 0 {
        return Err(Error::Config {
            field: "--cpus-per-task".into(),
            reason: "must be at least 1".into(),
        });
    }
    let options = SlurmOptions {
        dir: args.dir.clone(),
        out: campaign.output_dir(args.out.as_deref()),
        gyrostar,
        cpus_per_task: args.cpus_per_task,
        time: args.time.clone(),
        mem: args.mem.clone(),
        max_running: args.max_running,
        partition: args.partition.clone(),
        account: args.account.clone(),
        qos: args.qos.clone(),
        extra: args.extra.clone(),
    };
    let scripts = write_scripts(&campaign, &options)?;
    println!(
        "wrote {}, {} and {} for {} shards; submit with: bash {}\n(task logs in {}; the table will be {}.parquet)",
        scripts.submit.display(),
        scripts.shards.display(),
        scripts.merge.display(),
        scripts.runs,
        scripts.submit.display(),
        scripts.logs.display(),
        scripts.table.display()
    );
    Ok(())
}

fn merge_command(args: &MergeArgs) -> Result<()> {
    let campaign = Campaign::open(&args.campaign)?;
    let options = MergeOptions {
        out: campaign.output_dir(args.out.as_deref()),
        table: args.table.clone(),
        allow_missing: args.allow_missing,
        plot_figure: args.plot_figure.clone(),
        plot_parameter: args.plot_parameter.clone(),
    };
    let summary = merge(&campaign, &options)?;
    if args.json {
        return print_json(&summary);
    }
    println!(
        "campaign {}: {} of {} runs merged ({} missing) into {}",
        summary.campaign,
        summary.merged,
        summary.runs,
        summary.missing.len(),
        summary.outputs.join(", ")
    );
    let figure = summary
        .plot
        .get("figure")
        .and_then(|f| f.as_str())
        .unwrap_or("parent_difference_rms_arcsec")
        .to_string();
    for point in &summary.points {
        let params: Vec<String> = point
            .parameters
            .iter()
            .map(|(k, v)| format!("{k} = {v}"))
            .collect();
        let stats = &point.figures[&figure];
        println!(
            "point {}: {}  {figure} {} ({} of {} runs have it)",
            point.point,
            params.join(", "),
            match (stats.mean, stats.std) {
                (Some(m), Some(s)) => format!("{m:.3} ± {s:.3}"),
                (Some(m), None) => format!("{m:.3}"),
                _ => "unavailable".into(),
            },
            stats.n,
            point.runs
        );
    }
    Ok(())
}
