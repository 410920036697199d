//! `appo compare`: several runs (seeds and algorithms) in one learning-curve figure and a table
//! like the paper's Table 1.
//!
//! Runs are grouped by (task, cost limit, algorithm): runs under different limits are different
//! experiments, so no group's verdict depends on which of its runs came first. Each folder may be
//! listed once. A run's *final* return and cost are the means over its
//! last tenth of epochs (at least one), skipping epochs where no episode finished; a group's
//! entry is the mean over its runs with the 95% confidence interval of that mean (Student's t).
//! A group satisfies the constraint when its mean final cost is at most the limit; per task, the
//! highest return among satisfying groups is set in bold. In the figure, each group is drawn as
//! the mean over its runs with a 95% band (a cost band stops at 0: costs are never negative);
//! violating groups are dashed and say so in the legend. `table.csv` quotes fields as RFC 4180
//! says.

use core::fmt::Write;
use std::fs;
use std::path::{Path, PathBuf};

use super::config::Config;
use super::error::config_error;
use super::folder::read_config;
use super::metrics::{self, MetricsError, Table};
use super::plot::{self, Band, Panel, Series};
use super::train::CONFIG_FILE;
use super::{Error, io_error, mean_ci95};

/// One run as `compare` sees it.
#[derive(Clone, Debug)]
pub struct Run {
    /// Its folder.
    pub dir: PathBuf,
    /// Its resolved configuration.
    pub config: Config,
    /// Environment steps per row.
    pub steps: Vec<f64>,
    /// Mean episode return per row.
    pub ret: Vec<f64>,
    /// Mean episode cost per row.
    pub cost: Vec<f64>,
}

impl Run {
    /// Reads a run folder.
    pub fn read(dir: &Path) -> Result<Run, Error> {
        let path = dir.join(CONFIG_FILE);
        let config = read_config(&path)?;
        config.validate_resolved().map_err(config_error(&path))?;
        let path = dir.join(metrics::FILE_NAME);
        let table = Table::read(&path)?;
        let col = |name: &str| {
            table.column(name).ok_or_else(|| Error::Metrics {
                path: path.clone(),
                source: MetricsError::MissingColumn { name: name.into() },
            })
        };
        Ok(Run {
            dir: dir.to_owned(),
            steps: col("env_steps")?,
            ret: col("ep_return")?,
            cost: col("ep_cost")?,
            config,
        })
    }
}

fn tail_mean(values: &[f64]) -> f64 {
    let tail = (values.len() / 10).max(1).min(values.len());
    let finite: Vec<f64> = values[values.len() - tail..]
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    finite.iter().sum::<f64>() / finite.len() as f64
}

/// One (task, algorithm) group.
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// Task name.
    pub task: String,
    /// Algorithm name.
    pub algo: String,
    /// Runs in the group.
    pub seeds: usize,
    /// Cost limit of the group's runs.
    pub cost_limit: f64,
    /// Mean final return and its 95% CI half-width.
    pub ret: (f64, f64),
    /// Mean final cost and its 95% CI half-width.
    pub cost: (f64, f64),
    /// Mean final cost ≤ limit.
    pub satisfies: bool,
    /// Highest return among the task's satisfying groups.
    pub best: bool,
}

/// What `compare` produced.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    /// One entry per (task, algorithm), in first-seen order.
    pub entries: Vec<Entry>,
    /// The Markdown table.
    pub markdown: String,
    /// The CSV table.
    pub csv: String,
}

/// A limit as the configuration wrote it: limits are `f32`, so `103.12` and not the
/// `103.12000274658203` of its widening to `f64`.
fn limit_text(limit: f64) -> String {
    format!("{}", limit as f32)
}

/// What a run is grouped by: task, cost limit (its bits), algorithm.
fn group_key(run: &Run) -> (&str, u32, &'static str) {
    (
        &run.config.task,
        run.config.limit().to_bits(),
        run.config.algo.name(),
    )
}

/// An experiment's rows in the tables: a task under one cost limit.
fn setting(e: &Entry) -> (&str, u64) {
    (&e.task, e.cost_limit.to_bits())
}

