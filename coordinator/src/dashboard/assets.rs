//! The page's files, embedded in the binary: no build step and nothing to install beside
//! the coordinator. Chart.js is the vendored release file (its licence beside it).

use axum::extract::Path;
use axum::http::{StatusCode, header};
use axum::response::{Html, IntoResponse, Response};

const INDEX: &str = include_str!("page/index.html");
const APP: &str = include_str!("page/app.js");
const STYLE: &str = include_str!("page/style.css");
const CHART: &str = include_str!("vendor/chart.min.js");
const CHART_LICENSE: &str = include_str!("vendor/LICENSE-chart.js.md");

/// `GET /`: the one page; its script routes between the views by the URL's fragment.
pub async fn index() -> Html<&'static str> {
    Html(INDEX)
}

/// `GET /assets/{file}`.
pub async fn file(Path(file): Path<String>) -> Response {
    let (body, content_type) = match file.as_str() {
        "app.js" => (APP, "text/javascript; charset=utf-8"),
        "style.css" => (STYLE, "text/css; charset=utf-8"),
        "chart.min.js" => (CHART, "text/javascript; charset=utf-8"),
        "LICENSE-chart.js.md" => (CHART_LICENSE, "text/plain; charset=utf-8"),
        _ => return not_found().await,
    };
    ([(header::CONTENT_TYPE, content_type), (header::CACHE_CONTROL, "no-cache")], body)
        .into_response()
}

/// Any other path.
pub async fn not_found() -> Response {
    (StatusCode::NOT_FOUND, "not found: the dashboard is at /, metrics at /metrics\n")
        .into_response()
}
