//! Monte-Carlo campaigns: many simulated flights over a grid of settings and seeds, each
//! simulated, reconstructed (optionally calibrated first) and evaluated, their figures
//! merged into one table. The campaign file (docs/campaign.md) names everything a run
//! does, so a shard's result depends only on that file and the shard's index: the same
//! shard run on a laptop (`campaign run --all`) or as a Slurm array task
//! (`campaign slurm`) gives the same result, byte for byte.
//!
//! - [`Campaign`]: the file, read and checked, and its plan (the runs, in shard order);
//! - [`run`](mod@run): one shard, or all of them on this machine's cores;
//! - [`merge`](mod@merge): the results as a Parquet and CSV table, a JSON summary per
//!   point and an SVG plot;
//! - [`slurm`](mod@slurm): the `sbatch` scripts that run the shards as a job array.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value;
use sha2::{Digest, Sha256};

use crate::error::{Error, Result};
use crate::io::config_file::ConfigText;
use crate::pipeline::config::{CameraChoice, FitExtra, GyroChoice, ReconstructConfig};
use crate::pipeline::simulate::merge_json;
use crate::sim::config::SimConfig;

pub mod merge;
pub mod run;
pub mod slurm;

/// The campaign file as written (docs/campaign.md).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignFile {
    /// A short name (the Slurm job name, the table's title).
    pub name: String,
    /// What the campaign asks.
    #[serde(default)]
    pub description: String,
    /// The settings every run starts from.
    #[serde(default)]
    pub base: Base,
    /// The settings varied, each over a list or a range.
    #[serde(default)]
    pub vary: Vec<Vary>,
    /// How the varied settings combine: every combination (`product`) or the i-th value
    /// of each together (`zip`, all lists the same length).
    #[serde(default)]
    pub grid: Grid,
    /// The seeds each point runs with (the same seeds at every point).
    pub seeds: Seeds,
    /// What each run does.
    #[serde(default)]
    pub chain: Chain,
    /// Keep each run's flight and reconstruction logs (default: only the report).
    #[serde(default)]
    pub keep_logs: bool,
    /// Where the runs go, relative to the campaign file (default `NAME.campaign`
    /// beside it); `--out` overrides it.
    #[serde(default)]
    pub output_dir: Option<PathBuf>,
    /// The figure and parameter `merge` plots (default: the first figure the runs have
    /// against the first varied parameter).
    #[serde(default)]
    pub plot: Option<PlotSpec>,
}

/// The settings every run starts from.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Base {
    /// The simulator's preset.
    pub preset: String,
    /// Flight length, s.
    pub duration_s: f64,
    /// Fields of the simulator's config over the preset (as `simulate --config`).
    pub simulate: Value,
    /// Fields of the reconstruction config over its defaults (as `reconstruct --config`).
    pub reconstruct: Value,
}

impl Default for Base {
    fn default() -> Self {
        Base {
            preset: "full-noise".into(),
            duration_s: 3600.0,
            simulate: Value::Object(Default::default()),
            reconstruct: Value::Object(Default::default()),
        }
    }
}

/// One varied setting: `parameter` over `values`, or over `range`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Vary {
    /// `preset`, `duration_s`, `simulate.PATH`, `reconstruct.PATH` or `evaluate.FIELD`
    /// (PATH: the config's fields joined by dots, `gyro_box_a.gain_sigma`).
    pub parameter: String,
    #[serde(default)]
    pub values: Option<Vec<Value>>,
    #[serde(default)]
    pub range: Option<Range>,
}

/// `steps` values from `from` to `to` (both included), evenly or evenly in log.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Range {
    pub from: f64,
    pub to: f64,
    pub steps: usize,
    #[serde(default)]
    pub scale: RangeScale,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum RangeScale {
    #[default]
    Linear,
    Log,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Grid {
    #[default]
    Product,
    Zip,
}

/// The seeds: a list, or `count` seeds from `first`.
#[derive(Clone, Debug, Deserialize)]
#[serde(untagged)]
pub enum Seeds {
    List(Vec<u64>),
    Count {
        count: usize,
        #[serde(default = "one")]
        first: u64,
    },
}

fn one() -> u64 {
    1
}

/// What each run does: simulate, then reconstruct (calibrating first if asked), then
/// evaluate against the simulation's truth.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Chain {
    /// `reconstruct --calibrate`.
    pub calibrate: bool,
    /// `--fit`: gains, lag, noise, camera-alignment.
    pub fit: Vec<String>,
    /// `--gyro-box`: A, B or both.
    pub gyro_box: String,
    /// `--camera`: 0, 1 or both.
    pub camera: String,
    /// `evaluate`'s settings.
    pub evaluate: EvaluateSettings,
}

