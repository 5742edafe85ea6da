//! The files of a run directory: `config.toml`, `progress.csv`, `events.jsonl`,
//! `verdict.json` (the final policy's task test), `policy.json`, `cost.svg` (and the rollout
//! renders written by `cgps train`).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;
use cgps_core::cgps::IterationRecord;
use cgps_core::verdict::Verdict;
use cgps_proto::pb::{self, run_event::Kind};
use serde_json::json;

/// An open run directory.
pub struct RunDir {
    /// The directory.
    pub path: PathBuf,
    progress: BufWriter<File>,
    events: BufWriter<File>,
    records: Vec<IterationRecord>,
}

pub(crate) fn mean(v: &[f64]) -> f64 {
    if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 }
}

impl RunDir {
    /// Creates (or truncates) the files of `path`; `config_toml` is the resolved config.
    pub fn create(path: &Path, config_toml: &str) -> anyhow::Result<Self> {
        std::fs::create_dir_all(path).with_context(|| format!("creating {}", path.display()))?;
        std::fs::write(path.join("config.toml"), config_toml)?;
        let mut progress = BufWriter::new(File::create(path.join("progress.csv"))?);
        writeln!(
            progress,
            "iteration,cost_q,cost_policy,cost_policy_test,kl,lambda_min,lambda_mean,lambda_max,cost_scale,fit_loss,\
             seconds_total,seconds_jobs,seconds_fit,seconds_duals,seconds_evaluate"
        )?;
        let events = BufWriter::new(File::create(path.join("events.jsonl"))?);
        Ok(Self { path: path.to_path_buf(), progress, events, records: Vec::new() })
    }

    /// Appends one event to `events.jsonl` and, for iterations, a row to `progress.csv`.
    pub fn record(&mut self, e: &pb::RunEvent) -> anyhow::Result<()> {
        let line = match &e.kind {
            Some(Kind::Iteration(r)) => {
                let r = IterationRecord::from(r.clone());
                let t = &r.timings;
                writeln!(
                    self.progress,
                    "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                    r.iteration,
                    mean(&r.cost_q),
                    mean(&r.cost_policy),
                    mean(&r.cost_policy_test),
                    mean(&r.kl),
                    r.lambda.min,
                    r.lambda.mean,
                    r.lambda.max,
                    r.cost_scale,
                    r.fit_loss,
                    t.total,
                    t.jobs_wall,
                    t.fit,
                    t.duals,
                    t.evaluate
                )?;
                self.progress.flush()?;
                let line = json!({ "sequence": e.sequence, "unix_ms": e.unix_ms, "iteration": r });
                self.records.push(r);
                line
            }
            Some(Kind::State(s)) => {
                let state =
                    pb::RunState::try_from(s.state).map(|s| s.as_str_name()).unwrap_or("UNKNOWN");
                json!({ "sequence": e.sequence, "unix_ms": e.unix_ms,
                        "state": state.trim_start_matches("RUN_STATE_").to_lowercase(), "message": s.message })
            }
            Some(Kind::Verdict(v)) => {
                let verdict = Verdict::try_from(v.clone())
                    .map_err(|e| anyhow::anyhow!("the run's verdict: {e}"))?;
                let mut doc = serde_json::to_value(&verdict)?;
                doc["solved"] = verdict.solved().into();
                let path = self.path.join("verdict.json");
                std::fs::write(&path, serde_json::to_string_pretty(&doc)? + "\n")
                    .with_context(|| format!("writing {}", path.display()))?;
                json!({ "sequence": e.sequence, "unix_ms": e.unix_ms, "verdict": doc })
            }
            None => return Ok(()),
        };
        writeln!(self.events, "{line}")?;
        self.events.flush()?;
        Ok(())
    }

