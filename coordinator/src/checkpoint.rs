//! A run's checkpoint: one JSON file, `<data_dir>/runs/<run_id>/checkpoint.json`, rewritten
//! atomically after every iteration and every state change.
//!
//! Atomic means: write `checkpoint.json.tmp`, fsync it, rename it over `checkpoint.json`,
//! fsync the directory. A crash at any point leaves either the old or the new file, never a
//! torn one. Numbers round-trip bitwise (serde_json with `float_roundtrip`), so a resumed
//! run continues exactly where the checkpoint left it.

use std::fs::{self, File};
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use cgps_core::cgps::Cgps;
use serde::{Deserialize, Serialize};

use crate::error::CoordinatorError;
use crate::events::{RunEvent, RunState};

/// The checkpoint layout version; a file of another version is refused (and reported as
/// such at start). Version 2: the run state holds the shared run and the method's own state
/// apart (`cgps.run`, `cgps.method`).
pub const CHECKPOINT_VERSION: u32 = 2;

/// Everything needed to resume a run and to answer GetRun/WatchRun about it.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Checkpoint {
    /// [`CHECKPOINT_VERSION`].
    pub version: u32,
    /// The run's id.
    pub run_id: String,
    /// The resolved run config, TOML.
    pub config_toml: String,
    /// Submission time, ms since the Unix epoch.
    pub created_unix_ms: u64,
    /// The run's state when the checkpoint was written.
    pub state: RunState,
    /// The error of a failed run.
    pub error: String,
    /// Every event so far.
    pub events: Vec<RunEvent>,
    /// θ, Σπ, λ, every q_i, the iteration counter and the records; `None` while the run is
    /// still preparing its initial trajectories.
    pub cgps: Option<Cgps>,
}

/// The directory of a run's files.
pub fn run_dir(data_dir: &Path, run_id: &str) -> PathBuf {
    data_dir.join("runs").join(run_id)
}

fn err(path: &Path, e: impl std::fmt::Display) -> CoordinatorError {
    CoordinatorError::Checkpoint { path: path.display().to_string(), message: e.to_string() }
}

/// Writes `checkpoint` atomically (see the module docs). Blocking: call it on a blocking pool.
pub fn write(data_dir: &Path, checkpoint: &Checkpoint) -> Result<(), CoordinatorError> {
    let dir = run_dir(data_dir, &checkpoint.run_id);
    fs::create_dir_all(&dir).map_err(|e| err(&dir, e))?;
    let path = dir.join("checkpoint.json");
    let tmp = dir.join("checkpoint.json.tmp");
    {
        // Streamed through a buffer rather than serialized into memory first: a walker run's
        // checkpoint is tens of megabytes of JSON (every q_i), which would otherwise be the
        // largest single allocation of the coordinator.
        let mut f =
            BufWriter::with_capacity(1 << 20, File::create(&tmp).map_err(|e| err(&tmp, e))?);
        serde_json::to_writer(&mut f, checkpoint).map_err(|e| err(&tmp, e))?;
        let f = f.into_inner().map_err(|e| err(&tmp, e.into_error()))?;
        f.sync_all().map_err(|e| err(&tmp, e))?;
    }
    fs::rename(&tmp, &path).map_err(|e| err(&path, e))?;
    // The rename is durable only once the directory entry is.
    File::open(&dir).and_then(|d| d.sync_all()).map_err(|e| err(&dir, e))?;
    Ok(())
}

/// Reads one checkpoint file.
pub fn read(path: &Path) -> Result<Checkpoint, CoordinatorError> {
    let bytes = fs::read(path).map_err(|e| err(path, e))?;
    let c: Checkpoint = serde_json::from_slice(&bytes).map_err(|e| err(path, e))?;
    if c.version != CHECKPOINT_VERSION {
        return Err(err(
            path,
            format!("version {} (this build reads {CHECKPOINT_VERSION})", c.version),
        ));
    }
    Ok(c)
}

/// Every checkpoint under `data_dir`, with the files that could not be read.
pub fn read_all(data_dir: &Path) -> (Vec<Checkpoint>, Vec<CoordinatorError>) {
    let mut found = Vec::new();
    let mut errors = Vec::new();
    let Ok(entries) = fs::read_dir(data_dir.join("runs")) else { return (found, errors) };
    for entry in entries.flatten() {
        let path = entry.path().join("checkpoint.json");
        if path.exists() {
            match read(&path) {
                Ok(c) => found.push(c),
                Err(e) => errors.push(e),
            }
        }
    }
    found.sort_by_key(|c| c.created_unix_ms);
    (found, errors)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::{EventKind, RunEvent};

    fn checkpoint(run_id: &str) -> Checkpoint {
        Checkpoint {
            version: CHECKPOINT_VERSION,
            run_id: run_id.into(),
            config_toml: "[task]\n".into(),
            created_unix_ms: 7,
            state: RunState::Running,
            error: String::new(),
            events: vec![RunEvent {
                sequence: 0,
                unix_ms: 7,
                kind: EventKind::State { state: RunState::Pending, message: "submitted".into() },
            }],
            cgps: None,
        }
    }

    #[test]
    fn write_then_read_gives_the_same_checkpoint_and_leaves_no_temp_file() {
        let dir = tempfile::tempdir().expect("temp dir");
        write(dir.path(), &checkpoint("a")).expect("written");
        write(dir.path(), &Checkpoint { state: RunState::Succeeded, ..checkpoint("a") })
            .expect("rewritten");
        let back = read(&run_dir(dir.path(), "a").join("checkpoint.json")).expect("read");
        assert_eq!(back.state, RunState::Succeeded);
        assert_eq!(back.events, checkpoint("a").events);
        assert!(!run_dir(dir.path(), "a").join("checkpoint.json.tmp").exists());
    }

    #[test]
    fn torn_or_foreign_files_are_reported_not_loaded() {
        let dir = tempfile::tempdir().expect("temp dir");
        write(dir.path(), &checkpoint("good")).expect("written");
        let torn = run_dir(dir.path(), "torn");
        std::fs::create_dir_all(&torn).expect("dir");
        std::fs::write(torn.join("checkpoint.json"), b"{\"version\": 1, \"run_id\": ")
            .expect("write");
        let future = run_dir(dir.path(), "future");
        std::fs::create_dir_all(&future).expect("dir");
        let mut text = serde_json::to_value(checkpoint("future")).expect("json");
        text["version"] = serde_json::json!(CHECKPOINT_VERSION + 1);
        std::fs::write(future.join("checkpoint.json"), text.to_string()).expect("write");
        let (found, errors) = read_all(dir.path());
        assert_eq!(found.iter().map(|c| c.run_id.as_str()).collect::<Vec<_>>(), vec!["good"]);
        assert_eq!(errors.len(), 2);
        assert!(errors.iter().any(|e| e.to_string().contains("version")), "{errors:?}");
    }
}