impl Default for Chain {
    fn default() -> Self {
        Chain {
            calibrate: false,
            fit: Vec::new(),
            gyro_box: "A".into(),
            camera: "0".into(),
            evaluate: EvaluateSettings::default(),
        }
    }
}

/// `evaluate`'s flags, with its defaults.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvaluateSettings {
    pub throw_s: f64,
    pub throw_tolerance_s: f64,
    pub warm_up_s: f64,
    pub bin_width_s: f64,
    pub min_per_bin: usize,
    pub hits_per_pixel: f64,
    pub consecutive_hits: f64,
}

impl Default for EvaluateSettings {
    fn default() -> Self {
        EvaluateSettings {
            throw_s: 40.0,
            throw_tolerance_s: 5.0,
            warm_up_s: 120.0,
            bin_width_s: 2.5,
            min_per_bin: 3,
            hits_per_pixel: 1600.0,
            consecutive_hits: 53.0,
        }
    }
}

/// The figure `merge` plots against a parameter.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlotSpec {
    pub figure: String,
    pub parameter: String,
    /// A horizontal line across the plot: a requirement to compare the figure with.
    #[serde(default)]
    pub reference: Option<PlotReference>,
}

/// A horizontal line on the plot, at `value` in the figure's unit.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlotReference {
    pub value: f64,
    #[serde(default)]
    pub label: String,
}

/// One run of the plan.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSpec {
    /// Its index, 0-based: the Slurm array task id.
    pub shard: usize,
    /// The grid point, 0-based.
    pub point: usize,
    pub seed: u64,
    /// The point's value of each varied parameter, in the file's order.
    pub parameters: Vec<(String, Value)>,
}

/// Everything one run needs, resolved from the file and the point.
#[derive(Clone, Debug)]
pub struct ResolvedRun {
    pub sim: SimConfig,
    pub reconstruct: ReconstructConfig,
    pub calibrate: bool,
    pub gyro_box: GyroChoice,
    pub camera: CameraChoice,
    pub evaluate: EvaluateSettings,
}

/// A campaign file, read and checked: every run of its plan resolves.
#[derive(Clone, Debug)]
pub struct Campaign {
    /// The file.
    pub path: PathBuf,
    pub file: CampaignFile,
    /// SHA-256 of the file's bytes, hex.
    pub sha256: String,
    /// The runs, in shard order (point-major, then seed).
    pub runs: Vec<RunSpec>,
    /// The varied parameters' values at each point.
    pub points: Vec<Vec<(String, Value)>>,
}

