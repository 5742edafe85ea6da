//! The web dashboard in a real browser: headless Chromium, driven over WebDriver
//! (chromedriver, `fantoccini`), against a coordinator process with a token and two worker
//! processes training a small swimmer run.
//!
//! It checks that a wrong token is refused (the login form and a cancel without the token),
//! that the runs page lists the run, that the run page's plotted series gain points as
//! iterations finish, that the robot's animation has frames and its slider moves the robot,
//! that the workers page lists both workers, and that the cancel button cancels the run. It
//! saves a screenshot of each page under `target/tmp/dashboard/`.
//!
//! It also measures the page on a run of 500 iterations × 16 training conditions: that run's
//! checkpoint is written before the coordinator starts (its iteration records are made-up
//! numbers of a realistic shape; the coordinator loads it as it loads any checkpoint and
//! serves it through the same event stream), and the page's load time and redraw time are
//! printed and checked against loose bounds. docs/PERFORMANCE.md has the figures.
//!
//! Without /usr/bin/chromium or /usr/bin/chromedriver it writes `SKIPPED dashboard browser
//! test: ...` to stderr and ends; `.ci/run` installs both and sets `CGPS_REQUIRE_BROWSER=1`,
//! which makes their absence a failure.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use cgps_coordinator::checkpoint::{self, CHECKPOINT_VERSION, Checkpoint};
use cgps_coordinator::{EventKind, RunEvent, RunState};
use cgps_core::cgps::{IterationRecord, IterationTimings};
use cgps_core::duals::LambdaStats;
use cgps_proto::pb;
use cgps_testkit::procs::{Proc, free_port};
use cgps_testkit::services::{Coordinator, Worker};
use cgps_tests::clients::{self, get_run, submit, wait_workers};
use cgps_tests::config;
use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::{Value, json};

const TOKEN: &str = "dashboard-token-7c2e";
const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
const BIG_ITERATIONS: u64 = 500;
const BIG_CONDITIONS: usize = 16;

fn screenshots() -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dashboard");
    std::fs::create_dir_all(&dir).expect("screenshot dir");
    dir
}

async fn screenshot(browser: &Client, name: &str) {
    let png = browser.screenshot().await.expect("screenshot");
    let path = screenshots().join(format!("{name}.png"));
    std::fs::write(&path, png).expect("write screenshot");
    eprintln!("screenshot: {}", path.display());
}

/// Evaluates `script` (a function body; `return` gives the value) in the page.
async fn js(browser: &Client, script: &str) -> Value {
    browser.execute(script, vec![]).await.unwrap_or_else(|e| panic!("{script}: {e}"))
}

