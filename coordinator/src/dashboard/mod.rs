//! The web dashboard on the coordinator's HTTP port, beside `/metrics`: the runs, one run's
//! curves updating live, its robot, the workers, cancel and policy download. The page's files
//! are embedded in the binary; its data comes from the same run handles as `GetRun` and
//! `WatchRun` (docs/service.md, "Dashboard", lists the endpoints).
//!
//! | file | what |
//! |---|---|
//! | `server.rs` | [`Dashboard`]: the routes and what they read; [`serve`] |
//! | `access.rs` | the token: bearer header or the HTTP-only cookie the login form sets |
//! | `api.rs` | the JSON endpoints, cancel and the policy download |
//! | `stream.rs` | a run's events as Server-Sent Events, history first, then live |
//! | `robot.rs` | the latest policy's renders, made once per policy and kept |
//! | `assets.rs` | the embedded page, script, style sheet and Chart.js |

mod access;
mod api;
mod assets;
mod robot;
mod server;
mod stream;

pub use server::{Dashboard, serve};