    /// Writes `cost.svg`: mean cost per iteration of q, the policy, and the held-out policy.
    pub fn write_cost_plot(&self) -> anyhow::Result<()> {
        let series = [
            (
                "q (trajectories)",
                "#1f77b4",
                self.records.iter().map(|r| mean(&r.cost_q)).collect::<Vec<_>>(),
            ),
            (
                "policy, train",
                "#d62728",
                self.records.iter().map(|r| mean(&r.cost_policy)).collect(),
            ),
            (
                "policy, held out",
                "#2ca02c",
                self.records.iter().map(|r| mean(&r.cost_policy_test)).collect(),
            ),
        ];
        std::fs::write(self.path.join("cost.svg"), cost_plot(&series))?;
        Ok(())
    }
}

/// A line chart of cost per iteration, log-scaled when every value is positive.
pub fn cost_plot(series: &[(&str, &str, Vec<f64>)]) -> String {
    let (w, h, left, right, top, bottom) = (720.0, 420.0, 80.0, 20.0, 30.0, 50.0);
    let values: Vec<f64> =
        series.iter().flat_map(|s| s.2.iter().copied()).filter(|v| v.is_finite()).collect();
    let log = !values.is_empty() && values.iter().all(|&v| v > 0.0);
    let f = |v: f64| if log { v.log10() } else { v };
    let (mut lo, mut hi) = values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(f(v)), b.max(f(v))));
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        hi = lo + 1.0;
    }
    let n = series.iter().map(|s| s.2.len()).max().unwrap_or(0).max(2);
    let x = |i: usize| left + (w - left - right) * i as f64 / (n - 1) as f64;
    let y = |v: f64| top + (h - top - bottom) * (1.0 - (f(v) - lo) / (hi - lo));
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{}\" y=\"18\" text-anchor=\"middle\">cost per iteration{}</text>\n\
         <line x1=\"{left}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/>\n\
         <line x1=\"{left}\" y1=\"{top}\" x2=\"{left}\" y2=\"{}\" stroke=\"black\"/>\n\
         <text x=\"{}\" y=\"{}\" text-anchor=\"middle\">iteration</text>\n",
        w / 2.0,
        if log { " (log scale)" } else { "" },
        h - bottom,
        w - right,
        h - bottom,
        h - bottom,
        (left + w - right) / 2.0,
        h - 12.0
    );
    for k in 0..=4 {
        let t = lo + (hi - lo) * k as f64 / 4.0;
        let label = if log { 10f64.powf(t) } else { t };
        let yy = top + (h - top - bottom) * (1.0 - k as f64 / 4.0);
        svg.push_str(&format!(
            "<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{label:.3e}</text>\n<line x1=\"{left}\" y1=\"{yy}\" x2=\"{}\" y2=\"{yy}\" stroke=\"#ddd\"/>\n",
            left - 6.0,
            yy + 4.0,
            w - right
        ));
    }
    for i in [0, n - 1] {
        svg.push_str(&format!(
            "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n",
            x(i),
            h - bottom + 16.0,
            i + 1
        ));
    }
    for (k, (name, color, vs)) in series.iter().enumerate() {
        let pts: Vec<String> = vs
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .map(|(i, &v)| format!("{:.1},{:.1}", x(i), y(v)))
            .collect();
        if !pts.is_empty() {
            svg.push_str(&format!(
                "<polyline fill=\"none\" stroke=\"{color}\" stroke-width=\"2\" points=\"{}\"/>\n",
                pts.join(" ")
            ));
        }
        let ly = top + 14.0 * k as f64 + 8.0;
        svg.push_str(&format!(
            "<line x1=\"{}\" y1=\"{ly}\" x2=\"{}\" y2=\"{ly}\" stroke=\"{color}\" stroke-width=\"2\"/><text x=\"{}\" y=\"{}\">{name}</text>\n",
            w - right - 160.0,
            w - right - 140.0,
            w - right - 135.0,
            ly + 4.0
        ));
    }
    svg.push_str("</svg>\n");
    svg
}
