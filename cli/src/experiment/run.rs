//! Running: one task × method trained by `cgps train` in a child process (the embedded
//! coordinator and workers over loopback gRPC), or its finished run found and kept.
//!
//! A task × method owns `OUT/TASK/METHOD/`: `input.toml` (the task's config with
//! `cgps.algorithm` set to the method), `seconds` (the training's wall time) and `run/` (the
//! run directory `cgps train` writes). A run counts as finished when `run/policy.json` exists
//! and `input.toml` is the config it would be trained on now, so a changed config or an
//! interrupted run is trained again from scratch.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use anyhow::{Context, bail};
use cgps_coordinator::RunConfig;
use cgps_core::cgps::{Algorithm, IterationRecord};
use serde::Deserialize;

/// One task × method's run, trained now or earlier.
pub struct Run {
    /// The method that trained it.
    pub method: Algorithm,
    /// The config of its training (the task's, with the method set).
    pub config: RunConfig,
    /// The run directory `cgps train` wrote (`policy.json`, `events.jsonl`, `renders/`).
    pub run_dir: PathBuf,
    /// One record per iteration, from `events.jsonl` (empty if the run wrote none).
    pub records: Vec<IterationRecord>,
    /// The training's wall time, s (0 when not measured).
    pub seconds: f64,
    /// Whether it was trained now, rather than found finished.
    pub trained: bool,
    /// Whether it has no finished run and this invocation does not train (`--no-train`).
    pub not_run: bool,
    /// Why the run failed, from its last state event, if it did.
    pub failure: Option<String>,
}

/// `OUT/TASK/METHOD`, the directory a task × method owns.
pub fn method_dir(out: &Path, task: &str, method: Algorithm) -> PathBuf {
    out.join(task).join(method.name())
}

/// The run directory `cgps train` writes inside a task × method's directory.
pub fn run_dir(method_dir: &Path) -> PathBuf {
    method_dir.join("run")
}

/// Trains `task` (its config's text) with `method` in `dir` unless `dir` already holds a
/// finished run of the same config. A run that fails is reported and returned all the same:
/// judging counts it as a failure. With `train` false nothing is trained: a run not found
/// finished is returned as not run.
pub fn train_or_resume(
    config_text: &str,
    method: Algorithm,
    dir: &Path,
    task: &str,
    workers: usize,
    train: bool,
) -> anyhow::Result<Run> {
    let (config_toml, config) = method_config(config_text, method, task)?;
    std::fs::create_dir_all(dir)?;
    let input = dir.join("input.toml");
    let run_dir = run_dir(dir);
    let finished = run_dir.join("policy.json").exists()
        && std::fs::read_to_string(&input).is_ok_and(|t| t == config_toml);
    let mut seconds = std::fs::read_to_string(dir.join("seconds"))
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(0.0);
    if !finished && !train {
        println!("== {task} / {}: no finished run, not trained (--no-train)", method.name());
        let records = Vec::new();
        return Ok(Run {
            method,
            config,
            run_dir,
            records,
            seconds,
            trained: false,
            not_run: true,
            failure: None,
        });
    }
    if !finished {
        std::fs::write(&input, &config_toml)?;
        if run_dir.exists() {
            std::fs::remove_dir_all(&run_dir)?;
        }
        println!("== {task} / {}: training", method.name());
        let start = Instant::now();
        let status = train_child(&input, &run_dir, workers, &format!("{task}/{}", method.name()))?;
        seconds = start.elapsed().as_secs_f64();
        std::fs::write(dir.join("seconds"), format!("{seconds}\n"))?;
        if !status {
            println!("== {task} / {}: the run failed (reported as a failure)", method.name());
        }
    } else {
        println!("== {task} / {}: finished run found, not retrained", method.name());
    }
    let (records, failure) = read_events(&run_dir.join("events.jsonl"))?;
    let trained = !finished;
    Ok(Run { method, config, run_dir, records, seconds, trained, not_run: false, failure })
}

/// The task's config with `cgps.algorithm` set to `method`: its TOML (what `input.toml`
/// holds) and the parsed config, checked before anything is trained.
fn method_config(
    config_text: &str,
    method: Algorithm,
    task: &str,
) -> anyhow::Result<(String, RunConfig)> {
    let mut value: toml::Table = toml::from_str(config_text)?;
    let cgps = value.entry("cgps").or_insert_with(|| toml::Value::Table(toml::Table::new()));
    let Some(cgps) = cgps.as_table_mut() else { bail!("{task}: [cgps] is not a table") };
    cgps.insert("algorithm".into(), toml::Value::String(method.name().into()));
    let config_toml = toml::to_string(&value)?;
    let config = RunConfig::parse(&config_toml).map_err(|e| anyhow::anyhow!("{task}: {e}"))?;
    Ok((config_toml, config))
}

/// Runs `cgps train` as a child process, forwarding its lines with a prefix; whether it
/// exited successfully.
fn train_child(config: &Path, out: &Path, workers: usize, label: &str) -> anyhow::Result<bool> {
    let exe = std::env::current_exe().context("locating the cgps binary")?;
    let mut child = Command::new(exe)
        .arg("train")
        .arg(config)
        .args(["--workers", &workers.to_string(), "--no-progress", "--out"])
        .arg(out)
        .stdout(Stdio::piped())
        .spawn()
        .context("starting cgps train")?;
    if let Some(stdout) = child.stdout.take() {
        for line in BufReader::new(stdout).lines() {
            println!("[{label}] {}", line?);
        }
    }
    Ok(child.wait()?.success())
}

/// The iteration records of an `events.jsonl` (none if the file is missing), and the message
/// of its last state event if that state is `failed`.
fn read_events(path: &Path) -> anyhow::Result<(Vec<IterationRecord>, Option<String>)> {
    #[derive(Deserialize)]
    struct Line {
        iteration: Option<IterationRecord>,
        state: Option<String>,
        message: Option<String>,
    }
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let mut records = Vec::new();
    let mut failure = None;
    for (i, line) in text.lines().enumerate() {
        let parsed: Line =
            serde_json::from_str(line).with_context(|| format!("{}:{}", path.display(), i + 1))?;
        records.extend(parsed.iteration);
        if let Some(state) = parsed.state {
            failure = (state == "failed").then(|| parsed.message.unwrap_or_default());
        }
    }
    Ok((records, failure))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_whose_last_state_is_failed_says_why() {
        let dir = std::env::temp_dir().join(format!("cgps-events-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("scratch dir");
        let path = dir.join("events.jsonl");
        let lines = [
            r#"{"message":"submitted","sequence":0,"state":"pending","unix_ms":1}"#,
            r#"{"message":"3 training conditions","sequence":1,"state":"running","unix_ms":2}"#,
            r#"{"message":"s_cov is not positive definite","sequence":2,"state":"failed","unix_ms":3}"#,
        ];
        std::fs::write(&path, lines.join("\n")).expect("written");
        let (records, failure) = read_events(&path).expect("read");
        assert!(records.is_empty());
        assert_eq!(failure.as_deref(), Some("s_cov is not positive definite"));
        std::fs::write(&path, lines[..2].join("\n")).expect("written");
        assert_eq!(read_events(&path).expect("read").1, None, "a running run has not failed");
        std::fs::remove_dir_all(&dir).expect("cleaned up");
    }
}
