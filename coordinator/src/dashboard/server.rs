//! [`Dashboard`]: the routes, the state its handlers read, and the HTTP server.

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;

use axum::Router;
use axum::middleware;
use axum::routing::{get, post};
use cgps_proto::auth::ServerAuth;
use tokio::net::TcpListener;

use super::{access, api, assets, robot, stream};
use crate::metrics::Metrics;
use crate::registry::RunRegistry;
use crate::workers::WorkerPool;

/// What the dashboard's handlers read.
#[derive(Clone)]
pub struct Dashboard {
    pub(super) runs: Arc<RunRegistry>,
    pub(super) pool: Arc<WorkerPool>,
    pub(super) metrics: Arc<Metrics>,
    pub(super) auth: ServerAuth,
    pub(super) robot: Arc<robot::RobotCache>,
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
