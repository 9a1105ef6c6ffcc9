//! Certificate pinning for the daemon's API over TLS: a drone's certificate
//! is self-signed (made at its first start), so a client trusts exactly one
//! certificate, named by the SHA-256 of its DER bytes — the fingerprint
//! `eecpp status` prints and `openssl x509 -noout -fingerprint -sha256`
//! shows. The verifier here accepts that certificate and no other (the
//! handshake's signature still checked against its key), and remembers what
//! it was shown, so a refusal can say which certificate the drone presented.

use rustls::DigitallySignedStruct;
use rustls::client::danger::{HandshakeSignatureValid, ServerCertVerified, ServerCertVerifier};
use rustls::crypto::{CryptoProvider, WebPkiSupportedAlgorithms};
use rustls::pki_types::{CertificateDer, ServerName, UnixTime};
use sha2::{Digest, Sha256};
use std::sync::{Arc, Mutex};

/// A certificate's SHA-256 fingerprint.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Fingerprint([u8; 32]);

impl Fingerprint {
    /// The fingerprint of a certificate's DER bytes.
    pub fn of(der: &[u8]) -> Fingerprint {
        Fingerprint(Sha256::digest(der).into())
    }

    /// Reads `AB:CD:…` (openssl's form), plain hex, either case, with an
    /// optional `sha256:` prefix. The error says what a fingerprint looks like.
    pub fn parse(text: &str) -> Result<Fingerprint, String> {
        let t = text.trim();
        let t = t.strip_prefix("sha256:").or_else(|| t.strip_prefix("SHA256:")).unwrap_or(t);
        let hex: String = t.chars().filter(|c| *c != ':').collect();
        let bad = || {
            format!(
                "'{text}' is not a SHA-256 certificate fingerprint (64 hex digits, e.g. AB:CD:…, as `eecpp status` prints it)"
            )
        };
        if hex.len() != 64 {
            return Err(bad());
        }
        let mut out = [0u8; 32];
        for (i, byte) in out.iter_mut().enumerate() {
            *byte = u8::from_str_radix(hex.get(2 * i..2 * i + 2).ok_or_else(bad)?, 16)
                .map_err(|_| bad())?;
        }
        Ok(Fingerprint(out))
    }
}

impl std::fmt::Display for Fingerprint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, b) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(":")?;
            }
            write!(f, "{b:02X}")?;
        }
        Ok(())
    }
}

impl std::fmt::Debug for Fingerprint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Fingerprint({self})")
    }
}

/// The crypto provider every TLS use here shares: ring, which needs no
/// system libraries or cmake and cross-builds for the Raspberry Pi with
/// Debian's gcc. rustls 0.23.48 marks it deprecated because it lacks
/// post-quantum key exchange (aws-lc-rs has it, at the price of cmake and a
/// much longer build); X25519 and the NIST curves remain.
#[allow(deprecated)]
pub fn provider() -> Arc<CryptoProvider> {
    Arc::new(rustls::crypto::ring::default_provider())
}

/// Trusts the one certificate whose fingerprint is `pin` (none: trusts
/// nothing, but records what was presented).
#[derive(Debug)]
pub struct PinnedVerifier {
    pin: Option<Fingerprint>,
    algorithms: WebPkiSupportedAlgorithms,
    seen: Mutex<Option<Fingerprint>>,
}

impl PinnedVerifier {
    pub fn new(pin: Option<Fingerprint>) -> Arc<PinnedVerifier> {
        Arc::new(PinnedVerifier {
            pin,
            algorithms: provider().signature_verification_algorithms,
            seen: Mutex::new(None),
        })
    }

    /// The certificate the server presented last, if a handshake got that far.
    pub fn seen(&self) -> Option<Fingerprint> {
        *self.seen.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A client configuration that trusts only this verifier's pin.
    pub fn client_config(self: &Arc<Self>) -> Result<rustls::ClientConfig, String> {
        let config = rustls::ClientConfig::builder_with_provider(provider())
            .with_safe_default_protocol_versions()
            .map_err(|e| format!("TLS: {e}"))?
            .dangerous()
            .with_custom_certificate_verifier(self.clone())
            .with_no_client_auth();
        Ok(config)
    }
}

impl ServerCertVerifier for PinnedVerifier {
    fn verify_server_cert(
        &self,
        end_entity: &CertificateDer<'_>,
        _intermediates: &[CertificateDer<'_>],
        _server_name: &ServerName<'_>,
        _ocsp_response: &[u8],
        _now: UnixTime,
    ) -> Result<ServerCertVerified, rustls::Error> {
        let seen = Fingerprint::of(end_entity);
        *self.seen.lock().unwrap_or_else(|e| e.into_inner()) = Some(seen);
        match self.pin {
            Some(pin) if pin == seen => Ok(ServerCertVerified::assertion()),
            Some(pin) => Err(rustls::Error::General(format!(
                "the certificate presented (SHA-256 {seen}) is not the pinned one ({pin})"
            ))),
            None => Err(rustls::Error::General(format!(
                "no certificate fingerprint pinned; the server presented SHA-256 {seen}"
            ))),
        }
    }

    fn verify_tls12_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        rustls::crypto::verify_tls12_signature(message, cert, dss, &self.algorithms)
    }

    fn verify_tls13_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        rustls::crypto::verify_tls13_signature(message, cert, dss, &self.algorithms)
    }

    fn supported_verify_schemes(&self) -> Vec<rustls::SignatureScheme> {
        self.algorithms.supported_schemes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fingerprints_read_back_in_every_common_form() {
        let f = Fingerprint::of(b"certificate bytes");
        let shown = f.to_string();
        assert_eq!(shown.len(), 32 * 3 - 1);
        assert_eq!(Fingerprint::parse(&shown), Ok(f));
        assert_eq!(Fingerprint::parse(&shown.to_lowercase()), Ok(f));
        assert_eq!(Fingerprint::parse(&shown.replace(':', "")), Ok(f));
        assert_eq!(Fingerprint::parse(&format!("sha256:{shown}")), Ok(f));
        let e = Fingerprint::parse("AB:CD").unwrap_err();
        assert!(e.contains("'AB:CD'") && e.contains("64 hex"), "{e}");
        assert!(Fingerprint::parse(&"zz".repeat(32)).is_err());
    }
}
