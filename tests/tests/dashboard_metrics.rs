//! Every metric the Grafana dashboard queries is one the binaries really export.
//!
//! The queries are read out of `deploy/grafana/dashboards/*.json` (the `expr` of each panel
//! target and the `query` of each template variable), the metric names are taken out of the
//! PromQL, and each must appear as a sample in a live `/metrics` scrape of a real coordinator
//! and a real worker while they carry out the example run of `deploy/`. Names of the
//! `cgps_worker_` family must come from the worker, every other from the coordinator.
//!
//! Per-run gauges (`cgps_run_cost_q{run=..}` and friends) have no sample before a run exists,
//! and histograms none before their first observation, so the metrics are scraped over the
//! whole life of the run, not once.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cgps_testkit::procs::{Proc, cgps_bin, free_port, http_get, repo};

// ------------------------------------------------------------------------------------------
// The dashboard's queries
// ------------------------------------------------------------------------------------------

/// The JSON string literal starting at `text[start..]` (which must begin with `"`), decoded.
fn json_string_at(text: &str, start: usize) -> String {
    let mut chars = text[start..].chars();
    assert_eq!(chars.next(), Some('"'), "no string at byte {start}");
    let mut out = String::new();
    while let Some(c) = chars.next() {
        match c {
            '"' => return out,
            '\\' => match chars.next() {
                Some('n') => out.push('\n'),
                Some('t') => out.push('\t'),
                Some('u') => {
                    let hex: String = chars.by_ref().take(4).collect();
                    let code = u32::from_str_radix(&hex, 16).expect("a \\u escape");
                    out.push(char::from_u32(code).unwrap_or('\u{fffd}'));
                }
                Some(other) => out.push(other),
                None => break,
            },
            c => out.push(c),
        }
    }
    panic!("unterminated JSON string at byte {start}");
}

/// Every string value of `"key": "..."` in a JSON text.
fn string_values(text: &str, key: &str) -> Vec<String> {
    let needle = format!("\"{key}\"");
    let mut values = Vec::new();
    let mut from = 0;
    while let Some(at) = text[from..].find(&needle) {
        let after_key = from + at + needle.len();
        let rest = &text[after_key..];
        let colon = rest.len() - rest.trim_start().len();
        from = after_key;
        if !rest[colon..].starts_with(':') {
            continue;
        }
        let value = &rest[colon + 1..];
        let start = after_key + colon + 1 + (value.len() - value.trim_start().len());
        if text[start..].starts_with('"') {
            values.push(json_string_at(text, start));
        }
    }
    values
}

/// The metric names a PromQL expression reads: identifiers of the `cgps_` namespace (the
/// functions, aggregations, label names and durations around them are not metrics).
fn metric_names(promql: &str) -> BTreeSet<String> {
    let mut names = BTreeSet::new();
    let mut current = String::new();
    let mut in_string = false;
    for c in promql.chars().chain(std::iter::once(' ')) {
        if c == '"' {
            in_string = !in_string;
        }
        if !in_string && (c.is_ascii_alphanumeric() || c == '_' || c == ':') {
            current.push(c);
            continue;
        }
        if current.starts_with("cgps_") {
            names.insert(current.clone());
        }
        current.clear();
    }
    names
}

/// (metric name, the query that reads it) for every dashboard under deploy/grafana/dashboards.
fn dashboard_metrics() -> BTreeSet<(String, String)> {
    let dir = repo().join("deploy/grafana/dashboards");
    let mut found = BTreeSet::new();
    let entries = std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    for entry in entries {
        let path = entry.expect("a directory entry").path();
        if path.extension().is_none_or(|e| e != "json") {
            continue;
        }
        let text = std::fs::read_to_string(&path).expect("reading a dashboard");
        let queries: Vec<String> =
            string_values(&text, "expr").into_iter().chain(string_values(&text, "query")).collect();
        assert!(!queries.is_empty(), "{} has no PromQL queries", path.display());
        for query in queries {
            for name in metric_names(&query) {
                found.insert((name, query.clone()));
            }
        }
    }
    found
}

// ------------------------------------------------------------------------------------------
// Live processes
// ------------------------------------------------------------------------------------------

/// `cgps args...` with a clean environment but for `env`, its output in `dir/name.log`.
fn start(name: &str, args: &[String], env: &[(&str, &str)], dir: &Path) -> Proc {
    let mut cmd = Command::new(cgps_bin());
    cmd.args(args).env_clear().env("PATH", "/usr/bin:/bin").envs(env.iter().copied());
    Proc::spawn(name, &mut cmd, &dir.join(format!("{name}.log")))
}

/// The sample names of one scrape (HTTP/1.0, so the body is close-delimited).
fn scrape(port: u16) -> Option<BTreeSet<String>> {
    let (status, body) = http_get(port, "/metrics").ok()?;
    if !status.contains(" 200") {
        return None;
    }
    let names = body
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .filter_map(|l| l.split(['{', ' ']).next())
        .map(str::to_string)
        .collect();
    Some(names)
}

