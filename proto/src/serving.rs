//! What every cgps server shares: health and reflection services, TLS material, and the
//! Prometheus `/metrics` endpoint.

use std::future::Future;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio_rustls::TlsAcceptor;
use tokio_rustls::server::TlsStream;
use tonic::transport::{Certificate, ClientTlsConfig, Identity};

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
    /// Loads the files into a TLS acceptor that offers HTTP/2 (and, with a client CA, requires
    /// a client certificate that chains to it).
    pub fn acceptor(&self) -> std::io::Result<TlsAcceptor> {
        use tokio_rustls::rustls::pki_types::pem::PemObject as _;
        use tokio_rustls::rustls::pki_types::{CertificateDer, PrivateKeyDer};
        use tokio_rustls::rustls::server::WebPkiClientVerifier;
        use tokio_rustls::rustls::{RootCertStore, ServerConfig};
        let invalid = |path: &Path, what: &str, e: &dyn std::fmt::Display| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("{}: {what}: {e}", path.display()),
            )
        };
        let certs = |path: &Path| {
            CertificateDer::pem_slice_iter(&read(path)?)
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| invalid(path, "not a PEM certificate", &e))
        };
        let chain = certs(&self.cert)?;
        let key = PrivateKeyDer::from_pem_slice(&read(&self.key)?)
            .map_err(|e| invalid(&self.key, "not a PEM private key", &e))?;
        let builder = ServerConfig::builder();
        let builder = match &self.client_ca {
            None => builder.with_no_client_auth(),
            Some(ca) => {
                let mut roots = RootCertStore::empty();
                for cert in certs(ca)? {
                    roots.add(cert).map_err(|e| invalid(ca, "not a usable CA", &e))?;
                }
                let verifier = WebPkiClientVerifier::builder(roots.into())
                    .build()
                    .map_err(|e| invalid(ca, "not a usable CA", &e))?;
                builder.with_client_cert_verifier(verifier)
            }
        };
        let mut config = builder
            .with_single_cert(chain, key)
            .map_err(|e| invalid(&self.cert, "certificate and key do not fit", &e))?;
        config.alpn_protocols = vec![b"h2".to_vec()];
        Ok(TlsAcceptor::from(Arc::new(config)))
    }
}

/// How long a client may take to finish its TLS handshake.
const HANDSHAKE_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// The TLS connections to `listener`, for `serve_with_incoming_shutdown`. Each handshake runs
/// on its own task, so a slow client holds up no other. A failed one is logged at `warn` with
/// the peer's address and the reason (a client that does not trust the certificate, presents
/// none where one is required, or speaks plaintext): the operator of a worker that never joins
/// sees why on this side too.
pub fn tls_incoming(
    listener: TcpListener,
    acceptor: TlsAcceptor,
) -> tokio_stream::wrappers::ReceiverStream<std::io::Result<TlsStream<TcpStream>>> {
    let (tx, rx) = tokio::sync::mpsc::channel(64);
    tokio::spawn(async move {
        loop {
            let (tcp, peer) = tokio::select! {
                () = tx.closed() => return,
                accepted = listener.accept() => match accepted {
                    Ok(a) => a,
                    Err(e) => {
                        // Out of file descriptors and the like: wait rather than spin.
                        tracing::warn!(error = %e, "accepting a connection failed");
                        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
                        continue;
                    }
                },
            };
            let _ = tcp.set_nodelay(true);
            let (acceptor, tx) = (acceptor.clone(), tx.clone());
            tokio::spawn(async move {
                match tokio::time::timeout(HANDSHAKE_TIMEOUT, acceptor.accept(tcp)).await {
                    Ok(Ok(tls)) => {
                        let _ = tx.send(Ok(tls)).await;
                    }
                    Ok(Err(e)) => {
                        tracing::warn!(%peer, error = %e, "TLS handshake failed");
                    }
                    Err(_) => tracing::warn!(
                        %peer,
                        timeout_seconds = HANDSHAKE_TIMEOUT.as_secs(),
                        "TLS handshake not finished in time"
                    ),
                }
            });
        }
    });
    tokio_stream::wrappers::ReceiverStream::new(rx)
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

/// Serves `router` on `listener` (over TLS with `tls`, through [`tls_incoming`]) until
/// `stopping` and then at most `grace` longer (see [`serve_with_grace`]).
pub async fn serve_router(
    router: tonic::transport::server::Router,
    listener: TcpListener,
    tls: Option<TlsAcceptor>,
    stopping: impl Future<Output = ()> + Send + 'static,
    grace: std::time::Duration,
) -> Result<(), tonic::transport::Error> {
    serve_with_grace(stopping, grace, move |signal| async move {
        match tls {
            Some(acceptor) => {
                router.serve_with_incoming_shutdown(tls_incoming(listener, acceptor), signal).await
            }
            None => {
                let incoming = tokio_stream::wrappers::TcpListenerStream::new(listener);
                router.serve_with_incoming_shutdown(incoming, signal).await
            }
        }
    })
    .await
}

/// Runs a server built by `serve` around a shutdown signal, until it ends or until `grace`
/// after `stopping` fired, whichever comes first; returning drops the connections still open.
///
/// A graceful shutdown waits for every request in flight, and some never end on their own: a
/// client's watch stream, or a response to a peer that vanished (its connection half-open
/// after a network cut). Without the bound, a stopped process waits for its supervisor's kill.
async fn serve_with_grace<F, E>(
    stopping: impl Future<Output = ()> + Send + 'static,
    grace: std::time::Duration,
    serve: impl FnOnce(std::pin::Pin<Box<dyn Future<Output = ()> + Send>>) -> F,
) -> Result<(), E>
where
    F: Future<Output = Result<(), E>>,
{
    let (fired_tx, mut fired) = tokio::sync::watch::channel(false);
    let served = serve(Box::pin(async move {
        stopping.await;
        let _ = fired_tx.send(true);
    }));
    tokio::pin!(served);
    let overdue = async move {
        // The sender goes only with the server's own end, which the other branch takes.
        if fired.wait_for(|f| *f).await.is_err() {
            std::future::pending::<()>().await;
        }
        tokio::time::sleep(grace).await;
    };
    tokio::select! {
        result = &mut served => result,
        () = overdue => {
            tracing::warn!(
                grace_seconds = grace.as_secs_f64(),
                "requests still open after the shutdown grace period; closing their connections"
            );
            Ok(())
        }
    }
}
