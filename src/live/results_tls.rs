//! TLS for `live --serve-tcp` (rustls with ring, the crates zenoh's TLS already brings): the
//! server's certificate chain and key from PEM files, and optionally the CA whose certificates
//! clients must present (mutual TLS). A client's connection is either plain or TLS ([`Conn`]);
//! the results server reads the token and writes the lines through it alike.

use std::io::{BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use rustls::pki_types::{CertificateDer, PrivateKeyDer};

/// Why the TLS configuration could not be made.
#[derive(Debug, thiserror::Error)]
pub enum TlsError {
    /// A file cannot be read.
    #[error("{}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A file without a PEM certificate.
    #[error("{}: no PEM certificate (-----BEGIN CERTIFICATE-----) in it", path.display())]
    NoCertificate {
        /// The file.
        path: PathBuf,
    },
    /// A key file without a PEM private key.
    #[error("{}: no PEM private key (PKCS#8, PKCS#1 or SEC1) in it", path.display())]
    NoKey {
        /// The file.
        path: PathBuf,
    },
    /// rustls refused the certificates or the key.
    #[error("{what}: {message}")]
    Config {
        /// Which file or setting.
        what: String,
        /// rustls's reason.
        message: String,
    },
}

fn open(path: &Path) -> Result<BufReader<std::fs::File>, TlsError> {
    std::fs::File::open(path)
        .map(BufReader::new)
        .map_err(|source| TlsError::Read {
            path: path.to_owned(),
            source,
        })
}

fn certificates(path: &Path) -> Result<Vec<CertificateDer<'static>>, TlsError> {
    let certs = rustls_pemfile::certs(&mut open(path)?)
        .collect::<Result<Vec<_>, _>>()
        .map_err(|source| TlsError::Read {
            path: path.to_owned(),
            source,
        })?;
    if certs.is_empty() {
        return Err(TlsError::NoCertificate {
            path: path.to_owned(),
        });
    }
    Ok(certs)
}

fn private_key(path: &Path) -> Result<PrivateKeyDer<'static>, TlsError> {
    rustls_pemfile::private_key(&mut open(path)?)
        .map_err(|source| TlsError::Read {
            path: path.to_owned(),
            source,
        })?
        .ok_or_else(|| TlsError::NoKey {
            path: path.to_owned(),
        })
}

/// The server's TLS configuration: its chain (`cert`, leaf first) and key; with `client_ca`, every
/// client must present a certificate that CA signed.
///
/// # Errors
/// [`TlsError`] naming the file: unreadable, no certificate or key in it, or refused by rustls
/// (a key that does not match the certificate, a CA that is not one).
pub fn server_config(
    cert: &Path,
    key: &Path,
    client_ca: Option<&Path>,
) -> Result<Arc<rustls::ServerConfig>, TlsError> {
    // ring, as zenoh's TLS transport builds it; rustls 0.23.48 marks it deprecated for want of
    // post-quantum key exchange, which only its aws-lc-rs provider (a C build) has.
    #[allow(
        deprecated,
        reason = "ring is the provider already built; aws-lc-rs is a C build"
    )]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let config = |what: &Path| {
        let what = what.display().to_string();
        move |e: rustls::Error| TlsError::Config {
            what,
            message: e.to_string(),
        }
    };
    let builder = rustls::ServerConfig::builder_with_provider(Arc::clone(&provider))
        .with_safe_default_protocol_versions()
        .map_err(config(cert))?;
    let builder = match client_ca {
        None => builder.with_no_client_auth(),
        Some(ca) => {
            let mut roots = rustls::RootCertStore::empty();
            for c in certificates(ca)? {
                roots.add(c).map_err(config(ca))?;
            }
            let verifier = rustls::server::WebPkiClientVerifier::builder_with_provider(
                Arc::new(roots),
                provider,
            )
            .build()
            .map_err(|e| TlsError::Config {
                what: ca.display().to_string(),
                message: e.to_string(),
            })?;
            builder.with_client_cert_verifier(verifier)
        }
    };
    let config = builder
        .with_single_cert(certificates(cert)?, private_key(key)?)
        .map_err(config(key))?;
    Ok(Arc::new(config))
}

/// A results client's connection.
pub enum Conn {
    /// Plain TCP.
    Plain(TcpStream),
    /// TLS over TCP, handshake done.
    Tls(Box<rustls::StreamOwned<rustls::ServerConnection, TcpStream>>),
}

impl std::fmt::Debug for Conn {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Plain(_) => "Conn::Plain",
            Self::Tls(_) => "Conn::Tls",
        })
    }
}

impl Conn {
    /// `stream` as is, or with `tls` the server side of a TLS handshake completed on it (within
    /// the socket's read timeout).
    ///
    /// # Errors
    /// The handshake failed or timed out: the reason, for the log.
    pub fn accept(
        stream: TcpStream,
        tls: Option<&Arc<rustls::ServerConfig>>,
    ) -> Result<Self, String> {
        let Some(config) = tls else {
            return Ok(Self::Plain(stream));
        };
        let mut server = rustls::ServerConnection::new(Arc::clone(config))
            .map_err(|e| format!("no TLS session ({e})"))?;
        let mut tcp = stream;
        while server.is_handshaking() {
            match server.complete_io(&mut tcp) {
                Ok((0, 0)) if server.is_handshaking() => {
                    return Err("no TLS handshake (it closed)".to_owned());
                }
                Ok(_) => {}
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    return Err("no TLS handshake within 2 s".to_owned());
                }
                Err(e) => return Err(format!("a failed TLS handshake ({e})")),
            }
        }
        Ok(Self::Tls(Box::new(rustls::StreamOwned::new(server, tcp))))
    }

    /// The TCP socket underneath.
    pub fn socket(&self) -> &TcpStream {
        match self {
            Self::Plain(s) => s,
            Self::Tls(s) => s.get_ref(),
        }
    }

    /// Close: TLS's close_notify first, then the socket both ways.
    pub fn close(self) {
        match self {
            Self::Plain(s) => {
                let _ = s.shutdown(std::net::Shutdown::Both);
            }
            Self::Tls(mut s) => {
                s.conn.send_close_notify();
                let _ = s.flush();
                let _ = s.sock.shutdown(std::net::Shutdown::Both);
            }
        }
    }
}

impl Read for Conn {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match self {
            Self::Plain(s) => s.read(buf),
            Self::Tls(s) => s.read(buf),
        }
    }
}

impl Write for Conn {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match self {
            Self::Plain(s) => s.write(buf),
            Self::Tls(s) => s.write(buf),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        match self {
            Self::Plain(s) => s.flush(),
            Self::Tls(s) => s.flush(),
        }
    }
}
