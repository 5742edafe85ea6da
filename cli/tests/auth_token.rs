//! An empty token never turns into "accept any empty bearer": a coordinator (and a worker or
//! client) given an empty or whitespace-only token file, or an empty `CGPS_AUTH_TOKEN`,
//! refuses to start and says why, before it binds a port. Serving without authentication is
//! an explicit `--no-auth`: a coordinator or worker with neither a token nor the flag, or with
//! both, refuses to start; with the flag it starts and warns.

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Runs cgps; one that is still running after 20 s (it accepted the token and is serving)
/// is killed and fails the test.
fn cgps(args: &[&str], token_var: Option<&str>) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_cgps"));
    command.args(args).env_remove("CGPS_AUTH_TOKEN").stdout(Stdio::piped()).stderr(Stdio::piped());
    if let Some(v) = token_var {
        command.env("CGPS_AUTH_TOKEN", v);
    }
    let mut child = command.spawn().expect("cgps runs");
    let start = Instant::now();
    while child.try_wait().expect("wait").is_none() {
        if start.elapsed() > Duration::from_secs(20) {
            let _ = child.kill();
            panic!("cgps {args:?} started with an empty token instead of refusing");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().expect("output")
}

/// `cgps coordinator` on ephemeral loopback ports with checkpoints in `data`, no auth flags.
fn coordinator(data: &str) -> Vec<&str> {
    let ports = ["--listen", "127.0.0.1:0", "--metrics-listen", "127.0.0.1:0"];
    [&["coordinator"][..], &ports, &["--data-dir", data]].concat()
}

fn refused(out: &Output, says: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "should refuse to start: {stderr}");
    assert!(stderr.contains(says), "should say {says:?}: {stderr}");
}

#[test]
fn empty_tokens_are_refused_at_start() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("auth-token");
    std::fs::create_dir_all(&dir).expect("scratch dir");
    let blank = dir.join("blank");
    std::fs::write(&blank, " \n\t\n").expect("token file");
    let blank = blank.to_str().expect("utf-8");
    let data = dir.join("data");
    let data = data.to_str().expect("utf-8");
    let with_file = [coordinator(data), vec!["--auth-token-file", blank]].concat();
    refused(&cgps(&with_file, None), "is empty (or only whitespace)");
    refused(&cgps(&coordinator(data), Some("")), "CGPS_AUTH_TOKEN is set but empty");
    refused(&cgps(&coordinator(data), Some("  \n")), "CGPS_AUTH_TOKEN is set but empty");
    let status = ["runs", "--coordinator", "http://127.0.0.1:9", "--auth-token-file", blank];
    refused(&cgps(&status, None), "is empty (or only whitespace)");
}

#[test]
fn serving_without_a_token_needs_no_auth_and_warns() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("no-auth");
    std::fs::create_dir_all(&dir).expect("scratch dir");
    let data = dir.join("data");
    let data = data.to_str().expect("utf-8");
    let coordinator = coordinator(data);
    refused(&cgps(&coordinator, None), "pass --no-auth to serve without authentication");
    let worker = [
        "worker",
        "--coordinator",
        "http://127.0.0.1:9",
        "--listen",
        "127.0.0.1:0",
        "--metrics-listen",
        "127.0.0.1:0",
    ];
    refused(&cgps(&worker, None), "pass --no-auth to serve without authentication");
    let both: Vec<&str> = coordinator.iter().copied().chain(["--no-auth"]).collect();
    refused(&cgps(&both, Some("a-token")), "were both given");

    // With --no-auth it serves, and says at start who can reach it.
    let mut child = Command::new(env!("CARGO_BIN_EXE_cgps"))
        .args(&both)
        .env_remove("CGPS_AUTH_TOKEN")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("cgps runs");
    let mut stderr = child.stderr.take().expect("stderr");
    let reader = std::thread::spawn(move || {
        use std::io::Read;
        let mut text = String::new();
        let mut buf = [0u8; 4096];
        while let Ok(n) = stderr.read(&mut buf) {
            if n == 0 {
                break;
            }
            text.push_str(&String::from_utf8_lossy(&buf[..n]));
            if text.contains("coordinator listening") {
                break;
            }
        }
        text
    });
    let deadline = Instant::now() + Duration::from_secs(20);
    while !reader.is_finished() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
    let text = reader.join().expect("reader");
    assert!(text.contains("serving without authentication (--no-auth)"), "{text}");
    assert!(text.contains("coordinator listening"), "it serves: {text}");
}
