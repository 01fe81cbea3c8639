//! A campaign's results as one table, a row per run in shard order: `TABLE.parquet` and
//! `TABLE.csv` (the same columns), `TABLE.summary.json` (each figure's mean and spread
//! per point) and `TABLE.svg` (a figure against a parameter). Every output carries the
//! gyrostar version and the campaign file's SHA-256; each is written whole or not at all.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde_json::Value;

use super::Campaign;
use super::run::{COUNTS, ShardResult, figure_names, read_result, shard_dir};
use crate::error::{Error, Result};
use crate::eval::plots::{self, CampaignSeries, ReferenceLine};
use crate::io::columns_parquet::{ColumnData, ColumnKind, ColumnsParquet};
use crate::io::writer::write_file;

/// What `merge` is asked.
#[derive(Clone, Debug)]
pub struct MergeOptions {
    /// The campaign's output directory (where the shards are).
    pub out: PathBuf,
    /// The table's path without extension (a `.parquet` or `.csv` given is dropped).
    pub table: PathBuf,
    /// Merge the shards there are, listing the rest, instead of refusing.
    pub allow_missing: bool,
    /// The plot's figure and parameter, over the campaign file's `plot`.
    pub plot_figure: Option<String>,
    pub plot_parameter: Option<String>,
}

/// A figure's statistics over a point's runs (those that have it).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FigureStats {
    pub n: usize,
    pub mean: Option<f64>,
    /// Sample standard deviation (n − 1); `None` below two runs.
    pub std: Option<f64>,
    /// Standard error of the mean, std/√n.
    pub sem: Option<f64>,
    pub min: Option<f64>,
    pub max: Option<f64>,
}

