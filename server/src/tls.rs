//! HTTPS for the service: the certificate chain and private key named in
//! the settings, read once at start into a rustls server configuration
//! (aws-lc-rs provider, TLS 1.2 and 1.3, HTTP/2 and HTTP/1.1 by ALPN) that
//! `axum-server` serves with. A file that cannot be read or parsed, or a
//! key that does not match the certificate, stops the server before it
//! binds, naming the setting and the file.

use crate::config::{ConfigError, ServerConfig};
use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer};
use std::path::Path;
use std::sync::Arc;

/// The rustls configuration of `config`'s certificate and key; None when
/// neither is set (plain HTTP).
pub fn server_tls(config: &ServerConfig) -> Result<Option<Arc<rustls::ServerConfig>>, ConfigError> {
    if !config.tls_enabled() {
        return Ok(None);
    }
    let invalid = |key: &str, path: &Path, reason: String| ConfigError::Invalid {
        origin: "settings".into(),
        key: key.into(),
        value: path.display().to_string(),
        reason,
    };
    let cert_file = &config.tls_cert_file;
    let key_file = &config.tls_key_file;
    let certs: Vec<CertificateDer<'static>> = CertificateDer::pem_file_iter(cert_file)
        .and_then(|certs| certs.collect())
        .map_err(|e| invalid("tls_cert_file", cert_file, format!("cannot read: {e}")))?;
    if certs.is_empty() {
        return Err(invalid(
            "tls_cert_file",
            cert_file,
            "holds no certificate (expected PEM blocks BEGIN CERTIFICATE)".into(),
        ));
    }
    let key = PrivateKeyDer::from_pem_file(key_file).map_err(|e| {
        invalid(
            "tls_key_file",
            key_file,
            format!("cannot read a private key: {e}"),
        )
    })?;
    let provider = Arc::new(rustls::crypto::aws_lc_rs::default_provider());
    let mut tls = rustls::ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .and_then(|b| b.with_no_client_auth().with_single_cert(certs, key))
        .map_err(|e| {
            invalid(
                "tls_key_file",
                key_file,
                format!("does not serve with {}: {e}", cert_file.display()),
            )
        })?;
    tls.alpn_protocols = vec![b"h2".to_vec(), b"http/1.1".to_vec()];
    Ok(Some(Arc::new(tls)))
}