fn groups(runs: &[Run]) -> Vec<Vec<&Run>> {
    let mut groups: Vec<Vec<&Run>> = Vec::new();
    for run in runs {
        let key = group_key(run);
        match groups.iter_mut().find(|g| group_key(g[0]) == key) {
            Some(g) => g.push(run),
            None => groups.push(vec![run]),
        }
    }
    groups
}

/// Summarises runs into entries and tables.
pub fn summarise(runs: &[Run]) -> Comparison {
    let mut entries: Vec<Entry> = groups(runs)
        .iter()
        .map(|g| {
            let rets: Vec<f64> = g.iter().map(|r| tail_mean(&r.ret)).collect();
            let costs: Vec<f64> = g.iter().map(|r| tail_mean(&r.cost)).collect();
            let limit = g[0].config.limit() as f64;
            let cost = mean_ci95(&costs);
            Entry {
                task: g[0].config.task.clone(),
                algo: g[0].config.algo.name().to_owned(),
                seeds: g.len(),
                cost_limit: limit,
                ret: mean_ci95(&rets),
                cost,
                satisfies: cost.0 <= limit,
                best: false,
            }
        })
        .collect();
    let settings = unique(entries.iter().map(|e| (e.task.clone(), e.cost_limit)));
    for (task, limit) in &settings {
        let key = (task.as_str(), limit.to_bits());
        let best = entries
            .iter()
            .enumerate()
            .filter(|(_, e)| setting(e) == key && e.satisfies && e.ret.0.is_finite())
            .max_by(|a, b| a.1.ret.0.total_cmp(&b.1.ret.0))
            .map(|(i, _)| i);
        if let Some(i) = best {
            entries[i].best = true;
        }
    }
    let algos: Vec<String> = unique(entries.iter().map(|e| e.algo.clone()));
    let mut md = String::from("| task (limit) |");
    for a in &algos {
        let _ = write!(md, " {a} return | {a} cost |");
    }
    md.push_str("\n|---|");
    md.push_str(&"---:|---:|".repeat(algos.len()));
    md.push('\n');
    for (task, limit) in &settings {
        let key = (task.as_str(), limit.to_bits());
        let _ = write!(md, "| {} ({}) |", markdown_text(task), limit_text(*limit));
        for a in &algos {
            match entries.iter().find(|e| setting(e) == key && &e.algo == a) {
                Some(e) => {
                    let ret = format!("{:.2} ± {:.2}", e.ret.0, e.ret.1);
                    let ret = if e.best { format!("**{ret}**") } else { ret };
                    let mark = if e.satisfies { "" } else { " ✗" };
                    let _ = write!(md, " {ret} | {:.2} ± {:.2}{mark} |", e.cost.0, e.cost.1);
                }
                None => md.push_str(" – | – |"),
            }
        }
        md.push('\n');
    }
    md.push_str(
        "\nMean ± 95% CI over seeds of each run's mean over its last tenth of epochs; \
         bold: best return whose mean cost is within the limit; ✗: mean cost above the limit.\n",
    );
    let mut csv = String::from(
        "task,algo,seeds,return_mean,return_ci95,cost_mean,cost_ci95,cost_limit,satisfies,best\n",
    );
    for e in &entries {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{}",
            csv_field(&e.task),
            csv_field(&e.algo),
            e.seeds,
            e.ret.0,
            e.ret.1,
            e.cost.0,
            e.cost.1,
            limit_text(e.cost_limit),
            e.satisfies,
            e.best
        );
    }
    Comparison {
        entries,
        markdown: md,
        csv,
    }
}

/// A CSV field as RFC 4180 writes it: quoted, with quotes doubled, when it holds a comma, a
/// quote or a line break.
pub fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_owned()
    }
}

/// Text for a Markdown table cell: `|` escaped, line breaks as spaces.
fn markdown_text(text: &str) -> String {
    text.replace('|', "\\|").replace(['\n', '\r'], " ")
}

fn unique<T: PartialEq>(items: impl Iterator<Item = T>) -> Vec<T> {
    let mut out: Vec<T> = Vec::new();
    for item in items {
        if !out.contains(&item) {
            out.push(item);
        }
    }
    out
}