/// Polls `script` until it returns true, or fails with `what` after `timeout`.
async fn wait_true(browser: &Client, script: &str, timeout: Duration, what: &str) {
    let deadline = Instant::now() + timeout;
    loop {
        if js(browser, script).await == Value::Bool(true) {
            return;
        }
        assert!(Instant::now() < deadline, "{what} within {timeout:?} ({script})");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Opens a run page at `url` and waits until it has drawn the run's whole history.
async fn open_run(browser: &Client, url: &str) {
    browser.goto(url).await.unwrap_or_else(|e| panic!("open {url}: {e}"));
    let loaded = "return document.body.dataset.loaded === 'true'";
    wait_true(browser, loaded, Duration::from_secs(30), &format!("{url} loads")).await;
}

/// A swimmer config of `train` training and `test` held-out conditions and `iterations`
/// iterations, from the tiny test run.
fn swimmer(train: usize, test: usize, iterations: u64) -> String {
    let mut text = String::from("[task]\nhorizon = 30\n\n[task.robot]\nkind = \"swimmer\"\n\n");
    for i in 0..train {
        text +=
            &format!("[[task.train]]\ninitial = {{ seed = {}, position_std = 0.05 }}\n\n", i + 1);
    }
    for i in 0..test {
        text +=
            &format!("[[task.test]]\ninitial = {{ seed = {}, position_std = 0.05 }}\n\n", 100 + i);
    }
    text += &format!(
        "[cgps]\nseed = 7\niterations = {iterations}\nsamples_per_condition = 4\n\n[cgps.policy]\nhidden = [5]\n"
    );
    text
}

/// The checkpoint of a finished run of 500 iterations on 16 training and 4 held-out
/// conditions. Its records are made up: costs that fall and level off, KL that falls per
/// condition, λ that rises, with a little deterministic wiggle so the lines are not straight.
fn big_run_checkpoint() -> Checkpoint {
    let config = cgps_coordinator::RunConfig::parse(&swimmer(BIG_CONDITIONS, 4, BIG_ITERATIONS))
        .expect("config");
    let start = 1_700_000_000_000u64;
    let state = |sequence: u64, state: RunState, message: &str| RunEvent {
        sequence,
        unix_ms: start + sequence,
        kind: EventKind::State { state, message: message.into() },
    };
    let mut events =
        vec![state(0, RunState::Pending, "submitted"), state(1, RunState::Running, "started")];
    for k in 0..BIG_ITERATIONS {
        let t = k as f64;
        let wiggle = |i: usize| 1.0 + 0.05 * ((t * 0.37 + i as f64 * 1.7).sin());
        let decay = 1.0 + 20.0 * (-t / 60.0).exp();
        let per =
            |n: usize, base: f64| (0..n).map(|i| base * decay * wiggle(i)).collect::<Vec<_>>();
        let record = IterationRecord {
            iteration: k,
            cost_q: per(BIG_CONDITIONS, 40.0),
            cost_policy: per(BIG_CONDITIONS, 44.0),
            cost_policy_test: per(4, 48.0),
            kl: (0..BIG_CONDITIONS).map(|i| 0.5 * (-t / 80.0).exp() * wiggle(i) + 1e-3).collect(),
            lambda: LambdaStats { min: 0.0, mean: t / 50.0, max: 3.0 * t / 50.0 + 1.0 },
            cost_scale: 1.0,
            fit_loss: 10.0 * decay * wiggle(0),
            effective_sample_size: Vec::new(),
            timings: IterationTimings {
                traj_opt: 3.0,
                linearize: 1.5,
                sampling: 0.3,
                jobs_wall: 1.0 * wiggle(1),
                fit: 0.4,
                duals: 0.05,
                evaluate: 0.2,
                total: 1.8,
            },
        };
        let sequence = events.len() as u64;
        events.push(RunEvent {
            sequence,
            unix_ms: start + sequence,
            kind: EventKind::Iteration(record),
        });
    }
    let last = events.len() as u64;
    events.push(state(last, RunState::Succeeded, "all iterations done"));
    Checkpoint {
        version: CHECKPOINT_VERSION,
        run_id: "big".into(),
        config_toml: config.to_toml(),
        created_unix_ms: start,
        state: RunState::Succeeded,
        error: String::new(),
        events,
        cgps: None,
    }
}

/// chromedriver on a free port, and a headless Chromium session through it.
async fn browser(dir: &Path) -> (Proc, Client) {
    let port = free_port();
    let driver = Proc::spawn(
        "chromedriver",
        Command::new(CHROMEDRIVER).arg(format!("--port={port}")),
        &dir.join("chromedriver.log"),
    );
    let caps = json!({
        "goog:chromeOptions": {
            "binary": CHROMIUM,
            "args": ["--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu", "--window-size=1400,1500"],
        }
    });
    let caps = caps.as_object().expect("object").clone();
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let connector = hyper_util::client::legacy::connect::HttpConnector::new();
        match ClientBuilder::new(connector)
            .capabilities(caps.clone())
            .connect(&format!("http://127.0.0.1:{port}"))
            .await
        {
            Ok(client) => return (driver, client),
            Err(e) if Instant::now() < deadline => {
                let _ = e;
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            Err(e) => panic!("no WebDriver session from chromedriver: {e}"),
        }
    }
}

/// `POST path` without any token; returns the status line.
fn post_without_token(addr: &str, path: &str) -> String {
    use std::io::Read as _;
    let mut s = std::net::TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(10))).expect("timeout");
    let request = format!(
        "POST {path} HTTP/1.1\r\nHost: {addr}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
    );
    s.write_all(request.as_bytes()).expect("send");
    let mut response = String::new();
    let _ = s.read_to_string(&mut response);
    response.lines().next().unwrap_or("").to_string()
}

