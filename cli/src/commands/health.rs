//! `cgps health`: a grpc.health.v1 probe.

use std::process::ExitCode;
use std::time::Duration;

use tonic_health::pb::HealthCheckRequest;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::health_client::HealthClient;

/// Ask a server's grpc.health.v1 service for its status. Exit 0 when SERVING, 1 otherwise
/// (for Docker HEALTHCHECK and Kubernetes exec probes). The health service needs no token.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The server: HOST:PORT or a URL.
    pub addr: String,
    /// The service to ask about (empty: the whole server).
    #[arg(long, default_value = "")]
    pub service: String,
    /// Give up after this many seconds.
    #[arg(long, default_value_t = 3.0)]
    pub timeout: f64,
    /// The PEM CA to trust for an https:// server (its certificate's issuer).
    #[arg(long)]
    pub tls_ca: Option<std::path::PathBuf>,
    /// A PEM client certificate to present, for a server that requires one (mutual TLS).
    #[arg(long, requires_all = ["tls_key", "tls_ca"])]
    pub tls_cert: Option<std::path::PathBuf>,
    /// The PEM private key of --tls-cert.
    #[arg(long, requires = "tls_cert")]
    pub tls_key: Option<std::path::PathBuf>,
}

/// Probes once.
pub async fn run(args: Args) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.timeout.is_finite() && args.timeout > 0.0, "--timeout must be > 0");
    let timeout = Duration::from_secs_f64(args.timeout);
    let url =
        if args.addr.contains("://") { args.addr.clone() } else { format!("http://{}", args.addr) };
    let tls = match &args.tls_ca {
        Some(ca) => Some(
            cgps_proto::serving::client_tls_with_identity(
                ca,
                args.tls_cert.as_deref().zip(args.tls_key.as_deref()),
            )
            .map_err(|e| anyhow::anyhow!("reading the TLS files: {e}"))?,
        ),
        None => None,
    };
    anyhow::ensure!(
        tls.is_none() || url.starts_with("https://"),
        "--tls-ca needs an https:// URL, got {url}"
    );
    let check = async {
        let mut endpoint =
            tonic::transport::Endpoint::from_shared(url.clone())?.connect_timeout(timeout);
        if let Some(tls) = tls {
            endpoint = endpoint.tls_config(tls)?;
        }
        let channel = endpoint.connect().await?;
        let mut client = HealthClient::new(channel);
        let resp = client.check(HealthCheckRequest { service: args.service.clone() }).await?;
        anyhow::Ok(resp.into_inner().status())
    };
    match tokio::time::timeout(timeout, check).await {
        Ok(Ok(ServingStatus::Serving)) => {
            println!("SERVING");
            Ok(ExitCode::SUCCESS)
        }
        Ok(Ok(status)) => {
            println!("{}", status.as_str_name());
            Ok(ExitCode::from(1))
        }
        Ok(Err(e)) => {
            println!("UNREACHABLE: {e}");
            Ok(ExitCode::from(1))
        }
        Err(_) => {
            println!("TIMEOUT after {:?}", timeout);
            Ok(ExitCode::from(1))
        }
    }
}
