//! The dashboard's token: the same one as the gRPC API, compared in constant time by the
//! same [`ServerAuth`](cgps_proto::auth::ServerAuth). A script sends
//! `authorization: Bearer <token>`; a browser signs in once with the login form, which sets
//! an HTTP-only, same-site cookie, so page scripts never hold the token and another site
//! cannot make the browser send it (cancel is a POST).

use std::net::SocketAddr;

use axum::extract::{ConnectInfo, Form, Request, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::middleware::Next;
use axum::response::{Html, IntoResponse, Redirect, Response};
use serde::Deserialize;

use super::Dashboard;

/// The cookie that carries the token (hex, so that any token is a valid cookie value).
const COOKIE: &str = "cgps_token";

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(text: &str) -> Option<Vec<u8>> {
    if !text.len().is_multiple_of(2) {
        return None;
    }
    (0..text.len()).step_by(2).map(|i| u8::from_str_radix(text.get(i..i + 2)?, 16).ok()).collect()
}

/// The token the request's cookie carries, if any.
fn cookie_token(headers: &HeaderMap) -> Option<Vec<u8>> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .find_map(|pair| pair.trim().strip_prefix(COOKIE)?.strip_prefix('='))
        .and_then(unhex)
}

/// Whether the request carries the token, by bearer header or cookie.
fn authorized(dashboard: &Dashboard, headers: &HeaderMap) -> bool {
    if !dashboard.auth.required() {
        return true;
    }
    if let Some(bearer) = headers.get(header::AUTHORIZATION) {
        return dashboard.auth.accepts_bearer(bearer.as_bytes());
    }
    cookie_token(headers).is_some_and(|t| dashboard.auth.accepts(&t))
}

/// Refuses `/api/*` without the token (401, logged with the peer's address).
pub async fn require_token(
    State(dashboard): State<Dashboard>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    request: Request,
    next: Next,
) -> Response {
    if authorized(&dashboard, request.headers()) {
        return next.run(request).await;
    }
    tracing::warn!(%peer, path = %request.uri().path(), "refused a dashboard request: missing or wrong token");
    (
        StatusCode::UNAUTHORIZED,
        "missing or wrong token: sign in at /login or send authorization: Bearer <token>\n",
    )
        .into_response()
}

/// The login form's fields.
#[derive(Deserialize)]
pub struct Login {
    token: String,
}

fn login_html(message: &str) -> Html<String> {
    Html(format!(
        r#"<!doctype html><html lang="en"><head><meta charset="utf-8"><title>cgps · sign in</title>
<link rel="stylesheet" href="/assets/style.css"></head><body><main class="login">
<h1>cgps dashboard</h1><p>This coordinator needs its API token (the one given with
<code>--auth-token-file</code> or <code>CGPS_AUTH_TOKEN</code>).</p>
<p id="login-message" class="error">{message}</p>
<form method="post" action="/login"><label>Token <input id="token" name="token" type="password" autocomplete="current-password" autofocus></label>
<button id="sign-in" type="submit">Sign in</button></form></main></body></html>"#
    ))
}

/// The login form (straight to the runs when no token is needed).
pub async fn login_page(State(dashboard): State<Dashboard>) -> Response {
    if !dashboard.auth.required() {
        return Redirect::to("/").into_response();
    }
    login_html("").into_response()
}

/// Checks the form's token; sets the cookie and goes to the runs, or shows the form again
/// with 401.
pub async fn login(
    State(dashboard): State<Dashboard>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    Form(form): Form<Login>,
) -> Response {
    if !dashboard.auth.accepts(form.token.as_bytes()) {
        tracing::warn!(%peer, "refused a dashboard sign-in: wrong token");
        return (StatusCode::UNAUTHORIZED, login_html("Wrong token.")).into_response();
    }
    let cookie =
        format!("{COOKIE}={}; HttpOnly; SameSite=Strict; Path=/", hex(form.token.as_bytes()));
    ([(header::SET_COOKIE, cookie)], Redirect::to("/")).into_response()
}

/// Clears the cookie.
pub async fn logout() -> Response {
    let cookie = format!("{COOKIE}=; HttpOnly; SameSite=Strict; Path=/; Max-Age=0");
    ([(header::SET_COOKIE, cookie)], Redirect::to("/login")).into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cookie_round_trips_any_token_and_garbage_is_no_token() {
        let token = "s3 cret;=é";
        let mut headers = HeaderMap::new();
        let value = format!("other=1; {COOKIE}={}; x=y", hex(token.as_bytes()));
        headers.insert(header::COOKIE, value.parse().expect("header"));
        assert_eq!(cookie_token(&headers).as_deref(), Some(token.as_bytes()));
        for bad in ["cgps_token=abc", "cgps_token=zz", "cgps_tokenx=00", "other=00"] {
            let mut headers = HeaderMap::new();
            headers.insert(header::COOKIE, bad.parse().expect("header"));
            assert_eq!(cookie_token(&headers), None, "{bad}");
        }
    }
}