impl Campaign {
    /// Reads and checks `path`: its syntax, fields, parameters and every run's configs;
    /// an error names the file and the field or parameter.
    pub fn open(path: &Path) -> Result<Campaign> {
        let text = ConfigText::read(path)?;
        // The hash of exactly the text decoded.
        let sha256 = hex(&Sha256::digest(text.text.as_bytes()));
        let file: CampaignFile = text.decode()?;
        let name_ok = !file.name.is_empty()
            && !file.name.starts_with('.')
            && file
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c));
        if !name_ok {
            return Err(Error::Config {
                field: format!("{}: name", path.display()),
                reason: format!(
                    "`{}`: a name is letters, digits, `.`, `_` and `-` (it names the output directory and the Slurm jobs)",
                    file.name
                ),
            });
        }
        let points = grid_points(path, &file)?;
        let seeds = seed_list(path, &file.seeds)?;
        let mut runs = Vec::with_capacity(points.len() * seeds.len());
        for (point, parameters) in points.iter().enumerate() {
            for &seed in &seeds {
                runs.push(RunSpec {
                    shard: runs.len(),
                    point,
                    seed,
                    parameters: parameters.clone(),
                });
            }
        }
        let campaign = Campaign {
            path: path.to_path_buf(),
            file,
            sha256,
            runs,
            points,
        };
        // Every point resolves now, not in an array task an hour into the queue.
        for (point, _) in campaign.points.iter().enumerate() {
            let first = point * seeds.len();
            campaign.resolve(&campaign.runs[first])?;
        }
        Ok(campaign)
    }

    /// The directory the runs go in: `out`, else the file's `output_dir` (relative to
    /// the file), else `NAME.campaign` beside the file.
    pub fn output_dir(&self, out: Option<&Path>) -> PathBuf {
        if let Some(out) = out {
            return out.to_path_buf();
        }
        let here = self.path.parent().unwrap_or(Path::new("."));
        match &self.file.output_dir {
            Some(dir) => here.join(dir),
            None => here.join(format!("{}.campaign", self.file.name)),
        }
    }

    /// The run's configs: the preset, the file's base over it, the point's parameters
    /// over both; the seed and duration set.
    pub fn resolve(&self, run: &RunSpec) -> Result<ResolvedRun> {
        let base = &self.file.base;
        let mut preset = base.preset.clone();
        let mut duration_s = base.duration_s;
        let mut sim_overlay = base.simulate.clone();
        let mut recon_overlay = base.reconstruct.clone();
        let mut eval_value = to_value(&self.file.chain.evaluate)?;
        for (name, value) in &run.parameters {
            let bad = |reason: String| self.error(&format!("vary: parameter `{name}`"), reason);
            match name.split_once('.') {
                None if name == "preset" => {
                    preset = value
                        .as_str()
                        .ok_or_else(|| bad(format!("a preset is a name, not {value}")))?
                        .to_string();
                }
                None if name == "duration_s" => {
                    duration_s = value
                        .as_f64()
                        .ok_or_else(|| bad(format!("a duration is seconds, not {value}")))?;
                }
                Some(("simulate", path)) => set_path(&mut sim_overlay, path, value.clone()),
                Some(("reconstruct", path)) => set_path(&mut recon_overlay, path, value.clone()),
                Some(("evaluate", path)) => set_path(&mut eval_value, path, value.clone()),
                _ => {
                    return Err(bad(
                        "not a setting: give preset, duration_s, simulate.PATH, reconstruct.PATH or evaluate.FIELD".into(),
                    ));
                }
            }
        }
        let at = |what: &str| {
            let params: Vec<String> = run
                .parameters
                .iter()
                .map(|(n, v)| format!("{n} = {v}"))
                .collect();
            if params.is_empty() {
                what.to_string()
            } else {
                format!("{what} at point {} ({})", run.point, params.join(", "))
            }
        };
        let mut sim = SimConfig::preset(&preset)
            .map_err(|e| self.error(&at("base.preset"), e.to_string()))?;
        let mut merged = to_value(&sim)?;
        merge_json(&mut merged, sim_overlay);
        sim = decode(merged).map_err(|reason| self.error(&at("simulate"), reason))?;
        sim.duration_s = duration_s;
        sim.seed = run.seed;
        sim.validate()
            .map_err(|e| self.error(&at("simulate"), e.to_string()))?;

        let mut merged = to_value(&ReconstructConfig::default())?;
        merge_json(&mut merged, recon_overlay);
        let reconstruct: ReconstructConfig =
            decode(merged).map_err(|reason| self.error(&at("reconstruct"), reason))?;
        reconstruct
            .filter
            .validate()
            .map_err(|e| self.error(&at("reconstruct"), e.to_string()))?;
        let chain = &self.file.chain;
        let fit: Vec<FitExtra> = chain
            .fit
            .iter()
            .map(|f| f.parse().map_err(|e: String| self.error("chain.fit", e)))
            .collect::<Result<_>>()?;
        if !fit.is_empty() && !chain.calibrate {
            return Err(self.error("chain.fit", "a fit needs `calibrate`: true".into()));
        }
        let evaluate: EvaluateSettings =
            decode(eval_value).map_err(|reason| self.error(&at("evaluate"), reason))?;
        Ok(ResolvedRun {
            sim,
            reconstruct: reconstruct.with_fit(&fit),
            calibrate: chain.calibrate,
            gyro_box: chain
                .gyro_box
                .parse()
                .map_err(|e: String| self.error("chain.gyro_box", e))?,
            camera: chain
                .camera
                .parse()
                .map_err(|e: String| self.error("chain.camera", e))?,
            evaluate,
        })
    }

    /// The shard's run; an index past the plan is an error naming the plan's size.
    pub fn run_spec(&self, shard: usize) -> Result<&RunSpec> {
        self.runs.get(shard).ok_or_else(|| {
            self.error(
                "--shard",
                format!(
                    "shard {shard} is not in the plan: it has {} runs (0–{})",
                    self.runs.len(),
                    self.runs.len().saturating_sub(1)
                ),
            )
        })
    }

    /// The varied parameters' names, in the file's order.
    pub fn parameter_names(&self) -> Vec<String> {
        self.file.vary.iter().map(|v| v.parameter.clone()).collect()
    }

    /// The plan as text: one line per run.
    pub fn plan_text(&self) -> String {
        let mut text = String::new();
        let _ = writeln!(
            text,
            "campaign {}: {} points × {} seeds = {} runs ({} s flights, {}), sha256 {}",
            self.file.name,
            self.points.len(),
            self.runs.len() / self.points.len().max(1),
            self.runs.len(),
            self.file.base.duration_s,
            if self.file.chain.calibrate {
                "simulate → reconstruct --calibrate → evaluate"
            } else {
                "simulate → reconstruct → evaluate"
            },
            &self.sha256[..12]
        );
        for run in &self.runs {
            let params: Vec<String> = run
                .parameters
                .iter()
                .map(|(n, v)| format!("{n}={v}"))
                .collect();
            let _ = writeln!(
                text,
                "shard {:>4}  point {:>3}  seed {:>6}  {}",
                run.shard,
                run.point,
                run.seed,
                params.join("  ")
            );
        }
        text
    }

    /// The plan as JSON.
    pub fn plan_json(&self) -> Value {
        serde_json::json!({
            "campaign": self.file.name,
            "file": self.path.display().to_string(),
            "sha256": self.sha256,
            "points": self.points.len(),
            "runs": self.runs.iter().map(|r| serde_json::json!({
                "shard": r.shard,
                "point": r.point,
                "seed": r.seed,
                "parameters": r.parameters.iter().cloned().collect::<serde_json::Map<_, _>>(),
            })).collect::<Vec<_>>(),
        })
    }

    fn error(&self, field: &str, reason: String) -> Error {
        Error::Config {
            field: format!("{}: {field}", self.path.display()),
            reason,
        }
    }
}

