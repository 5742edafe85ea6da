//! Bearer-token authentication: the server-side check and the client-side interceptor.
//!
//! The token is compared in constant time (`subtle`), so the time a rejection takes does not
//! reveal how many leading bytes of a guess were right. The health and reflection services are
//! not wrapped, so probes work without the token.

use std::sync::Arc;

use subtle::ConstantTimeEq;
use tonic::metadata::{Ascii, MetadataValue};
use tonic::service::Interceptor;
use tonic::{Request, Status};

/// Checks `authorization: Bearer <token>` on every request; with no token configured it lets
/// everything through.
#[derive(Clone, Default)]
pub struct ServerAuth {
    token: Option<Arc<[u8]>>,
}

impl ServerAuth {
    /// Requires `token` (or nothing when `None`).
    pub fn new(token: Option<&str>) -> Self {
        Self { token: token.map(|t| Arc::from(t.as_bytes())) }
    }

    /// Whether a token is required.
    pub fn required(&self) -> bool {
        self.token.is_some()
    }

    /// Whether `given` is the token, compared in constant time; anything is accepted when
    /// no token is configured. The HTTP dashboard checks its cookie and bearer header here too.
    pub fn accepts(&self, given: &[u8]) -> bool {
        self.token.as_ref().is_none_or(|expected| bool::from(given.ct_eq(expected)))
    }

    /// Whether an `authorization` header value is `Bearer <token>`.
    pub fn accepts_bearer(&self, header: &[u8]) -> bool {
        self.accepts(header.strip_prefix(b"Bearer ").unwrap_or(b""))
    }

    /// Checks a request's metadata.
    pub fn check<T>(&self, request: &Request<T>) -> Result<(), Status> {
        if !self.required() {
            return Ok(());
        }
        let Some(value) = request.metadata().get("authorization") else {
            return Err(Status::unauthenticated("missing authorization metadata (Bearer token)"));
        };
        if self.accepts_bearer(value.as_bytes()) {
            Ok(())
        } else {
            Err(Status::unauthenticated("wrong bearer token"))
        }
    }
}

impl Interceptor for ServerAuth {
    /// Checks the request; a refusal is logged with the peer's address, so that an operator
    /// can tell a misconfigured worker or client from one that never connected.
    fn call(&mut self, request: Request<()>) -> Result<Request<()>, Status> {
        if let Err(status) = self.check(&request) {
            let peer = request.remote_addr().map_or_else(|| "unknown".into(), |a| a.to_string());
            tracing::warn!(%peer, reason = status.message(), "refused a request: bad bearer token");
            return Err(status);
        }
        Ok(request)
    }
}

/// Adds the bearer token (if any) and the current span's W3C `traceparent` to every outgoing
/// request.
#[derive(Clone, Default)]
pub struct ClientAuth {
    header: Option<MetadataValue<Ascii>>,
}

impl ClientAuth {
    /// Sends `token` (or nothing when `None`). Fails when the token is not valid header text.
    pub fn new(token: Option<&str>) -> Result<Self, Status> {
        let header = match token {
            Some(t) => Some(
                format!("Bearer {t}")
                    .parse()
                    .map_err(|_| Status::invalid_argument("auth token: not valid header text"))?,
            ),
            None => None,
        };
        Ok(Self { header })
    }
}

impl Interceptor for ClientAuth {
    fn call(&mut self, mut request: Request<()>) -> Result<Request<()>, Status> {
        if let Some(h) = &self.header {
            request.metadata_mut().insert("authorization", h.clone());
        }
        crate::trace_context::inject(request.metadata_mut());
        Ok(request)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(auth: Option<&str>) -> Request<()> {
        let mut r = Request::new(());
        if let Some(a) = auth {
            r.metadata_mut().insert("authorization", a.parse().expect("ascii"));
        }
        r
    }

    #[test]
    fn token_is_required_and_must_match_exactly() {
        let auth = ServerAuth::new(Some("s3cret"));
        assert!(auth.check(&request(Some("Bearer s3cret"))).is_ok());
        for bad in
            [None, Some("Bearer s3cre"), Some("Bearer s3crett"), Some("s3cret"), Some("Bearer ")]
        {
            let e = auth.check(&request(bad)).expect_err("must be refused");
            assert_eq!(e.code(), tonic::Code::Unauthenticated, "{bad:?}");
        }
    }

    #[test]
    fn no_token_configured_lets_everything_through() {
        assert!(ServerAuth::new(None).check(&request(None)).is_ok());
    }
}
