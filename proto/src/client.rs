//! Client connections: lazily connected channels with timeouts, optional TLS, and the bearer
//! token and trace context on every call.

use std::time::Duration;

use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Channel, ClientTlsConfig, Endpoint};

use crate::auth::ClientAuth;
use crate::limits::{
    CONNECTION_WINDOW_BYTES, MAX_CLIENT_MESSAGE_BYTES, MAX_FRAME_BYTES, MAX_JOB_MESSAGE_BYTES,
    STREAM_WINDOW_BYTES,
};
use crate::pb;

/// A channel whose every request carries the token and `traceparent`.
pub type AuthChannel = InterceptedService<Channel, ClientAuth>;

/// Where and how to connect.
#[derive(Clone, Default)]
pub struct ClientOptions {
    /// TLS to use for `https://` URLs; `None` connects in plain text.
    pub tls: Option<ClientTlsConfig>,
    /// The bearer token to send.
    pub token: Option<String>,
}

/// A channel to `url` that connects on first use and reconnects after failures, so a client
/// created before its server starts (or while it restarts) works once the server is up.
pub fn lazy_channel(url: &str, options: &ClientOptions) -> Result<AuthChannel, String> {
    let mut endpoint = Endpoint::from_shared(url.to_string())
        .map_err(|e| format!("invalid URL {url}: {e}"))?
        .connect_timeout(Duration::from_secs(5))
        .tcp_nodelay(true)
        .initial_stream_window_size(STREAM_WINDOW_BYTES)
        .initial_connection_window_size(CONNECTION_WINDOW_BYTES)
        .max_frame_size(MAX_FRAME_BYTES)
        .http2_keep_alive_interval(Duration::from_secs(10))
        .keep_alive_timeout(Duration::from_secs(10))
        .keep_alive_while_idle(true);
    if let Some(tls) = &options.tls {
        endpoint = endpoint.tls_config(tls.clone()).map_err(|e| format!("TLS for {url}: {e}"))?;
    }
    let auth = ClientAuth::new(options.token.as_deref()).map_err(|s| s.message().to_string())?;
    Ok(InterceptedService::new(endpoint.connect_lazy(), auth))
}

/// A `Coordinator` client with the client-side message limits.
pub fn coordinator(channel: AuthChannel) -> pb::coordinator_client::CoordinatorClient<AuthChannel> {
    pb::coordinator_client::CoordinatorClient::new(channel)
        .max_decoding_message_size(MAX_JOB_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_CLIENT_MESSAGE_BYTES)
}

/// A `WorkerRegistry` client.
pub fn registry(
    channel: AuthChannel,
) -> pb::worker_registry_client::WorkerRegistryClient<AuthChannel> {
    pb::worker_registry_client::WorkerRegistryClient::new(channel)
}

/// A `Worker` client with the job message limits on both directions.
pub fn worker(channel: AuthChannel) -> pb::worker_client::WorkerClient<AuthChannel> {
    pb::worker_client::WorkerClient::new(channel)
        .max_decoding_message_size(MAX_JOB_MESSAGE_BYTES)
        .max_encoding_message_size(MAX_JOB_MESSAGE_BYTES)
}