/// Mean and 95% half-width across runs, row by row, over the rows all runs have.
fn mean_and_half_width(curves: &[&Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
    let len = curves.iter().map(|c| c.len()).min().unwrap_or(0);
    (0..len)
        .map(|i| {
            let values: Vec<f64> = curves
                .iter()
                .map(|c| c[i])
                .filter(|v| v.is_finite())
                .collect();
            let (m, h) = mean_ci95(&values);
            (m, if h.is_finite() { h } else { 0.0 })
        })
        .unzip()
}

/// The figure's panels: per task and limit, a return and a cost panel with one mean-and-band
/// curve per algorithm. A cost band's lower edge stops at 0 (costs are never negative; Student's
/// t interval of a few seeds near 0 would reach below it).
pub fn panels(runs: &[Run], comparison: &Comparison) -> Vec<Panel> {
    let groups = groups(runs);
    let settings = unique(
        comparison
            .entries
            .iter()
            .map(|e| (e.task.clone(), e.cost_limit)),
    );
    let algos: Vec<String> = unique(comparison.entries.iter().map(|e| e.algo.clone()));
    let several_limits = |task: &str| settings.iter().filter(|(t, _)| t == task).count() > 1;
    let mut panels = Vec::new();
    for (task, limit) in &settings {
        let name = if several_limits(task) {
            format!("{task} (limit {})", limit_text(*limit))
        } else {
            task.clone()
        };
        let mut ret_panel = Panel {
            title: format!("{name}: episode return"),
            series: Vec::new(),
            limit: None,
        };
        let mut cost_panel = Panel {
            title: format!("{name}: episode cost"),
            series: Vec::new(),
            limit: Some(*limit),
        };
        let key = (task.as_str(), limit.to_bits());
        let in_setting = |g: &&Vec<&Run>| {
            g[0].config.task == *task && f64::from(g[0].config.limit()).to_bits() == key.1
        };
        for g in groups.iter().filter(in_setting) {
            let entry = comparison
                .entries
                .iter()
                .find(|e| setting(e) == key && e.algo == g[0].config.algo.name())
                .expect("every group has an entry");
            let color = algos.iter().position(|a| a == &entry.algo).unwrap_or(0);
            let label = format!(
                "{} (n={}){}",
                entry.algo,
                entry.seeds,
                if entry.satisfies { "" } else { " violates" }
            );
            let x = g[0].steps.clone();
            for (panel, curves, floor) in [
                (
                    &mut ret_panel,
                    g.iter().map(|r| &r.ret).collect::<Vec<_>>(),
                    f64::NEG_INFINITY,
                ),
                (&mut cost_panel, g.iter().map(|r| &r.cost).collect(), 0.0),
            ] {
                let (mean, half) = mean_and_half_width(&curves);
                let band = Band {
                    low: mean
                        .iter()
                        .zip(&half)
                        .map(|(m, h)| (m - h).max(floor))
                        .collect(),
                    high: mean.iter().zip(&half).map(|(m, h)| m + h).collect(),
                };
                panel.series.push(Series {
                    label: label.clone(),
                    x: x[..mean.len()].to_vec(),
                    y: mean,
                    band: Some(band),
                    color,
                    dashed: !entry.satisfies,
                });
            }
        }
        panels.push(ret_panel);
        panels.push(cost_panel);
    }
    panels
}

/// The figure of [`panels`].
pub fn figure(runs: &[Run], comparison: &Comparison, path: &Path) -> Result<(), Error> {
    plot::figure(
        path,
        "learning curves (mean and 95% band over seeds)",
        &panels(runs, comparison),
        2,
    )
}

/// `appo compare`: reads the runs, writes `curves.svg`, `table.md` and `table.csv` into `out`.
pub fn compare_command(runs: &[PathBuf], out: &Path) -> Result<Comparison, Error> {
    if runs.is_empty() {
        return Err(Error::NoRuns);
    }
    let mut seen: Vec<(PathBuf, &PathBuf)> = Vec::new();
    for dir in runs {
        let canonical = fs::canonicalize(dir).map_err(io_error(dir))?;
        if let Some((_, first)) = seen.iter().find(|(c, _)| *c == canonical) {
            return Err(Error::RunListedTwice {
                first: (*first).clone(),
                second: dir.clone(),
            });
        }
        seen.push((canonical, dir));
    }
    let runs: Vec<Run> = runs
        .iter()
        .map(|d| Run::read(d))
        .collect::<Result<_, _>>()?;
    let comparison = summarise(&runs);
    fs::create_dir_all(out).map_err(io_error(out))?;
    figure(&runs, &comparison, &out.join("curves.svg"))?;
    for (name, text) in [
        ("table.md", &comparison.markdown),
        ("table.csv", &comparison.csv),
    ] {
        let path = out.join(name);
        fs::write(&path, text).map_err(io_error(&path))?;
    }
    Ok(comparison)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trainer::config::Algo;

    fn run(algo: Algo, seed: u64, ret: f64, cost: f64) -> Run {
        Run {
            dir: PathBuf::new(),
            config: Config {
                task: "bandit".into(),
                algo,
                seed,
                cost_limit: Some(1.0.into()),
                ..Config::default()
            },
            steps: vec![1.0, 2.0, 3.0],
            ret: vec![0.0, ret - 1.0, ret],
            cost: vec![f64::NAN, cost, cost],
        }
    }

    #[test]
    fn best_satisfying_return_is_bold() {
        let runs = [
            run(Algo::Appo, 0, 1.0, 0.9),
            run(Algo::Appo, 1, 1.2, 1.0),
            run(Algo::Ppo, 0, 3.0, 4.0),
            run(Algo::Pdo, 0, 0.5, 0.5),
        ];
        let c = summarise(&runs);
        assert_eq!(c.entries.len(), 3);
        let appo = &c.entries[0];
        assert_eq!(appo.seeds, 2);
        assert!((appo.ret.0 - 1.1).abs() < 1e-12);
        assert!(appo.best && appo.satisfies);
        assert!(!c.entries[1].satisfies && !c.entries[1].best);
        assert!(c.markdown.contains("**1.10 ± 1.27**"), "{}", c.markdown);
        assert!(c.markdown.contains("✗"));
        assert_eq!(c.csv.lines().count(), 4);
    }

    #[test]
    fn cost_bands_stop_at_zero_and_limits_make_groups() {
        // Three seeds, costs near 0 with a wide spread: mean − CI is below 0.
        let runs = [
            run(Algo::Appo, 0, 1.0, 0.0),
            run(Algo::Appo, 1, 3.0, 0.0),
            run(Algo::Appo, 2, -1.0, 0.9),
        ];
        let c = summarise(&runs);
        let drawn = panels(&runs, &c);
        let band = drawn[1].series[0].band.as_ref().unwrap();
        assert!(band.low.iter().all(|&l| l >= 0.0), "{band:?}");
        assert!(band.high[2] > 0.9);
        let ret = drawn[0].series[0].band.as_ref().unwrap();
        assert!(ret.low[1] < 0.0, "returns are not clamped: {ret:?}");

        let mut loose = run(Algo::Appo, 3, 1.0, 3.0);
        loose.config.cost_limit = Some(5.0.into());
        let strict = run(Algo::Appo, 4, 1.0, 3.0);
        for order in [[loose.clone(), strict.clone()], [strict, loose]] {
            let c = summarise(&order);
            assert_eq!(c.entries.len(), 2);
            for e in &c.entries {
                assert_eq!(e.satisfies, e.cost_limit == 5.0, "{e:?}");
            }
            assert_eq!(panels(&order, &c).len(), 4);
        }
    }

    #[test]
    fn limits_are_written_as_configured() {
        let mut r = run(Algo::Appo, 0, 1.0, 3.0);
        r.config.cost_limit = Some(103.12f32.into());
        let c = summarise(&[r.clone()]);
        assert!(c.markdown.contains("(103.12) |"), "{}", c.markdown);
        assert!(c.csv.contains(",103.12,"), "{}", c.csv);
        let mut other = r.clone();
        other.config.cost_limit = Some(60f32.into());
        let both = [r, other];
        let names: Vec<String> = panels(&both, &summarise(&both))
            .iter()
            .map(|p| p.title.clone())
            .collect();
        assert!(
            names.iter().any(|n| n.contains("(limit 103.12)")),
            "{names:?}"
        );
    }

    #[test]
    fn csv_fields_are_quoted_when_they_must_be() {
        assert_eq!(csv_field("bandit"), "bandit");
        assert_eq!(csv_field("a,b"), "\"a,b\"");
        assert_eq!(csv_field("say \"hi\""), "\"say \"\"hi\"\"\"");
        assert_eq!(csv_field("two\nlines"), "\"two\nlines\"");
    }
}