fn wait_healthy(process: &mut Proc, grpc_port: u16) {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        process.assert_alive();
        let status = Command::new(cgps_bin())
            .args(["health", &format!("127.0.0.1:{grpc_port}")])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .expect("running cgps health");
        if status.success() {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "{} never became healthy:\n{}",
            process.name,
            process.log_text()
        );
        std::thread::sleep(Duration::from_millis(250));
    }
}

#[test]
fn dashboard_queries_only_metrics_the_binaries_export() {
    let wanted = dashboard_metrics();
    let names: BTreeSet<&str> = wanted.iter().map(|(n, _)| n.as_str()).collect();
    // The panels the deployment promises: cost of q and of the policy, KL, λ, job durations,
    // retries, workers alive and the policy-fit time.
    for required in [
        "cgps_run_cost_q",
        "cgps_run_cost_policy",
        "cgps_run_kl",
        "cgps_run_lambda_mean",
        "cgps_job_duration_seconds_bucket",
        "cgps_jobs_retried_total",
        "cgps_workers_alive",
        "cgps_policy_fit_seconds_bucket",
    ] {
        assert!(names.contains(required), "the dashboard has no panel on {required}");
    }

    let scratch = tempfile::Builder::new()
        .prefix("cgps-dashboard-")
        .tempdir()
        .expect("creating a scratch directory");
    let data_dir = scratch.path().join("data");
    let token = "dashboard-metrics-test-token";
    let env = [("CGPS_AUTH_TOKEN", token), ("RUST_LOG", "warn")];
    let (c_grpc, c_metrics, w_grpc, w_metrics) =
        (free_port(), free_port(), free_port(), free_port());
    let addr = |p: u16| format!("127.0.0.1:{p}");
    let coordinator_url = format!("http://{}", addr(c_grpc));

    let mut coordinator = start(
        "coordinator",
        &[
            "coordinator".into(),
            "--listen".into(),
            addr(c_grpc),
            "--metrics-listen".into(),
            addr(c_metrics),
            "--data-dir".into(),
            data_dir.display().to_string(),
        ],
        &env,
        scratch.path(),
    );
    wait_healthy(&mut coordinator, c_grpc);
    let mut worker = start(
        "worker",
        &[
            "worker".into(),
            "--coordinator".into(),
            coordinator_url.clone(),
            "--listen".into(),
            addr(w_grpc),
            "--advertise".into(),
            format!("http://{}", addr(w_grpc)),
            "--metrics-listen".into(),
            addr(w_metrics),
        ],
        &env,
        scratch.path(),
    );
    wait_healthy(&mut worker, w_grpc);

    let run_config = repo().join("deploy/k8s/components/submit-example/run.toml");
    let mut submit = start(
        "submit",
        &[
            "submit".into(),
            run_config.display().to_string(),
            "--coordinator".into(),
            coordinator_url,
            "--wait".into(),
        ],
        &env,
        scratch.path(),
    );

    let mut from_coordinator = BTreeSet::new();
    let mut from_worker = BTreeSet::new();
    let deadline = Instant::now() + Duration::from_secs(600);
    let succeeded = loop {
        from_coordinator.extend(scrape(c_metrics).unwrap_or_default());
        from_worker.extend(scrape(w_metrics).unwrap_or_default());
        if let Some(ok) = submit.finished() {
            break ok;
        }
        coordinator.assert_alive();
        worker.assert_alive();
        assert!(Instant::now() < deadline, "the example run did not finish in time");
        std::thread::sleep(Duration::from_millis(200));
    };
    assert!(
        succeeded,
        "submit --wait failed:\n{}\n--- coordinator:\n{}\n--- worker:\n{}",
        submit.log_text(),
        coordinator.log_text(),
        worker.log_text()
    );
    // One last look after the end, for whatever the final iteration set.
    from_coordinator.extend(scrape(c_metrics).expect("a final coordinator scrape"));
    from_worker.extend(scrape(w_metrics).expect("a final worker scrape"));

    let mut missing = Vec::new();
    for (name, query) in &wanted {
        let (source, scraped) = if name.starts_with("cgps_worker_") {
            ("worker", &from_worker)
        } else {
            ("coordinator", &from_coordinator)
        };
        if !scraped.contains(name) {
            missing.push(format!("{name} (not exported by the {source}; queried by `{query}`)"));
        }
    }
    assert!(
        missing.is_empty(),
        "the dashboard queries metrics nobody exports:\n  {}\ncoordinator exports: {from_coordinator:?}\nworker exports: {from_worker:?}",
        missing.join("\n  ")
    );
}

#[test]
fn promql_metric_names_are_read_correctly() {
    let q = r#"histogram_quantile(0.9, sum by (le) (rate(cgps_job_duration_seconds_bucket{run=~"cgps_x"}[5m]))) / cgps_workers_alive"#;
    let names: Vec<String> = metric_names(q).into_iter().collect();
    assert_eq!(names, vec!["cgps_job_duration_seconds_bucket", "cgps_workers_alive"]);
    let json = r#"{"expr": "rate(cgps_a_total[1m])", "x": {"expr" : "cgps_b\"c\""}, "query": 3}"#;
    assert_eq!(string_values(json, "expr"), vec!["rate(cgps_a_total[1m])", "cgps_b\"c\""]);
    assert!(string_values(json, "query").is_empty());
}
