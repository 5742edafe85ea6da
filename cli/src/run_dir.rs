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

use crate::plot::{self, Series, Stroke};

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
             seconds_total,seconds_jobs,seconds_fit,seconds_duals,seconds_evaluate,ess_min,ess_mean"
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
                // Empty for the methods without importance weights.
                let (ess_min, ess_mean) = r
                    .effective_sample_size_summary()
                    .map(|(min, mean)| (min.to_string(), mean.to_string()))
                    .unwrap_or_default();
                writeln!(
                    self.progress,
                    "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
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
                    t.evaluate,
                    ess_min,
                    ess_mean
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

    /// Writes `cost.svg`: mean cost per iteration of q and of the policy on the training
    /// conditions (solid) and on the held-out ones (dotted, if there are any), costs above 10
    /// × the median of the first iteration's costs drawn clamped.
    pub fn write_cost_plot(&self) -> anyhow::Result<()> {
        let column = |cost: fn(&IterationRecord) -> &Vec<f64>| -> Vec<Option<f64>> {
            self.records.iter().map(|r| (!cost(r).is_empty()).then(|| mean(cost(r)))).collect()
        };
        let series = [
            ("q (trajectories)", "#1f77b4", Stroke::Solid, column(|r| &r.cost_q)),
            ("policy, train", "#d62728", Stroke::Solid, column(|r| &r.cost_policy)),
            ("policy, held out", "#d62728", Stroke::Dotted, column(|r| &r.cost_policy_test)),
        ];
        let series: Vec<Series> = series
            .into_iter()
            .filter(|(_, _, _, values)| values.iter().any(Option::is_some))
            .map(|(name, color, stroke, values)| Series {
                name: name.into(),
                color: color.into(),
                stroke,
                values,
            })
            .collect();
        let clamp = self.records.first().and_then(|r| {
            plot::clamp_from(&[&r.cost_q[..], &r.cost_policy, &r.cost_policy_test].concat())
        });
        std::fs::write(
            self.path.join("cost.svg"),
            plot::cost_plot("cost per iteration", &series, clamp),
        )?;
        Ok(())
    }
}
