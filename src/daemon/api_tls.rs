//! The control API's certificate: the user's (`api.tls_cert`/`api.tls_key`)
//! or one the daemon makes at its first start (self-signed, kept in its
//! state directory as `api-cert.pem` and `api-key.pem`, the key readable by
//! the daemon's user only) and serves ever after, so its fingerprint — the
//! one clients pin — stays the same across restarts.

use crate::tls_pin::{Fingerprint, provider};
use rustls::pki_types::pem::PemObject as _;
use rustls::pki_types::{CertificateDer, PrivateKeyDer};
use std::io::Write as _;
use std::path::Path;
use std::sync::Arc;

/// The API's TLS: what to accept connections with and the certificate's fingerprint.
#[derive(Clone)]
pub struct ApiTls {
    pub acceptor: tokio_rustls::TlsAcceptor,
    pub fingerprint: Fingerprint,
    /// The certificate was made now (first start).
    pub made: bool,
}

/// Loads the certificate and key; when `ours` and neither file exists yet,
/// makes them first. Errors name the file and what is wrong with it.
pub fn load_or_make(cert: &Path, key: &Path, ours: bool) -> Result<ApiTls, String> {
    let mut made = false;
    if ours && !cert.exists() && !key.exists() {
        make(cert, key)?;
        made = true;
    }
    let cert_pem =
        std::fs::read(cert).map_err(|e| format!("api certificate {}: {e}", cert.display()))?;
    let chain: Vec<CertificateDer<'static>> = CertificateDer::pem_slice_iter(&cert_pem)
        .collect::<Result<_, _>>()
        .map_err(|e| format!("api certificate {}: not PEM certificates ({e})", cert.display()))?;
    let Some(leaf) = chain.first() else {
        return Err(format!("api certificate {}: no certificate in it", cert.display()));
    };
    let fingerprint = Fingerprint::of(leaf);
    let key_pem = std::fs::read(key).map_err(|e| format!("api key {}: {e}", key.display()))?;
    let key_der = PrivateKeyDer::from_pem_slice(&key_pem).map_err(|e| {
        format!("api key {}: no PEM private key in it (PKCS#8, RSA or SEC1): {e}", key.display())
    })?;
    let config = rustls::ServerConfig::builder_with_provider(provider())
        .with_safe_default_protocol_versions()
        .map_err(|e| format!("TLS: {e}"))?
        .with_no_client_auth()
        .with_single_cert(chain, key_der)
        .map_err(|e| {
            format!("api certificate {} with key {}: {e}", cert.display(), key.display())
        })?;
    Ok(ApiTls { acceptor: tokio_rustls::TlsAcceptor::from(Arc::new(config)), fingerprint, made })
}

/// Makes a self-signed certificate (ECDSA P-256, valid from now for the
/// rcgen default span) named for the host, and writes key then certificate.
fn make(cert: &Path, key: &Path) -> Result<(), String> {
    let host =
        std::fs::read_to_string("/etc/hostname").ok().map(|h| h.trim().to_string()).filter(|h| {
            !h.is_empty() && h.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '.')
        });
    let mut names = vec!["eecpp".to_string(), "localhost".to_string()];
    names.extend(host);
    let made = rcgen::generate_simple_self_signed(names)
        .map_err(|e| format!("cannot make the API's certificate: {e}"))?;
    write_private(key, made.signing_key.serialize_pem().as_bytes())
        .map_err(|e| format!("api key {}: cannot write it: {e}", key.display()))?;
    crate::store::write_atomically(cert, made.cert.pem())
        .map_err(|e| format!("api certificate: cannot write it: {e}"))?;
    Ok(())
}

/// Writes a file only its owner can read, durably.
fn write_private(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::os::unix::fs::OpenOptionsExt as _;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    let mut f = std::fs::File::options().write(true).create_new(true).mode(0o600).open(path)?;
    f.write_all(bytes)?;
    f.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_made_certificate_is_kept_and_served_again_after_a_restart() {
        let dir = std::env::temp_dir().join(format!("eecpp-api-tls-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let (cert, key) = (dir.join("api-cert.pem"), dir.join("api-key.pem"));
        let first = load_or_make(&cert, &key, true).unwrap();
        assert!(first.made);
        use std::os::unix::fs::PermissionsExt as _;
        assert_eq!(std::fs::metadata(&key).unwrap().permissions().mode() & 0o777, 0o600);
        let again = load_or_make(&cert, &key, true).unwrap();
        assert!(!again.made);
        assert_eq!(first.fingerprint, again.fingerprint);
        // A user's certificate is never made: a missing one is an error naming it.
        let e = load_or_make(&dir.join("mine.pem"), &dir.join("mine.key"), false)
            .err()
            .expect("missing files refused");
        assert!(e.contains("mine.pem"), "{e}");
        std::fs::write(dir.join("junk.pem"), "not a certificate").unwrap();
        let e = load_or_make(&dir.join("junk.pem"), &key, false).err().expect("junk refused");
        assert!(e.contains("junk.pem") && e.contains("no certificate"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
