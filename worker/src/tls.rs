//! Which servers a worker or the client CLI trusts over HTTPS. By default
//! the system's certificate roots (through the platform verifier); with a
//! CA file, that private CA's certificates and nothing else, so a server
//! whose certificate a team's own CA signed is verified without adding the
//! CA to every machine's store, and no public CA can stand in for it.
//! rustls with the aws-lc-rs provider, as on the server.

use anyhow::{bail, Context, Result};
use std::path::Path;

/// An HTTP client builder that verifies HTTPS servers against `ca_file`
/// (PEM, one or more certificates) when given, else the system's roots.
/// `what` names the setting in errors (`ca_file`, `--ca-file`).
pub fn client_builder(what: &str, ca_file: Option<&Path>) -> Result<reqwest::ClientBuilder> {
    let builder = reqwest::Client::builder();
    let Some(path) = ca_file.filter(|p| !p.as_os_str().is_empty()) else {
        return Ok(builder);
    };
    let pem = std::fs::read(path).with_context(|| format!("{what} {}", path.display()))?;
    let certs = reqwest::Certificate::from_pem_bundle(&pem)
        .with_context(|| format!("{what} {}: not PEM certificates", path.display()))?;
    if certs.is_empty() {
        bail!(
            "{what} {}: holds no certificate (expected PEM blocks BEGIN CERTIFICATE)",
            path.display()
        );
    }
    Ok(builder.tls_certs_only(certs))
}
