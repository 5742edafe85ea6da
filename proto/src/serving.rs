//! What every cgps server shares: health and reflection services, TLS material, and the
//! Prometheus `/metrics` endpoint.

use std::future::Future;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpListener;
use tonic::transport::{Certificate, ClientTlsConfig, Identity, ServerTlsConfig};

/// The server side of TLS: a certificate and key, and optionally a client CA (mTLS).
#[derive(Debug, Clone)]
pub struct ServerTlsFiles {
    /// PEM certificate chain.
    pub cert: PathBuf,
    /// PEM private key.
    pub key: PathBuf,
    /// PEM CA that client certificates must chain to; `None` accepts any client.
    pub client_ca: Option<PathBuf>,
}

fn read(path: &Path) -> std::io::Result<Vec<u8>> {
    std::fs::read(path)
        .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", path.display())))
}

impl ServerTlsFiles {
    /// Loads the files into a tonic server TLS config.
    pub fn load(&self) -> std::io::Result<ServerTlsConfig> {
        let identity = Identity::from_pem(read(&self.cert)?, read(&self.key)?);
        let mut tls = ServerTlsConfig::new().identity(identity);
        if let Some(ca) = &self.client_ca {
            tls = tls.client_ca_root(Certificate::from_pem(read(ca)?));
        }
        Ok(tls)
    }
}

/// A client TLS config trusting the PEM CA at `ca`.
pub fn client_tls(ca: &Path) -> std::io::Result<ClientTlsConfig> {
    Ok(ClientTlsConfig::new().ca_certificate(Certificate::from_pem(read(ca)?)))
}

/// [`client_tls`] that also presents a client certificate (`cert`, `key`: PEM), for a server
/// that requires one (mutual TLS, the coordinator's `--tls-client-ca`).
pub fn client_tls_with_identity(
    ca: &Path,
    identity: Option<(&Path, &Path)>,
) -> std::io::Result<ClientTlsConfig> {
    let tls = client_tls(ca)?;
    Ok(match identity {
        Some((cert, key)) => tls.identity(Identity::from_pem(read(cert)?, read(key)?)),
        None => tls,
    })
}

/// The grpc.health.v1 reporter and service; every server starts SERVING and turns
/// NOT_SERVING when it drains.
pub async fn health() -> (
    tonic_health::server::HealthReporter,
    tonic_health::pb::health_server::HealthServer<impl tonic_health::pb::health_server::Health>,
) {
    let (reporter, service) = tonic_health::server::health_reporter();
    reporter.set_service_status("", tonic_health::ServingStatus::Serving).await;
    (reporter, service)
}

/// Why a reflection service could not be built (a bad descriptor set).
pub use tonic_reflection::server::Error as ReflectionError;

/// The reflection services' own names, which [`reflection_v1`] and [`reflection_v1alpha`]
/// advertise besides a server's services.
const REFLECTION_SERVICES: [&str; 2] =
    ["grpc.reflection.v1.ServerReflection", "grpc.reflection.v1alpha.ServerReflection"];

/// A reflection builder over the descriptors of `cgps.v1` and grpc.health.v1 that advertises
/// only `services` (the ones the server really serves, so that a coordinator does not list
/// `cgps.v1.Worker`) and the reflection services.
fn reflection_builder(services: &[&str]) -> tonic_reflection::server::Builder<'static> {
    services.iter().chain(&REFLECTION_SERVICES).fold(
        tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(crate::pb::FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET),
        |b, name| b.with_service_name(*name),
    )
}

/// Server reflection, protocol v1, advertising `services`.
pub fn reflection_v1(
    services: &[&str],
) -> Result<
    tonic_reflection::server::v1::ServerReflectionServer<
        impl tonic_reflection::server::v1::ServerReflection,
    >,
    tonic_reflection::server::Error,
> {
    reflection_builder(services).build_v1()
}

/// Server reflection, protocol v1alpha, which many clients still speak (Python's
/// `grpcio-reflection` among them), advertising `services`.
pub fn reflection_v1alpha(
    services: &[&str],
) -> Result<
    tonic_reflection::server::v1alpha::ServerReflectionServer<
        impl tonic_reflection::server::v1alpha::ServerReflection,
    >,
    tonic_reflection::server::Error,
> {
    reflection_builder(services).build_v1alpha()
}

/// Serves `GET /metrics` (Prometheus text format 0.0.4) on `listener` until `shutdown`
/// resolves; `render` produces the body. Any other path is 404.
///
/// A hand-written HTTP/1.0-style responder (one request per connection) is enough for a
/// worker's scrape endpoint. The coordinator's HTTP port also serves the dashboard (long-lived
/// event streams, forms, cookies) and uses axum, already in the tree through tonic.
pub async fn serve_metrics(
    listener: TcpListener,
    render: Arc<dyn Fn() -> String + Send + Sync>,
    shutdown: impl Future<Output = ()>,
) {
    tokio::pin!(shutdown);
    loop {
        let accepted = tokio::select! {
            _ = &mut shutdown => return,
            a = listener.accept() => a,
        };
        let Ok((mut stream, _)) = accepted else { continue };
        let render = render.clone();
        tokio::spawn(async move {
            let mut buf = vec![0u8; 8192];
            let mut len = 0;
            // Read until the end of the request head; scrapers send small GETs.
            while len < buf.len() {
                match tokio::time::timeout(
                    std::time::Duration::from_secs(5),
                    stream.read(&mut buf[len..]),
                )
                .await
                {
                    Ok(Ok(0)) | Err(_) | Ok(Err(_)) => break,
                    Ok(Ok(n)) => len += n,
                }
                if buf[..len].windows(4).any(|w| w == b"\r\n\r\n") {
                    break;
                }
            }
            let head = String::from_utf8_lossy(&buf[..len]);
            let path = head.split_whitespace().nth(1).unwrap_or("");
            let (status, content_type, body) = if head.starts_with("GET ")
                && (path == "/metrics" || path.starts_with("/metrics?"))
            {
                ("200 OK", "text/plain; version=0.0.4; charset=utf-8", render())
            } else {
                ("404 Not Found", "text/plain", "not found: try /metrics\n".to_string())
            };
            let response = format!(
                "HTTP/1.1 {status}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                body.len()
            );
            let _ = stream.write_all(response.as_bytes()).await;
            let _ = stream.shutdown().await;
        });
    }
}

/// Binds a TCP listener, naming the address in the error.
pub async fn bind(addr: SocketAddr) -> std::io::Result<TcpListener> {
    TcpListener::bind(addr)
        .await
        .map_err(|e| std::io::Error::new(e.kind(), format!("cannot listen on {addr}: {e}")))
}