impl FigureStats {
    fn of(values: &[f64]) -> FigureStats {
        let n = values.len();
        if n == 0 {
            return FigureStats {
                n,
                mean: None,
                std: None,
                sem: None,
                min: None,
                max: None,
            };
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let std = (n > 1).then(|| {
            (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        });
        FigureStats {
            n,
            mean: Some(mean),
            std,
            sem: std.map(|s| s / (n as f64).sqrt()),
            min: values.iter().copied().reduce(f64::min),
            max: values.iter().copied().reduce(f64::max),
        }
    }
}

/// One grid point of the summary.
#[derive(Clone, Debug, Serialize)]
pub struct PointSummary {
    pub point: usize,
    pub parameters: BTreeMap<String, Value>,
    pub runs: usize,
    pub figures: BTreeMap<String, FigureStats>,
}

/// `TABLE.summary.json`.
#[derive(Clone, Debug, Serialize)]
pub struct MergeSummary {
    pub campaign: String,
    pub description: String,
    pub campaign_file: String,
    pub campaign_sha256: String,
    pub gyrostar_version: String,
    pub runs: usize,
    pub merged: usize,
    /// Shards without a result, with their error where they left one.
    pub missing: Vec<(usize, Option<String>)>,
    pub parameters: Vec<String>,
    pub points: Vec<PointSummary>,
    pub outputs: Vec<String>,
    /// The plot's figure and parameter, or why there is none.
    pub plot: Value,
}

/// Merges the campaign's results into the table, the summary and the plot.
pub fn merge(campaign: &Campaign, options: &MergeOptions) -> Result<MergeSummary> {
    let mut results = Vec::new();
    let mut missing = Vec::new();
    for run in &campaign.runs {
        match read_result(campaign, &options.out, run.shard)? {
            Some(r) => results.push(r),
            None => {
                let error =
                    std::fs::read_to_string(shard_dir(&options.out, run.shard).join("error.txt"))
                        .ok()
                        .map(|t| t.trim().to_string());
                missing.push((run.shard, error));
            }
        }
    }
    if !missing.is_empty() && !options.allow_missing {
        let list: Vec<String> = missing
            .iter()
            .take(20)
            .map(|(s, e)| match e {
                Some(e) => format!("shard {s} (failed: {e})"),
                None => format!("shard {s} (no result)"),
            })
            .collect();
        return Err(Error::Config {
            field: options.out.display().to_string(),
            reason: format!(
                "{} of {} shards have no result: {}{}; run them again (`campaign run --shard I`, or the Slurm submit.sh, which submits only these), or merge with --allow-missing",
                missing.len(),
                campaign.runs.len(),
                list.join("; "),
                if missing.len() > 20 { "; …" } else { "" }
            ),
        });
    }
    if results.is_empty() {
        return Err(Error::Config {
            field: options.out.display().to_string(),
            reason: "no shard has a result yet".into(),
        });
    }
    let stem = table_stem(&options.table);
    let with = |ext: &str| PathBuf::from(format!("{}.{ext}", stem.display()));
    let (parquet, csv) = (with("parquet"), with("csv"));
    let (summary_path, svg) = (with("summary.json"), with("svg"));
    let inputs = [campaign.path.as_path()];

    let table = Table::of(campaign, &results);
    table.write_parquet(campaign, &parquet, &inputs)?;
    write_file(&csv, table.csv()?.as_bytes(), &inputs)?;
    let mut outputs = vec![parquet.display().to_string(), csv.display().to_string()];

    let points = point_summaries(campaign, &results);
    let plot = match plot_choice(campaign, &results, options) {
        Ok((figure, parameter)) => {
            let text = plot_svg(campaign, &results, &figure, &parameter);
            write_file(&svg, text.as_bytes(), &inputs)?;
            outputs.push(svg.display().to_string());
            serde_json::json!({"figure": figure, "parameter": parameter, "path": svg.display().to_string()})
        }
        Err(why) => serde_json::json!({"none": why}),
    };
    outputs.push(summary_path.display().to_string());
    let summary = MergeSummary {
        campaign: campaign.file.name.clone(),
        description: campaign.file.description.clone(),
        campaign_file: campaign.path.display().to_string(),
        campaign_sha256: campaign.sha256.clone(),
        gyrostar_version: env!("CARGO_PKG_VERSION").to_string(),
        runs: campaign.runs.len(),
        merged: results.len(),
        missing,
        parameters: campaign.parameter_names(),
        points,
        outputs,
        plot,
    };
    let text = serde_json::to_string_pretty(&summary).map_err(|e| Error::Config {
        field: "summary".into(),
        reason: e.to_string(),
    })? + "\n";
    write_file(&summary_path, text.as_bytes(), &inputs)?;
    Ok(summary)
}

/// `TABLE` without a `.parquet`, `.csv` or `.json` extension.
fn table_stem(table: &Path) -> PathBuf {
    match table.extension().and_then(|e| e.to_str()) {
        Some("parquet" | "csv" | "json" | "svg") => table.with_extension(""),
        _ => table.to_path_buf(),
    }
}

/// A parameter's value as table text: strings bare, anything else as JSON.
fn value_text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// The rows, as columns.
struct Table {
    names: Vec<String>,
    columns: Vec<Column>,
}

enum Column {
    Int(Vec<i64>),
    Double(Vec<f64>),
    Text(Vec<String>),
}

impl Table {
    fn of(campaign: &Campaign, results: &[ShardResult]) -> Table {
        let mut names = Vec::new();
        let mut columns = Vec::new();
        let mut int = |name: &str, f: &dyn Fn(&ShardResult) -> i64| {
            names.push(name.to_string());
            columns.push(Column::Int(results.iter().map(f).collect()));
        };
        int("shard", &|r| r.shard as i64);
        int("point", &|r| r.point as i64);
        int("seed", &|r| r.seed as i64);
        for name in campaign.parameter_names() {
            let values: Vec<Value> = results
                .iter()
                .map(|r| r.parameters.get(&name).cloned().unwrap_or(Value::Null))
                .collect();
            names.push(name);
            columns.push(if values.iter().all(Value::is_number) {
                Column::Double(values.iter().filter_map(Value::as_f64).collect())
            } else {
                Column::Text(values.iter().map(value_text).collect())
            });
        }
        for figure in figure_names() {
            names.push(figure.to_string());
            columns.push(Column::Double(
                results
                    .iter()
                    .map(|r| r.figure(figure).unwrap_or(f64::NAN))
                    .collect(),
            ));
        }
        for &count in COUNTS {
            names.push(count.to_string());
            columns.push(Column::Int(
                results
                    .iter()
                    .map(|r| r.counts.get(count).copied().unwrap_or(0) as i64)
                    .collect(),
            ));
        }
        names.push("gyrostar_version".into());
        columns.push(Column::Text(
            results.iter().map(|r| r.gyrostar_version.clone()).collect(),
        ));
        names.push("campaign_sha256".into());
        columns.push(Column::Text(
            results.iter().map(|r| r.campaign_sha256.clone()).collect(),
        ));
        Table { names, columns }
    }

    fn write_parquet(&self, campaign: &Campaign, path: &Path, inputs: &[&Path]) -> Result<()> {
        // Text columns as labels: the distinct values, and each row's index into them.
        let mut labels: Vec<String> = Vec::new();
        let mut indices: Vec<Vec<u32>> = Vec::new();
        for column in &self.columns {
            if let Column::Text(values) = column {
                indices.push(
                    values
                        .iter()
                        .map(|v| match labels.iter().position(|l| l == v) {
                            Some(i) => i as u32,
                            None => {
                                labels.push(v.clone());
                                (labels.len() - 1) as u32
                            }
                        })
                        .collect(),
                );
            }
        }
        let kinds: Vec<(&str, ColumnKind)> = self
            .names
            .iter()
            .zip(&self.columns)
            .map(|(n, c)| {
                let kind = match c {
                    Column::Int(_) => ColumnKind::Int64,
                    Column::Double(_) => ColumnKind::Double,
                    Column::Text(_) => ColumnKind::Label,
                };
                (n.as_str(), kind)
            })
            .collect();
        let metadata = vec![
            ("gyrostar.campaign".to_string(), campaign.file.name.clone()),
            (
                "gyrostar.campaign_sha256".to_string(),
                campaign.sha256.clone(),
            ),
            (
                "gyrostar.version".to_string(),
                env!("CARGO_PKG_VERSION").to_string(),
            ),
        ];
        let mut table =
            ColumnsParquet::create(path, inputs, "campaign", &kinds, &labels, metadata, 3)?;
        let mut text = indices.iter();
        let data: Vec<ColumnData<'_>> = self
            .columns
            .iter()
            .map(|c| match c {
                Column::Int(v) => ColumnData::Int64(vec![v.as_slice()]),
                Column::Double(v) => ColumnData::Double(vec![v.as_slice()]),
                Column::Text(_) => ColumnData::Label(vec![
                    text.next()
                        .expect("one index list per text column")
                        .as_slice(),
                ]),
            })
            .collect();
        table.write_group(&data)?;
        table.finish()
    }

    fn csv(&self) -> Result<String> {
        let mut writer = csv::Writer::from_writer(Vec::new());
        let fail = |e: csv::Error| Error::Config {
            field: "csv".into(),
            reason: e.to_string(),
        };
        writer.write_record(&self.names).map_err(fail)?;
        let rows = match self.columns.first() {
            Some(Column::Int(v)) => v.len(),
            _ => 0,
        };
        for k in 0..rows {
            let record: Vec<String> = self
                .columns
                .iter()
                .map(|c| match c {
                    Column::Int(v) => v[k].to_string(),
                    // Unavailable: an empty field.
                    Column::Double(v) if v[k].is_nan() => String::new(),
                    Column::Double(v) => v[k].to_string(),
                    Column::Text(v) => v[k].clone(),
                })
                .collect();
            writer.write_record(&record).map_err(fail)?;
        }
        let bytes = writer.into_inner().map_err(|e| Error::Config {
            field: "csv".into(),
            reason: e.to_string(),
        })?;
        String::from_utf8(bytes).map_err(|e| Error::Config {
            field: "csv".into(),
            reason: e.to_string(),
        })
    }
}

fn point_summaries(campaign: &Campaign, results: &[ShardResult]) -> Vec<PointSummary> {
    campaign
        .points
        .iter()
        .enumerate()
        .map(|(point, parameters)| {
            let runs: Vec<&ShardResult> = results.iter().filter(|r| r.point == point).collect();
            let figures = figure_names()
                .into_iter()
                .map(|figure| {
                    let values: Vec<f64> = runs.iter().filter_map(|r| r.figure(figure)).collect();
                    (figure.to_string(), FigureStats::of(&values))
                })
                .collect();
            PointSummary {
                point,
                parameters: super::parameter_map(parameters),
                runs: runs.len(),
                figures,
            }
        })
        .collect()
}

/// The plot's figure and numeric parameter: asked for, else the file's, else the first
/// figure any run has against the first numeric parameter.
fn plot_choice(
    campaign: &Campaign,
    results: &[ShardResult],
    options: &MergeOptions,
) -> std::result::Result<(String, String), String> {
    let file = campaign.file.plot.as_ref();
    let numeric = |p: &str| {
        results
            .iter()
            .all(|r| r.parameters.get(p).is_some_and(Value::is_number))
    };
    let parameter = match options
        .plot_parameter
        .clone()
        .or_else(|| file.map(|p| p.parameter.clone()))
    {
        Some(p) if !campaign.parameter_names().contains(&p) => {
            return Err(format!("`{p}` is not a varied parameter"));
        }
        Some(p) if !numeric(&p) => return Err(format!("`{p}` is not numeric")),
        Some(p) => p,
        None => campaign
            .parameter_names()
            .into_iter()
            .find(|p| numeric(p))
            .ok_or("no numeric varied parameter")?,
    };
    let has = |f: &str| results.iter().any(|r| r.figure(f).is_some());
    let figure = match options
        .plot_figure
        .clone()
        .or_else(|| file.map(|p| p.figure.clone()))
    {
        Some(f) if !figure_names().contains(&f.as_str()) => {
            return Err(format!(
                "`{f}` is not a figure (the figures: {})",
                figure_names().join(", ")
            ));
        }
        Some(f) => f,
        None => figure_names()
            .into_iter()
            .map(str::to_string)
            .find(|f| has(f))
            .ok_or("no run has a figure")?,
    };
    Ok((figure, parameter))
}

/// The SVG: one series per value of the other varied parameters.
fn plot_svg(campaign: &Campaign, results: &[ShardResult], figure: &str, parameter: &str) -> String {
    let others: Vec<String> = campaign
        .parameter_names()
        .into_iter()
        .filter(|p| p != parameter)
        .collect();
    let key = |r: &ShardResult| -> String {
        others
            .iter()
            .map(|p| {
                format!(
                    "{p} = {}",
                    r.parameters.get(p).map(value_text).unwrap_or_default()
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut groups: Vec<(String, Vec<&ShardResult>)> = Vec::new();
    for r in results {
        let k = key(r);
        match groups.iter_mut().find(|(g, _)| *g == k) {
            Some((_, rs)) => rs.push(r),
            None => groups.push((k, vec![r])),
        }
    }
    let series: Vec<CampaignSeries> = groups
        .into_iter()
        .map(|(label, rs)| {
            let runs: Vec<(f64, f64)> = rs
                .iter()
                .filter_map(|r| {
                    let x = r.parameters.get(parameter)?.as_f64()?;
                    let y = r.figure(figure)?;
                    Some((x, y))
                })
                .collect();
            let mut xs: Vec<f64> = runs.iter().map(|r| r.0).collect();
            xs.sort_by(f64::total_cmp);
            xs.dedup();
            // A mean only where every run of the point has the figure: a mean of the
            // runs that survived would flatter the point.
            let at = |x: f64| {
                rs.iter()
                    .filter(|r| r.parameters.get(parameter).and_then(Value::as_f64) == Some(x))
                    .count()
            };
            let means = xs
                .iter()
                .map(|&x| {
                    let ys: Vec<f64> = runs.iter().filter(|r| r.0 == x).map(|r| r.1).collect();
                    if ys.len() < at(x) {
                        return (x, f64::NAN, f64::NAN);
                    }
                    let s = FigureStats::of(&ys);
                    (x, s.mean.unwrap_or(f64::NAN), s.std.unwrap_or(f64::NAN))
                })
                .collect();
            CampaignSeries {
                label: if label.is_empty() {
                    figure.to_string()
                } else {
                    label
                },
                runs,
                means,
            }
        })
        .collect();
    let title = format!("{}: {figure}", campaign.file.name);
    let without: Vec<String> = results
        .iter()
        .filter(|r| r.figure(figure).is_none())
        .map(|r| r.shard.to_string())
        .collect();
    let mut subtitle = vec![format!(
        "{} runs on {} points; gyrostar {}; campaign sha256 {}",
        results.len(),
        campaign.points.len(),
        env!("CARGO_PKG_VERSION"),
        &campaign.sha256[..12]
    )];
    if !without.is_empty() {
        subtitle.push(format!(
            "without the figure (not drawn; no mean at their points): shards {}",
            without.join(", ")
        ));
    }
    let reference = campaign
        .file
        .plot
        .as_ref()
        .and_then(|p| p.reference.as_ref())
        .map(|r| ReferenceLine {
            value: r.value,
            label: r.label.clone(),
        });
    plots::campaign(
        &series,
        reference.as_ref(),
        (parameter, figure),
        &title,
        &subtitle,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_of_a_point() {
        let s = FigureStats::of(&[1.0, 2.0, 3.0]);
        assert_eq!(s.n, 3);
        assert_eq!(s.mean, Some(2.0));
        assert_eq!(s.std, Some(1.0));
        assert_eq!(s.min, Some(1.0));
        assert_eq!(s.max, Some(3.0));
        assert_eq!(FigureStats::of(&[4.0]).std, None);
        assert_eq!(FigureStats::of(&[]).mean, None);
    }

    #[test]
    fn table_stem_drops_known_extensions() {
        assert_eq!(table_stem(Path::new("a/t.parquet")), PathBuf::from("a/t"));
        assert_eq!(table_stem(Path::new("a/t.csv")), PathBuf::from("a/t"));
        assert_eq!(table_stem(Path::new("a/t")), PathBuf::from("a/t"));
    }
}