/// The grid's points: each a value of every varied parameter.
fn grid_points(path: &Path, file: &CampaignFile) -> Result<Vec<Vec<(String, Value)>>> {
    let error = |field: String, reason: String| Error::Config {
        field: format!("{}: {field}", path.display()),
        reason,
    };
    let mut axes: Vec<(String, Vec<Value>)> = Vec::new();
    for (i, vary) in file.vary.iter().enumerate() {
        let field = format!("vary[{i}] ({})", vary.parameter);
        let values = match (&vary.values, &vary.range) {
            (Some(values), None) => values.clone(),
            (None, Some(range)) => range_values(range).map_err(|r| error(field.clone(), r))?,
            _ => {
                return Err(error(
                    field,
                    "give either `values` (a list) or `range` ({from, to, steps})".into(),
                ));
            }
        };
        if values.is_empty() {
            return Err(error(field, "no values".into()));
        }
        if axes.iter().any(|(name, _)| *name == vary.parameter) {
            return Err(error(field, "varied twice".into()));
        }
        axes.push((vary.parameter.clone(), values));
    }
    if axes.is_empty() {
        return Ok(vec![Vec::new()]);
    }
    match file.grid {
        Grid::Zip => {
            let n = axes[0].1.len();
            if let Some((name, values)) = axes.iter().find(|(_, v)| v.len() != n) {
                return Err(error(
                    "grid".into(),
                    format!(
                        "`zip` needs lists of one length: {} has {n} values, {name} {}",
                        axes[0].0,
                        values.len()
                    ),
                ));
            }
            Ok((0..n)
                .map(|k| {
                    axes.iter()
                        .map(|(name, v)| (name.clone(), v[k].clone()))
                        .collect()
                })
                .collect())
        }
        Grid::Product => {
            let mut points: Vec<Vec<(String, Value)>> = vec![Vec::new()];
            for (name, values) in &axes {
                points = points
                    .into_iter()
                    .flat_map(|p| {
                        values.iter().map(move |v| {
                            let mut q = p.clone();
                            q.push((name.clone(), v.clone()));
                            q
                        })
                    })
                    .collect();
            }
            Ok(points)
        }
    }
}

/// A range's values, both ends included.
fn range_values(range: &Range) -> std::result::Result<Vec<Value>, String> {
    if range.steps == 0 || !range.from.is_finite() || !range.to.is_finite() {
        return Err("a range needs finite `from` and `to` and `steps` ≥ 1".into());
    }
    if range.scale == RangeScale::Log && (range.from <= 0.0 || range.to <= 0.0) {
        return Err("a log range needs `from` and `to` above 0".into());
    }
    let n = range.steps;
    Ok((0..n)
        .map(|k| {
            let f = if n == 1 {
                0.0
            } else {
                k as f64 / (n - 1) as f64
            };
            let v = match range.scale {
                RangeScale::Linear => range.from + f * (range.to - range.from),
                RangeScale::Log => (range.from.ln() + f * (range.to.ln() - range.from.ln())).exp(),
            };
            // The ends exactly as written.
            let v = if k == 0 {
                range.from
            } else if k == n - 1 {
                range.to
            } else {
                v
            };
            serde_json::json!(v)
        })
        .collect())
}

