//! HTTPS end to end on loopback, with certificates made inside the test by
//! a private CA: the real `ignition serve` speaks TLS, a worker and the
//! client CLI that trust the CA run a job through it, and every client
//! that should not trust the server refuses it (no CA given, another CA, a
//! certificate for another name); plain HTTP to the TLS port gets nothing;
//! a server with a bad certificate or key does not start.

use crate::support::*;
use ignition::client::ServiceClient;
use ignition_shared::protocol::{BuildInfo, JobStatus};
use rcgen::{BasicConstraints, CertificateParams, DnType, IsCa, Issuer, KeyPair, KeyUsagePurpose};
use std::path::{Path, PathBuf};
use std::process::Command;

/// A certificate authority made for one test.
struct Authority {
    issuer: Issuer<'static, KeyPair>,
    pem: String,
}

impl Authority {
    fn new(name: &str) -> Authority {
        let mut params = CertificateParams::new(Vec::<String>::new()).unwrap();
        params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        params.distinguished_name.push(DnType::CommonName, name);
        params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
        let key = KeyPair::generate().unwrap();
        let pem = params.self_signed(&key).unwrap().pem();
        Authority {
            issuer: Issuer::new(params, key),
            pem,
        }
    }

    /// A server certificate for `names` (DNS names or IP addresses) and its
    /// key, written as PEM files under `dir`: (certificate, key).
    fn issue(&self, dir: &Path, stem: &str, names: &[&str]) -> (PathBuf, PathBuf) {
        let mut params =
            CertificateParams::new(names.iter().map(|n| n.to_string()).collect::<Vec<_>>())
                .unwrap();
        params.distinguished_name.push(DnType::CommonName, names[0]);
        let key = KeyPair::generate().unwrap();
        let cert = params.signed_by(&key, &self.issuer).unwrap();
        let cert_file = dir.join(format!("{stem}.crt"));
        let key_file = dir.join(format!("{stem}.key"));
        std::fs::write(&cert_file, cert.pem()).unwrap();
        std::fs::write(&key_file, key.serialize_pem()).unwrap();
        (cert_file, key_file)
    }

    fn write(&self, dir: &Path, stem: &str) -> PathBuf {
        let path = dir.join(format!("{stem}.pem"));
        std::fs::write(&path, &self.pem).unwrap();
        path
    }
}

/// The error of a request through `client`, with its causes.
async fn refusal(client: &ServiceClient) -> String {
    match client.jobs(None, 1).await {
        Ok(_) => panic!("the request went through"),
        Err(e) => format!("{e:#}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn https_with_a_private_ca_runs_a_job_and_untrusted_servers_are_refused() {
    let pki = temp_dir("tls-pki");
    let ca = Authority::new("Ignition test CA");
    let ca_file = ca.write(&pki, "ca");
    let (cert, key) = ca.issue(&pki, "server", &["localhost", "127.0.0.1"]);

    // The real `ignition serve`, over HTTPS.
    let mut app = TestApp::spawn("tls", Launch::Process, |c| {
        c.tls_cert_file = cert.clone();
        c.tls_key_file = key.clone();
    })
    .await;
    assert!(app.url.starts_with("https://127.0.0.1:"), "{}", app.url);
    app.api = ApiClient::trusting(&app.url, Some(&ca_file));
    let build: BuildInfo = app.api.get_as("/v1/version").await.ok();
    assert!(!build.version.is_empty());

    // The client CLI trusting the CA submits; a worker trusting it runs the
    // job to the end; the CLI follows it there.
    let ca_arg = ca_file.display().to_string();
    let (ok, out, err) = cli(
        &app.url,
        &[
            "submit",
            "--scenario",
            "lander-3dof",
            "--iterations",
            "6",
            "--seed",
            "1",
            "--ca-file",
            &ca_arg,
        ],
    )
    .await;
    assert!(ok, "{err}");
    let id = out.trim().to_string();
    app.run_worker_until_idle_with("tls-worker", |w| w.ca_file = ca_file.clone())
        .await;
    let job = app.api.job(&id).await;
    assert_eq!(job.status, JobStatus::Done);
    assert_eq!(job.progress.done, 6);
    let (ok, out, err) = cli(&app.url, &["status", &id, "--ca-file", &ca_arg]).await;
    assert!(ok, "{err}");
    assert!(out.contains("done"), "{out}");
    // The client settings file can name the CA too.
    let settings = pki.join("client.toml");
    std::fs::write(&settings, format!("ca_file = {:?}\n", ca_arg)).unwrap();
    let out = tokio::task::spawn_blocking({
        let (url, settings) = (app.url.clone(), settings.clone());
        move || {
            Command::new(BIN)
                .args(["jobs"])
                .env("IGNITION_SERVER_URL", url)
                .env("IGNITION_CLIENT_CONFIG", settings)
                .env_remove("IGNITION_CA_FILE")
                .output()
                .unwrap()
        }
    })
    .await
    .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains(&id));

    // Without the CA, the system's roots do not know the server: refused.
    let untrusting = ServiceClient::new(&app.url, None).unwrap();
    let e = refusal(&untrusting).await;
    assert!(e.contains("certificate"), "{e}");
    let (ok, _, err) = cli(&app.url, &["jobs"]).await;
    assert!(!ok);
    assert!(err.contains("certificate"), "{err}");
    // Plain HTTP to the TLS port gets no answer.
    let plain = app.url.replacen("https://", "http://", 1);
    assert!(reqwest::get(format!("{plain}/v1/version")).await.is_err());
    app.kill_server();

    // A server whose certificate another CA signed, and one whose
    // certificate the trusted CA issued for another name: both refused by
    // a client that trusts the CA.
    let other = Authority::new("Another CA");
    let (other_cert, other_key) = other.issue(&pki, "impostor", &["localhost", "127.0.0.1"]);
    let (wrong_name_cert, wrong_name_key) = ca.issue(&pki, "elsewhere", &["ignition.example"]);
    for (cert, key, expect) in [
        (&other_cert, &other_key, "UnknownIssuer"),
        (&wrong_name_cert, &wrong_name_key, "not valid for name"),
    ] {
        let impostor = TestApp::spawn("tls-impostor", Launch::InProcess, |c| {
            c.tls_cert_file = cert.clone();
            c.tls_key_file = key.clone();
        })
        .await;
        let client = ServiceClient::new(&impostor.url, Some(&ca_file)).unwrap();
        let e = refusal(&client).await;
        assert!(e.contains(expect), "{expect}: {e}");
    }

    // A server with a certificate and a key that are not a pair, or with a
    // file that holds no certificate, does not start, and says which.
    let cases = [
        (&cert, &other_key, "tls_key_file"),
        (&ca_file.with_extension("missing"), &key, "tls_cert_file"),
        (&settings, &key, "tls_cert_file"),
    ];
    for (cert_file, key_file, names) in cases {
        let config = ignition_server::ServerConfig {
            bind: "127.0.0.1:0".into(),
            database: pki.join("refused.sqlite"),
            worker_token: TOKEN.into(),
            tls_cert_file: cert_file.clone(),
            tls_key_file: key_file.clone(),
            ..ignition_server::ServerConfig::default()
        };
        let e = match ignition_server::spawn(config).await {
            Ok(_) => panic!("started with {}", cert_file.display()),
            Err(e) => format!("{e:#}"),
        };
        assert!(e.contains(names), "{names}: {e}");
        assert!(
            !pki.join("refused.sqlite").exists(),
            "nothing was created before the refusal"
        );
    }
    let _ = std::fs::remove_dir_all(&pki);
}
