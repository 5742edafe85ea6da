//! The web dashboard on the coordinator's HTTP port, beside `/metrics`: the runs, one run's
//! curves updating live, its robot, the workers, cancel and policy download. The page's files
//! are embedded in the binary; its data comes from the same run handles as `GetRun` and
//! `WatchRun` (docs/service.md, "Dashboard", lists the endpoints).
//!
//! | file | what |
//! |---|---|
//! | `access.rs` | the token: bearer header or the HTTP-only cookie the login form sets |
//! | `api.rs` | the JSON endpoints, cancel and the policy download |
//! | `stream.rs` | a run's events as Server-Sent Events, history first, then live |
//! | `robot.rs` | the latest policy's renders, made once per policy and kept |
//! | `assets.rs` | the embedded page, script, style sheet and Chart.js |

mod access;
mod api;
mod assets;
mod robot;
mod stream;

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;

use axum::Router;
use axum::middleware;
use axum::routing::{get, post};
use cgps_proto::auth::ServerAuth;
use tokio::net::TcpListener;

use crate::metrics::Metrics;
use crate::registry::RunRegistry;
use crate::workers::WorkerPool;

/// What the dashboard's handlers read.
#[derive(Clone)]
pub struct Dashboard {
    runs: Arc<RunRegistry>,
    pool: Arc<WorkerPool>,
    metrics: Arc<Metrics>,
    auth: ServerAuth,
    robot: Arc<robot::RobotCache>,
}

impl Dashboard {
    /// The dashboard over the coordinator's runs and workers, behind `auth` (the gRPC API's
    /// token).
    pub fn new(
        runs: Arc<RunRegistry>,
        pool: Arc<WorkerPool>,
        metrics: Arc<Metrics>,
        auth: ServerAuth,
    ) -> Self {
        Self { runs, pool, metrics, auth, robot: Arc::default() }
    }

    /// Every route: the page and its files and `/metrics` open; `/api/*` behind the token.
    pub fn router(self) -> Router {
        let api = Router::new()
            .route("/api/runs", get(api::runs))
            .route("/api/runs/{id}", get(api::run))
            .route("/api/runs/{id}/events", get(stream::events))
            .route("/api/runs/{id}/jobs", get(api::jobs))
            .route("/api/runs/{id}/robot", get(robot::robot))
            .route("/api/runs/{id}/policy", get(api::policy))
            .route("/api/runs/{id}/cancel", post(api::cancel))
            .route("/api/workers", get(api::workers))
            .route("/api/session", get(api::session))
            .route("/logout", post(access::logout))
            .route_layer(middleware::from_fn_with_state(self.clone(), access::require_token));
        Router::new()
            .route("/", get(assets::index))
            .route("/assets/{file}", get(assets::file))
            .route("/login", get(access::login_page).post(access::login))
            .route("/metrics", get(api::metrics))
            .merge(api)
            .fallback(assets::not_found)
            .with_state(self)
    }
}

/// Serves the dashboard and `/metrics` on `listener` until `shutdown` resolves.
pub async fn serve(
    listener: TcpListener,
    dashboard: Dashboard,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let app = dashboard.router().into_make_service_with_connect_info::<SocketAddr>();
    axum::serve(listener, app).with_graceful_shutdown(shutdown).await
}