fn seed_list(path: &Path, seeds: &Seeds) -> Result<Vec<u64>> {
    let list: Vec<u64> = match seeds {
        Seeds::List(list) => list.clone(),
        Seeds::Count { count, first } => (0..*count as u64).map(|k| first + k).collect(),
    };
    let mut sorted = list.clone();
    sorted.sort_unstable();
    sorted.dedup();
    if list.is_empty() || sorted.len() != list.len() {
        return Err(Error::Config {
            field: format!("{}: seeds", path.display()),
            reason: "give one or more distinct seeds (a list, or {count, first})".into(),
        });
    }
    Ok(list)
}

/// Sets `path` (fields joined by dots) in `value`, making objects on the way.
fn set_path(value: &mut Value, path: &str, new: Value) {
    let mut slot = value;
    for key in path.split('.') {
        if !slot.is_object() {
            *slot = Value::Object(Default::default());
        }
        slot = slot
            .as_object_mut()
            .expect("made an object above")
            .entry(key.to_string())
            .or_insert(Value::Null);
    }
    *slot = new;
}

fn to_value<T: Serialize>(value: &T) -> Result<Value> {
    serde_json::to_value(value).map_err(|e| Error::Config {
        field: "(campaign)".into(),
        reason: e.to_string(),
    })
}

/// `value` decoded into `T`; the error names the field.
fn decode<T: serde::de::DeserializeOwned>(value: Value) -> std::result::Result<T, String> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let field = e.path().to_string();
        format!("{field}: {}", e.into_inner())
    })
}

pub(crate) fn hex(bytes: &[u8]) -> String {
    bytes.iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// Indices as Slurm's `--array` ranges: `0-2,5,7-8`.
pub fn array_ranges(indices: &[usize]) -> String {
    let mut sorted = indices.to_vec();
    sorted.sort_unstable();
    sorted.dedup();
    let mut parts = Vec::new();
    let mut k = 0;
    while k < sorted.len() {
        let start = sorted[k];
        let mut end = start;
        while k + 1 < sorted.len() && sorted[k + 1] == end + 1 {
            k += 1;
            end = sorted[k];
        }
        parts.push(if start == end {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
        k += 1;
    }
    parts.join(",")
}

/// The point's parameters as a map, for JSON.
pub(crate) fn parameter_map(parameters: &[(String, Value)]) -> BTreeMap<String, Value> {
    parameters.iter().cloned().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_ranges_join_runs() {
        assert_eq!(array_ranges(&[0, 1, 2, 5, 7, 8]), "0-2,5,7-8");
        assert_eq!(array_ranges(&[3]), "3");
        assert_eq!(array_ranges(&[]), "");
        assert_eq!(array_ranges(&[4, 2, 3, 3]), "2-4");
    }

    #[test]
    fn ranges_include_both_ends() {
        let lin = range_values(&Range {
            from: 0.0,
            to: 1.0,
            steps: 5,
            scale: RangeScale::Linear,
        })
        .expect("a valid range");
        assert_eq!(
            lin,
            vec![0.0, 0.25, 0.5, 0.75, 1.0]
                .into_iter()
                .map(|v| serde_json::json!(v))
                .collect::<Vec<_>>()
        );
        let log = range_values(&Range {
            from: 1e-5,
            to: 1e-3,
            steps: 3,
            scale: RangeScale::Log,
        })
        .expect("a valid range");
        assert_eq!(log[0], serde_json::json!(1e-5));
        assert!((log[1].as_f64().expect("a number") - 1e-4).abs() < 1e-18);
        assert_eq!(log[2], serde_json::json!(1e-3));
        assert!(
            range_values(&Range {
                from: 0.0,
                to: 1.0,
                steps: 3,
                scale: RangeScale::Log
            })
            .is_err()
        );
    }

    #[test]
    fn set_path_makes_objects() {
        let mut v = serde_json::json!({"a": {"b": 1}});
        set_path(&mut v, "a.c.d", serde_json::json!(2));
        assert_eq!(v, serde_json::json!({"a": {"b": 1, "c": {"d": 2}}}));
    }
}
