//! Connecting to a coordinator from the command line.

use std::path::PathBuf;

use anyhow::Context;
use cgps_proto::client::{self, AuthChannel, ClientOptions};
use cgps_proto::pb::coordinator_client::CoordinatorClient;
use cgps_proto::serving;

/// Where the coordinator is and how to authenticate.
#[derive(clap::Args, Debug, Clone)]
pub struct CoordinatorArgs {
    /// The coordinator's gRPC URL.
    #[arg(long, env = "CGPS_COORDINATOR", default_value = "http://127.0.0.1:50051")]
    pub coordinator: String,
    /// A file holding the bearer token (else CGPS_AUTH_TOKEN, else no token).
    #[arg(long)]
    pub auth_token_file: Option<PathBuf>,
    /// The PEM CA to trust for an https:// coordinator URL.
    #[arg(long)]
    pub tls_ca: Option<PathBuf>,
    /// A PEM client certificate to present, for a coordinator that requires one
    /// (its --tls-client-ca).
    #[arg(long, requires_all = ["tls_key", "tls_ca"])]
    pub tls_cert: Option<PathBuf>,
    /// The PEM private key of --tls-cert.
    #[arg(long, requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
}

/// The token from `--auth-token-file`, else `CGPS_AUTH_TOKEN`, else none. Surrounding
/// whitespace (a trailing newline) is not part of the token. An empty token is an error
/// wherever it comes from: a coordinator given one would accept any request whose bearer is
/// empty, and an empty variable is more likely a failed `export` than a wish to run without
/// authentication (which `--no-auth` says on a server).
pub fn token(file: &Option<PathBuf>) -> anyhow::Result<Option<String>> {
    if let Some(path) = file {
        let t = std::fs::read_to_string(path)
            .with_context(|| format!("reading the token file {}", path.display()))?;
        let t = t.trim();
        anyhow::ensure!(
            !t.is_empty(),
            "the token file {} is empty (or only whitespace); write a token into it, or leave \
             --auth-token-file out (with --no-auth on a server) to run without authentication",
            path.display()
        );
        return Ok(Some(t.to_string()));
    }
    match std::env::var("CGPS_AUTH_TOKEN") {
        Ok(t) => {
            let t = t.trim();
            anyhow::ensure!(
                !t.is_empty(),
                "CGPS_AUTH_TOKEN is set but empty (or only whitespace); set a token, or unset \
                 the variable to run without authentication"
            );
            Ok(Some(t.to_string()))
        }
        Err(std::env::VarError::NotPresent) => Ok(None),
        Err(std::env::VarError::NotUnicode(_)) => {
            anyhow::bail!("CGPS_AUTH_TOKEN is not valid UTF-8")
        }
    }
}

/// The token a server (coordinator or worker) requires, from `--auth-token-file` or
/// `CGPS_AUTH_TOKEN`, with serving without one an explicit choice: exactly one of a token and
/// `--no-auth` must be given, so that a lost token file or an unset variable cannot turn
/// authentication off unnoticed. With `--no-auth` the server warns at start who can reach it.
pub fn server_token(
    file: &Option<PathBuf>,
    no_auth: bool,
    exposed: &str,
) -> anyhow::Result<Option<String>> {
    match (token(file)?, no_auth) {
        (Some(_), true) => anyhow::bail!(
            "--no-auth and a token (--auth-token-file or CGPS_AUTH_TOKEN) were both given; \
             choose one"
        ),
        (None, false) => anyhow::bail!(
            "no auth token: give --auth-token-file FILE (or set CGPS_AUTH_TOKEN), or pass \
             --no-auth to serve without authentication"
        ),
        (None, true) => {
            tracing::warn!("serving without authentication (--no-auth): {exposed}");
            Ok(None)
        }
        (token, false) => Ok(token),
    }
}

impl CoordinatorArgs {
    /// The client certificate and key, when given.
    fn identity(&self) -> Option<(&std::path::Path, &std::path::Path)> {
        self.tls_cert.as_deref().zip(self.tls_key.as_deref())
    }

    /// A client to the coordinator (connects on first use).
    pub fn client(&self) -> anyhow::Result<CoordinatorClient<AuthChannel>> {
        let options = ClientOptions {
            tls: match &self.tls_ca {
                Some(ca) => Some(serving::client_tls_with_identity(ca, self.identity())?),
                None => None,
            },
            token: token(&self.auth_token_file)?,
        };
        let channel =
            client::lazy_channel(&self.coordinator, &options).map_err(anyhow::Error::msg)?;
        Ok(client::coordinator(channel))
    }
}

/// A gRPC status as a one-line error, with its field violations.
pub fn status_error(what: &str, s: tonic::Status) -> anyhow::Error {
    let violations = cgps_proto::status::field_violations(&s);
    let mut msg = format!("{what}: {:?}: {}", s.code(), s.message());
    for (field, description) in violations {
        msg.push_str(&format!("\n  field {field}: {description}"));
    }
    anyhow::anyhow!(msg)
}