#[tokio::test(flavor = "multi_thread")]
async fn dashboard_in_a_real_browser_shows_runs_live_curves_the_robot_and_cancels() {
    for tool in [CHROMIUM, CHROMEDRIVER] {
        if !Path::new(tool).exists() {
            assert!(
                std::env::var_os("CGPS_REQUIRE_BROWSER").is_none_or(|v| v != "1"),
                "the browser is required (CGPS_REQUIRE_BROWSER=1) but {tool} is missing"
            );
            let mut err = std::io::stderr().lock();
            let _ = writeln!(
                err,
                "SKIPPED dashboard browser test: {tool} is missing (apt-get install chromium chromium-driver; .ci/run does)"
            );
            return;
        }
    }
    let dir = tempfile::tempdir().expect("temp dir");
    let data = dir.path().join("data");
    checkpoint::write(&data, &big_run_checkpoint()).expect("big run checkpoint");
    let token_file = dir.path().join("token");
    std::fs::write(&token_file, format!("{TOKEN}\n")).expect("token file");
    let token_arg = token_file.to_str().expect("utf-8");
    let coordinator =
        Coordinator::start(dir.path(), &data, free_port(), &["--auth-token-file", token_arg], &[]);
    let _workers: Vec<Worker> = (0..2)
        .map(|_| {
            Worker::start(dir.path(), &coordinator.url, 1, &["--auth-token-file", token_arg], &[])
        })
        .collect();
    wait_workers(&coordinator.metrics, 2.0, Duration::from_secs(20));
    let mut c = clients::coordinator(&coordinator.url, Some(TOKEN));
    // Long enough that it is still running when the test cancels it.
    let text = config("swimmer-tiny.toml").replace("iterations = 2", "iterations = 5000");
    assert!(text.contains("iterations = 5000"));
    submit(&mut c, "live", &text).await;
    let base = format!("http://{}", coordinator.metrics);

    let (mut driver, browser) = browser(dir.path()).await;

    // A wrong token: the form says so, and the API still refuses the page.
    browser.goto(&format!("{base}/")).await.expect("open");
    browser.wait().for_element(Locator::Css("#token")).await.expect("sent to the login form");
    browser
        .find(Locator::Css("#token"))
        .await
        .expect("field")
        .send_keys("wrong-token")
        .await
        .expect("type");
    browser.find(Locator::Css("#sign-in")).await.expect("button").click().await.expect("submit");
    let said = browser
        .find(Locator::Css("#login-message"))
        .await
        .expect("message")
        .text()
        .await
        .expect("text");
    assert_eq!(said, "Wrong token.");
    let status = js(&browser, "return fetch('/api/runs').then(r => r.status)").await;
    assert_eq!(status, json!(401), "no data without the token");
    screenshot(&browser, "login-wrong-token").await;
    // Without the token, cancel is refused and the run goes on.
    assert!(post_without_token(&coordinator.metrics, "/api/runs/live/cancel").contains("401"));
    let bearer = js(&browser, &format!("return fetch('/api/runs/live/cancel', {{method: 'POST', headers: {{authorization: 'Bearer {TOKEN}x'}}}}).then(r => r.status)")).await;
    assert_eq!(bearer, json!(401), "a wrong bearer token");
    assert_ne!(get_run(&mut c, "live").await.state(), pb::RunState::Cancelled);

    // The right token: the runs page lists both runs.
    browser
        .find(Locator::Css("#token"))
        .await
        .expect("field")
        .send_keys(TOKEN)
        .await
        .expect("type");
    browser.find(Locator::Css("#sign-in")).await.expect("button").click().await.expect("submit");
    wait_true(&browser, "return !!document.querySelector('#runs tr[data-run=\"live\"]') && !!document.querySelector('#runs tr[data-run=\"big\"]')", Duration::from_secs(10), "the runs page lists the live and the big run").await;
    // Wait for the live run's first iteration, so the page shows its costs.
    wait_true(
        &browser,
        "return fetch('/api/runs/live').then(r => r.json()).then(r => r.completed_iterations >= 1)",
        Duration::from_secs(60),
        "the live run finishes an iteration",
    )
    .await;
    tokio::time::sleep(Duration::from_millis(2500)).await; // the runs page refreshes every 2 s
    screenshot(&browser, "runs").await;

    // The run page: the plotted series gain points as iterations finish.
    open_run(&browser, &format!("{base}/#/run/live")).await;
    let points =
        "return Chart.getChart(document.getElementById('chart-cost')).data.datasets[0].data.length";
    let first = js(&browser, points).await.as_u64().expect("count");
    assert!(first >= 1);
    wait_true(
        &browser,
        &format!("{points} > {first} + 1"),
        Duration::from_secs(60),
        "the cost curve gains points",
    )
    .await;
    for chart in ["kl", "lambda", "fit", "time"] {
        let n = js(&browser, &format!("return Chart.getChart(document.getElementById('chart-{chart}')).data.datasets[0].data.length")).await;
        assert!(n.as_u64().expect("count") > first, "{chart} gains points too: {n}");
    }
    let kl_lines = js(
        &browser,
        "return Chart.getChart(document.getElementById('chart-kl')).data.datasets.length",
    )
    .await;
    assert_eq!(kl_lines, json!(2), "one KL line per training condition");
    wait_true(
        &browser,
        "return document.querySelectorAll('#jobs tr[data-condition]').length === 2",
        Duration::from_secs(5),
        "the jobs table has both conditions",
    )
    .await;
    // A job names its worker once it is sent (a job still queued shows "–").
    let jobs_on_workers = js(&browser, "return fetch('/api/workers').then(r => r.json()).then(ws => { const ids = ws.map(w => w.id); const named = [...document.querySelectorAll('#jobs tr[data-condition] td:nth-child(2)')].map(td => td.textContent).filter(w => w !== '–'); return named.length > 0 && named.every(w => ids.includes(w)); })").await;
    assert_eq!(jobs_on_workers, json!(true), "the jobs name registered workers");
    let latency = js(&browser, "return window.cgpsDashboard.latencies").await;
    let errors = js(&browser, "return window.cgpsDashboard.errors").await;
    assert_eq!(errors, json!([]), "no script errors");
    screenshot(&browser, "run").await;
    let latencies: Vec<f64> =
        latency.as_array().expect("list").iter().filter_map(Value::as_f64).collect();
    assert!(!latencies.is_empty(), "live iterations were drawn");

    // The robot: the animation has frames, and the slider moves the robot.
    browser.goto(&format!("{base}/#/run/live/robot")).await.expect("open the robot");
    wait_true(
        &browser,
        "return !!document.querySelector('.animation[data-split=\"train\"] svg')",
        Duration::from_secs(30),
        "the robot page renders",
    )
    .await;
    let frames = js(&browser, "return parseInt(document.querySelector('.animation[data-split=\"train\"]').dataset.frames)").await;
    assert!(frames.as_u64().expect("frames") > 10, "frames: {frames}");
    let at = |t: f64| {
        format!(
        "const s = document.querySelector('input.time[data-split=\"train\"]'); s.value = {t}; s.dispatchEvent(new Event('input'));
         const l = document.querySelector('.animation[data-split=\"train\"] svg .robot line'); return [l.x1.animVal.value, l.y1.animVal.value];"
    )
    };
    let early = js(&browser, &at(0.0)).await;
    let late = js(&browser, &at(0.25)).await;
    assert_ne!(early, late, "the slider moves the robot");
    assert!(
        js(&browser, "return document.querySelectorAll('.still svg').length").await.as_u64()
            >= Some(2),
        "a filmstrip per split"
    );
    screenshot(&browser, "robot").await;

    // The workers page.
    browser.goto(&format!("{base}/#/workers")).await.expect("open the workers");
    wait_true(
        &browser,
        "return document.querySelectorAll('#workers tr[data-worker]').length === 2",
        Duration::from_secs(10),
        "both workers listed",
    )
    .await;
    let done = js(&browser, "return [...document.querySelectorAll('#workers tr[data-worker] td:nth-child(6)')].map(td => parseInt(td.textContent)).reduce((a, b) => a + b, 0)").await;
    assert!(done.as_u64().expect("count") >= 4, "jobs done: {done}");
    screenshot(&browser, "workers").await;

    // The policy download and cancel.
    open_run(&browser, &format!("{base}/#/run/live")).await;
    let policy = js(&browser, "return fetch(document.getElementById('download-policy').href).then(r => r.json()).then(p => Object.keys(p))").await;
    assert!(policy.to_string().contains("format"), "a policy file: {policy}");
    browser.find(Locator::Css("#cancel")).await.expect("cancel").click().await.expect("click");
    wait_true(
        &browser,
        "return document.querySelector('#run-state .state').dataset.state === 'cancelled'",
        Duration::from_secs(15),
        "the run page shows the run cancelled",
    )
    .await;
    assert_eq!(get_run(&mut c, "live").await.state(), pb::RunState::Cancelled);
    wait_true(
        &browser,
        "return document.querySelectorAll('#jobs tr[data-condition]').length === 2 && !document.querySelector('#jobs [data-state=\"running\"], #jobs [data-state=\"queued\"]')",
        Duration::from_secs(5),
        "no job of the cancelled run shows as queued or running",
    )
    .await;
    screenshot(&browser, "run-cancelled").await;

    // The big run: load and redraw times. A query string makes it a fresh page load, so the
    // page's clock starts at navigation.
    open_run(&browser, &format!("{base}/?big#/run/big")).await;
    let stats = js(&browser, "const s = window.cgpsDashboard; return {loaded: s.loadedMs, redraws: s.redraws, points: s.points, events: s.events, errors: s.errors, kl: Chart.getChart(document.getElementById('chart-kl')).data.datasets.length}").await;
    assert_eq!(stats["points"], json!(BIG_ITERATIONS));
    assert_eq!(stats["kl"], json!(BIG_CONDITIONS));
    assert_eq!(stats["errors"], json!([]));
    let loaded = stats["loaded"].as_f64().expect("load time");
    let redraws: Vec<f64> = stats["redraws"]
        .as_array()
        .expect("list")
        .iter()
        .filter_map(|r| r["ms"].as_f64())
        .collect();
    let full = *redraws.last().expect("a redraw");
    // Forced redraws of the whole page at full size: what each live event costs.
    let forced = js(&browser, "const t = []; for (let i = 0; i < 5; i++) { const t0 = performance.now(); for (const id of ['cost','kl','lambda','fit','time']) Chart.getChart(document.getElementById('chart-' + id)).update('none'); t.push(performance.now() - t0); } return t").await;
    let forced: Vec<f64> =
        forced.as_array().expect("list").iter().filter_map(Value::as_f64).collect();
    screenshot(&browser, "run-big").await;
    let mut sorted = latencies.clone();
    sorted.sort_by(f64::total_cmp);
    let report = json!({
        "big_run": {"iterations": BIG_ITERATIONS, "conditions": BIG_CONDITIONS, "events": stats["events"],
                    "load_ms": loaded, "redraws_during_load": redraws.len(), "last_redraw_ms": full, "forced_redraws_ms": forced},
        "live_run": {"publish_to_drawn_ms_median": sorted.get(sorted.len() / 2), "publish_to_drawn_ms_max": sorted.last(), "samples": sorted.len()},
    });
    std::fs::write(
        screenshots().join("timings.json"),
        serde_json::to_string_pretty(&report).expect("json"),
    )
    .expect("timings");
    eprintln!("dashboard timings: {report}");
    // Loose bounds, far above what a laptop measures, that a page redrawing every point on
    // every event, or a stream that stalls, would still exceed.
    assert!(loaded < 10_000.0, "the big run's page loaded in {loaded} ms");
    assert!(forced.iter().all(|&ms| ms < 1000.0), "full redraws of the big run: {forced:?} ms");

    browser.close().await.expect("close the browser");
    driver.kill();
}
