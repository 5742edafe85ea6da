//! Real processes on loopback: the `cgps` binary, free ports, children killed on drop whose
//! output goes to a log file, commands run under a time limit, and a plain HTTP GET.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The `cgps` binary: `$CGPS_BIN`, or the one built next to the running test
/// (`target/<profile>/cgps`). `cargo test` at the workspace root builds it, because the `cgps`
/// package has integration tests of its own; when it is missing (a single package's tests) it
/// is built with the cargo that runs the tests. Looked up once per test process.
pub fn cgps_bin() -> PathBuf {
    static BIN: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BIN.get_or_init(|| {
        if let Some(bin) = std::env::var_os("CGPS_BIN") {
            return PathBuf::from(bin);
        }
        let exe = std::env::current_exe().expect("test executable path");
        let dir = exe.parent().and_then(|d| d.parent()).expect("target/<profile>");
        let bin = dir.join(format!("cgps{}", std::env::consts::EXE_SUFFIX));
        if !bin.exists() {
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let status = Command::new(cargo)
                .args(["build", "--release", "-p", "cgps", "--locked"])
                .current_dir(repo())
                .status()
                .expect("running cargo build for the cgps binary");
            assert!(status.success(), "cargo build --release -p cgps failed");
        }
        assert!(bin.exists(), "no cgps binary at {}", bin.display());
        bin
    })
    .clone()
}

/// The workspace root (this crate lives in `testkit/`).
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("testkit/ has a parent").to_path_buf()
}

/// A port free on 127.0.0.1 right now, for a process that is told its address on the command
/// line (and keeps it across a restart).
///
/// Ports are taken below the kernel's ephemeral range (`ip_local_port_range`), never from it:
/// a port from `bind(127.0.0.1:0)` is released before the child binds it, and in that window
/// the kernel may hand the same number to any outgoing connection as its source port. Below
/// the range only another listener can take it, and each candidate is checked by binding it.
/// A process never hands out the same port twice; the start differs per test process.
pub fn free_port() -> u16 {
    use std::sync::Mutex;
    static NEXT: Mutex<Option<u32>> = Mutex::new(None);
    let low = ephemeral_low().max(12_000);
    let (base, span) = (10_000u32, u32::from(low) - 10_000);
    let mut next = NEXT.lock().unwrap_or_else(|e| e.into_inner());
    let mut offset = next.unwrap_or_else(|| std::process::id().wrapping_mul(7919) % span);
    for _ in 0..span {
        let port = (base + offset % span) as u16;
        offset = (offset + 1) % span;
        if TcpListener::bind(("127.0.0.1", port)).is_ok() {
            *next = Some(offset);
            return port;
        }
    }
    panic!("no free port on 127.0.0.1 in {base}..{low}");
}

/// The first port of the kernel's ephemeral range (32768 when it cannot be read).
fn ephemeral_low() -> u16 {
    std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|w| w.parse().ok()))
        .unwrap_or(32_768)
}

/// A child process killed (and reaped) when dropped; its stdout and stderr go to a log file.
pub struct Proc {
    /// The name in failure messages.
    pub name: String,
    child: Option<Child>,
    /// The log file.
    pub log: PathBuf,
}

impl Proc {
    /// Starts `cmd` with no stdin, its stdout and stderr written to a new file at `log`.
    pub fn spawn(name: &str, cmd: &mut Command, log: &Path) -> Self {
        let out = std::fs::File::create(log).expect("creating a log file");
        let err = out.try_clone().expect("cloning the log file handle");
        let child = cmd
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| panic!("starting {name} ({cmd:?}): {e}"));
        Self { name: name.into(), child: Some(child), log: log.to_path_buf() }
    }

    /// The process id (0 once it has been killed or has exited).
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map(|c| c.id()).unwrap_or(0)
    }

    /// Some(success) once the process has ended.
    pub fn finished(&mut self) -> Option<bool> {
        let child = self.child.as_mut()?;
        child.try_wait().expect("polling a child").map(|s| s.success())
    }

    /// Panics, with the log, if the process has exited.
    pub fn assert_alive(&mut self) {
        if let Some(child) = self.child.as_mut()
            && let Ok(Some(status)) = child.try_wait()
        {
            panic!("{} exited with {status}; its log:\n{}", self.name, self.log_text());
        }
    }

    /// SIGKILL, and reap.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// SIGTERM, then wait for the exit (SIGKILL after `timeout`); returns the exit code.
    pub fn terminate(&mut self, timeout: Duration) -> Option<i32> {
        let mut c = self.child.take()?;
        let _ = Command::new("kill").args(["-TERM", &c.id().to_string()]).status();
        let deadline = Instant::now() + timeout;
        loop {
            if let Ok(Some(status)) = c.try_wait() {
                return status.code();
            }
            if Instant::now() > deadline {
                let _ = c.kill();
                let _ = c.wait();
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits until a log line contains `needle`; returns the line.
    pub fn wait_log(&self, needle: &str, timeout: Duration) -> String {
        let deadline = Instant::now() + timeout;
        loop {
            if let Ok(f) = std::fs::File::open(&self.log) {
                for line in BufReader::new(f).lines().map_while(Result::ok) {
                    if line.contains(needle) {
                        return line;
                    }
                }
            }
            assert!(
                Instant::now() < deadline,
                "no log line with {needle:?} in {}:\n{}",
                self.log.display(),
                self.log_text()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// The whole log so far.
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Runs `cmd` to the end with no stdin, its output captured; kills it and panics, with what
/// it printed, after `limit`.
pub fn run_with_limit(cmd: &mut Command, limit: Duration) -> Output {
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("starting {cmd:?}: {e}"));
    let start = Instant::now();
    loop {
        match child.try_wait().expect("waiting for a child") {
            Some(_) => return child.wait_with_output().expect("collecting output"),
            None if start.elapsed() > limit => {
                let _ = child.kill();
                let out = child.wait_with_output().expect("collecting output");
                panic!(
                    "{cmd:?} ran longer than {limit:?}\nstdout:\n{}\nstderr:\n{}",
                    String::from_utf8_lossy(&out.stdout),
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            None => std::thread::sleep(Duration::from_millis(50)),
        }
    }
}

/// GET `path` from 127.0.0.1:`port` over HTTP/1.0 (so the body is close-delimited), with a
/// 10 s read timeout; returns (status line, body).
pub fn http_get(port: u16, path: &str) -> std::io::Result<(String, String)> {
    let mut stream = TcpStream::connect(("127.0.0.1", port))?;
    stream.set_read_timeout(Some(Duration::from_secs(10)))?;
    write!(stream, "GET {path} HTTP/1.0\r\nHost: 127.0.0.1:{port}\r\n\r\n")?;
    let mut response = String::new();
    stream.read_to_string(&mut response)?;
    let (head, body) = response.split_once("\r\n\r\n").unwrap_or((&response, ""));
    Ok((head.lines().next().unwrap_or("").to_string(), body.to_string()))
}
