//! A test certificate authority: a CA and the loopback certificates it signs, as PEM files.

use std::path::{Path, PathBuf};

use rcgen::{BasicConstraints, CertificateParams, IsCa, Issuer, KeyPair};

/// A CA whose certificate is written to `ca` in a scratch directory.
pub struct TestCa {
    issuer: Issuer<'static, KeyPair>,
    dir: PathBuf,
    /// The CA certificate (PEM), what a peer trusts.
    pub ca: PathBuf,
}

impl TestCa {
    /// A fresh CA, its certificate written to `dir/ca.pem`.
    pub fn new(dir: &Path) -> Self {
        let key = KeyPair::generate().expect("CA key");
        let mut params = CertificateParams::new(Vec::<String>::new()).expect("CA params");
        params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        let cert = params.self_signed(&key).expect("CA cert");
        let ca = dir.join("ca.pem");
        std::fs::write(&ca, cert.pem()).expect("writing the CA certificate");
        Self { issuer: Issuer::new(params, key), dir: dir.to_path_buf(), ca }
    }

    /// A certificate for `localhost` and `127.0.0.1` signed by the CA, written to
    /// `dir/NAME.pem` with its key in `dir/NAME.key`: (certificate, key).
    pub fn leaf(&self, name: &str) -> (PathBuf, PathBuf) {
        let key = KeyPair::generate().expect("key");
        let cert = CertificateParams::new(vec!["localhost".to_string(), "127.0.0.1".to_string()])
            .expect("params")
            .signed_by(&key, &self.issuer)
            .expect("cert");
        let (c, k) = (self.dir.join(format!("{name}.pem")), self.dir.join(format!("{name}.key")));
        std::fs::write(&c, cert.pem()).expect("writing a certificate");
        std::fs::write(&k, key.serialize_pem()).expect("writing a key");
        (c, k)
    }
}
