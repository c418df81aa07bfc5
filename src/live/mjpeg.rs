//! A small MJPEG-over-HTTP client (`multipart/x-mixed-replace`, as IP cameras, `mjpg-streamer` and
//! robot camera nodes serve it): plain HTTP/1.1 over a `TcpStream`, the boundary from the
//! response's `Content-Type`, each part's JPEG by its `Content-Length` or, without one, by the JPEG
//! end marker. `http://user:pass@host/…` sends Basic credentials, `http://[::1]:8080/…` is an
//! IPv6 literal, and a `Transfer-Encoding: chunked` response is decoded ([`super::http`]).
//! Reconnects with back-off through [`super::Live`].

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::time::Duration;

use super::{Live, LiveError, Sink};
use crate::source::Frame;

/// Why an MJPEG URL was refused or a connection to it ended.
#[derive(Debug, thiserror::Error)]
pub enum MjpegError {
    /// A scheme other than `http://`.
    #[error("{url}: only http:// MJPEG streams are supported")]
    Scheme {
        /// The URL.
        url: String,
    },
    /// A port that is not a number in 0..=65535.
    #[error("{url}: bad port {port:?}")]
    Port {
        /// The URL.
        url: String,
        /// The port as written.
        port: String,
        /// Why it is not a port.
        #[source]
        source: std::num::ParseIntError,
    },
    /// A URL without a host.
    #[error("{url}: no host")]
    NoHost {
        /// The URL.
        url: String,
    },
    /// A host or credentials that cannot be read.
    #[error("{url}: {reason}")]
    BadAuthority {
        /// The URL.
        url: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// The host name cannot be resolved.
    #[error("resolving {host}")]
    Resolve {
        /// The host.
        host: String,
        /// The resolver's error.
        #[source]
        source: std::io::Error,
    },
    /// The host name resolves to nothing.
    #[error("{host} has no address")]
    NoAddress {
        /// The host.
        host: String,
    },
    /// The server does not accept the connection.
    #[error("connecting to {addr}")]
    Connect {
        /// The address tried.
        addr: SocketAddr,
        /// The connection error.
        #[source]
        source: std::io::Error,
    },
    /// A read or write on the connection failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// The connection closed where a line was expected.
    #[error("the server closed the connection")]
    Closed,
    /// A header block that does not end.
    #[error("more than 100 header lines")]
    TooManyHeaders,
    /// An HTTP status other than 200.
    #[error("the server answered {status:?}")]
    Status {
        /// The status line.
        status: String,
    },
    /// 401: credentials missing or refused.
    #[error("the server answered 401 Unauthorized: {}", if *.sent { "the user:pass@ in the URL was refused" } else { "give them in the URL, http://user:pass@host/…" })]
    Unauthorized {
        /// Whether credentials were sent.
        sent: bool,
    },
    /// A response that is not `multipart/…`.
    #[error("not an MJPEG stream (Content-Type {content_type:?})")]
    NotMjpeg {
        /// The `Content-Type` header.
        content_type: String,
    },
    /// A multipart `Content-Type` without `boundary=`.
    #[error("the Content-Type has no boundary")]
    NoBoundary,
    /// The closing boundary arrived.
    #[error("the stream ended (closing boundary)")]
    Ended,
    /// 10 000 lines without the boundary.
    #[error("no boundary {marker:?} in the stream")]
    BoundaryMissing {
        /// The boundary line looked for.
        marker: String,
    },
    /// A part larger than 64 MB.
    #[error("a part of {bytes} bytes is too large")]
    PartTooLarge {
        /// Its `Content-Length`.
        bytes: usize,
    },
    /// The connection closed inside a JPEG.
    #[error("the server closed the connection inside a frame")]
    ClosedInFrame,
    /// 64 MB without the JPEG end marker.
    #[error("no JPEG end marker in 64 MB")]
    NoJpegEnd,
    /// A status, header or boundary line longer than [`MAX_LINE_BYTES`].
    #[error("a line of the response is longer than {MAX_LINE_BYTES} bytes")]
    LineTooLong,
}

/// The longest status, header or boundary line read: a server cannot make the client buffer an
/// endless line.
pub const MAX_LINE_BYTES: u64 = 64 * 1024;

/// `http://[user:pass@]host[:port]/path` split up.
#[derive(Clone, PartialEq, Eq)]
pub struct HttpUrl {
    /// Host name or address (an IPv6 literal without its brackets).
    pub host: String,
    /// Port (80 by default).
    pub port: u16,
    /// Path with query, starting with `/`.
    pub path: String,
    /// User name and password, percent-decoded (sent as HTTP Basic).
    pub credentials: Option<(String, String)>,
}

impl std::fmt::Debug for HttpUrl {
    // The password stays out of logs and error messages.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HttpUrl")
            .field("host", &self.host)
            .field("port", &self.port)
            .field("path", &self.path)
            .field("user", &self.credentials.as_ref().map(|c| &c.0))
            .finish_non_exhaustive()
    }
}

impl HttpUrl {
    /// The `Host:` header's value (brackets round an IPv6 literal, the port when not 80).
    pub fn host_header(&self) -> String {
        let host = if self.host.contains(':') {
            format!("[{}]", self.host)
        } else {
            self.host.clone()
        };
        if self.port == 80 {
            host
        } else {
            format!("{host}:{}", self.port)
        }
    }
}

/// Parse an `http://` URL.
///
/// # Errors
/// Another scheme (`https` is not supported: put a local proxy in front), a bad port, an IPv6
/// literal without its brackets, a broken `%` escape in the credentials.
pub fn parse_url(url: &str) -> Result<HttpUrl, MjpegError> {
    let Some(rest) = url.strip_prefix("http://") else {
        return Err(MjpegError::Scheme {
            url: url.to_owned(),
        });
    };
    let (authority, path) = match rest.find('/') {
        Some(i) => (rest.get(..i).unwrap_or(""), rest.get(i..).unwrap_or("/")),
        None => (rest, "/"),
    };
    let bad = |reason| MjpegError::BadAuthority {
        url: url.to_owned(),
        reason,
    };
    let (credentials, hostport) = match authority.rsplit_once('@') {
        Some((userinfo, hostport)) => {
            let (user, pass) = userinfo.split_once(':').unwrap_or((userinfo, ""));
            let decode = |t: &str| {
                super::http::percent_decode(t).ok_or(bad("a broken %-escape in user:pass@"))
            };
            (Some((decode(user)?, decode(pass)?)), hostport)
        }
        None => (None, authority),
    };
    let port_of = |p: &str| {
        p.parse().map_err(|source| MjpegError::Port {
            url: url.to_owned(),
            port: p.to_owned(),
            source,
        })
    };
    let (host, port) = if let Some(v6) = hostport.strip_prefix('[') {
        let (host, after) = v6
            .split_once(']')
            .ok_or(bad("an IPv6 host without its closing ]"))?;
        match after.strip_prefix(':') {
            Some(p) => (host, port_of(p)?),
            None if after.is_empty() => (host, 80),
            None => return Err(bad("text after the IPv6 host's ]")),
        }
    } else {
        match hostport.rsplit_once(':') {
            Some((h, _)) if h.contains(':') => {
                return Err(bad("an IPv6 host must be in brackets: http://[::1]:8080/"));
            }
            Some((h, p)) => (h, port_of(p)?),
            None => (hostport, 80),
        }
    };
    if host.is_empty() {
        return Err(MjpegError::NoHost {
            url: url.to_owned(),
        });
    }
    Ok(HttpUrl {
        host: host.to_owned(),
        port,
        path: path.to_owned(),
        credentials,
    })
}

fn read_line(r: &mut impl BufRead) -> Result<String, MjpegError> {
    let mut line = String::new();
    let n = std::io::Read::take(&mut *r, MAX_LINE_BYTES).read_line(&mut line)?;
    if n == 0 {
        return Err(MjpegError::Closed);
    }
    if !line.ends_with('\n') && n as u64 >= MAX_LINE_BYTES {
        return Err(MjpegError::LineTooLong);
    }
    Ok(line.trim_end_matches(['\r', '\n']).to_owned())
}

/// Headers until the blank line, lower-cased names.
fn read_headers(r: &mut impl BufRead) -> Result<Vec<(String, String)>, MjpegError> {
    let mut headers = Vec::new();
    loop {
        let line = read_line(r)?;
        if line.is_empty() {
            return Ok(headers);
        }
        if let Some((k, v)) = line.split_once(':') {
            headers.push((k.trim().to_ascii_lowercase(), v.trim().to_owned()));
        }
        if headers.len() > 100 {
            return Err(MjpegError::TooManyHeaders);
        }
    }
}

fn header<'a>(headers: &'a [(String, String)], name: &str) -> Option<&'a str> {
    headers
        .iter()
        .find(|(k, _)| k == name)
        .map(|(_, v)| v.as_str())
}

/// One connection: request, then frames until an error or a stop.
fn session(url: &HttpUrl, sink: &Sink) -> Result<(), MjpegError> {
    let addr = (url.host.as_str(), url.port)
        .to_socket_addrs()
        .map_err(|source| MjpegError::Resolve {
            host: url.host.clone(),
            source,
        })?
        .next()
        .ok_or_else(|| MjpegError::NoAddress {
            host: url.host.clone(),
        })?;
    let mut stream = TcpStream::connect_timeout(&addr, Duration::from_secs(3))
        .map_err(|source| MjpegError::Connect { addr, source })?;
    stream.set_read_timeout(Some(Duration::from_secs(5)))?;
    let auth = url
        .credentials
        .as_ref()
        .map_or_else(String::new, |(user, pass)| {
            format!(
                "Authorization: Basic {}\r\n",
                super::http::base64(format!("{user}:{pass}").as_bytes())
            )
        });
    write!(
        stream,
        "GET {} HTTP/1.1\r\nHost: {}\r\n{auth}User-Agent: deskrange\r\nAccept: multipart/x-mixed-replace\r\nConnection: close\r\n\r\n",
        url.path,
        url.host_header()
    )?;
    let r = BufReader::with_capacity(1 << 16, stream);
    read_response(r, url.credentials.is_some(), &mut |jpeg| {
        match image::load_from_memory_with_format(&jpeg, image::ImageFormat::Jpeg) {
            Ok(img) => sink.deliver(Frame::from_image(0, &img)),
            Err(_) => sink.corrupt(),
        }
        !sink.stopped()
    })
}

/// The server's response to the GET, from its status line on: the status and headers checked,
/// the body de-chunked if it is chunked, then each multipart part's JPEG bytes handed to `part`
/// until it returns `false` (the consumer stopped: `Ok`), the stream ends or an error.
/// `credentials_sent` words a 401. Whatever the bytes, it returns (the network parser fuzzed by
/// `fuzz/`).
///
/// # Errors
/// A status other than 200, a body that is not multipart, a missing boundary, a part too large,
/// a malformed chunk, or the end of the stream (`Closed`, `Ended`).
pub fn read_response(
    mut r: impl BufRead,
    credentials_sent: bool,
    part: &mut dyn FnMut(Vec<u8>) -> bool,
) -> Result<(), MjpegError> {
    let status = read_line(&mut r)?;
    let code = status.split_whitespace().nth(1).unwrap_or("");
    if code == "401" {
        return Err(MjpegError::Unauthorized {
            sent: credentials_sent,
        });
    }
    if code != "200" {
        return Err(MjpegError::Status { status });
    }
    let headers = read_headers(&mut r)?;
    let ctype = header(&headers, "content-type").unwrap_or("");
    if !ctype.to_ascii_lowercase().starts_with("multipart/") {
        return Err(MjpegError::NotMjpeg {
            content_type: ctype.to_owned(),
        });
    }
    let boundary = ctype
        .split(';')
        .find_map(|p| p.trim().strip_prefix("boundary="))
        .map(|b| b.trim_matches('"').trim_start_matches("--").to_owned())
        .ok_or(MjpegError::NoBoundary)?;
    let marker = format!("--{boundary}");
    let chunked = header(&headers, "transfer-encoding")
        .is_some_and(|t| t.to_ascii_lowercase().contains("chunked"));
    if chunked {
        let mut body = BufReader::with_capacity(1 << 16, super::http::ChunkedReader::new(r));
        parts(&mut body, &marker, part)
    } else {
        parts(&mut r, &marker, part)
    }
}

/// The multipart body's parts, each handed to `part`, until an error or `part` says stop.
fn parts(
    r: &mut impl BufRead,
    marker: &str,
    part: &mut dyn FnMut(Vec<u8>) -> bool,
) -> Result<(), MjpegError> {
    let marker = marker.to_owned();
    loop {
        // Skip to the next boundary line.
        let mut guard = 0;
        loop {
            let line = read_line(r)?;
            if line.starts_with(&marker) {
                if line.ends_with("--") {
                    return Err(MjpegError::Ended);
                }
                break;
            }
            guard += 1;
            if guard > 10_000 {
                return Err(MjpegError::BoundaryMissing { marker });
            }
        }
        let headers = read_headers(r)?;
        let jpeg = match header(&headers, "content-length").and_then(|v| v.parse::<usize>().ok()) {
            Some(n) if n <= 64 << 20 => {
                // Grown as the bytes come, not allocated from the header's word.
                let mut buf = Vec::new();
                std::io::Read::take(&mut *r, n as u64).read_to_end(&mut buf)?;
                if buf.len() < n {
                    return Err(MjpegError::ClosedInFrame);
                }
                buf
            }
            Some(n) => return Err(MjpegError::PartTooLarge { bytes: n }),
            None => read_until_jpeg_end(r)?,
        };
        if !part(jpeg) {
            return Ok(());
        }
    }
}

/// A JPEG without `Content-Length`: bytes up to and including the end-of-image marker FF D9.
fn read_until_jpeg_end(r: &mut impl BufRead) -> Result<Vec<u8>, MjpegError> {
    let mut out = Vec::new();
    loop {
        let buf = r.fill_buf()?;
        if buf.is_empty() {
            return Err(MjpegError::ClosedInFrame);
        }
        let start = out.len();
        out.extend_from_slice(buf);
        let n = buf.len();
        let from = start.saturating_sub(1);
        if let Some(i) = out
            .get(from..)
            .and_then(|t| t.windows(2).position(|w| w == [0xFF, 0xD9]))
        {
            let end = from + i + 2;
            let consumed = end - start;
            out.truncate(end);
            r.consume(consumed);
            return Ok(out);
        }
        r.consume(n);
        if out.len() > 64 << 20 {
            return Err(MjpegError::NoJpegEnd);
        }
    }
}

/// Start reading an MJPEG stream.
///
/// # Errors
/// A URL that is not `http://`, or the thread could not start.
pub fn open(url: &str) -> Result<Live, LiveError> {
    let parsed = parse_url(url)?;
    Live::spawn(format!("MJPEG {url}"), move |sink| session(&parsed, sink))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_parse() {
        assert_eq!(
            parse_url("http://127.0.0.1:8080/stream?x=1").ok(),
            Some(HttpUrl {
                host: "127.0.0.1".into(),
                port: 8080,
                path: "/stream?x=1".into(),
                credentials: None,
            })
        );
        let u = parse_url("http://admin:p%40ss@[fe80::1]:8081/video").unwrap();
        assert_eq!(
            (u.host.as_str(), u.port, u.path.as_str()),
            ("fe80::1", 8081, "/video")
        );
        assert_eq!(u.credentials, Some(("admin".into(), "p@ss".into())));
        assert_eq!(u.host_header(), "[fe80::1]:8081");
        assert!(!format!("{u:?}").contains("p@ss"), "no password in logs");
        let u = parse_url("http://[::1]/").unwrap();
        assert_eq!(
            (u.host.as_str(), u.port, u.host_header()),
            ("::1", 80, "[::1]".to_owned())
        );
        assert!(parse_url("http://::1:8080/").is_err());
        assert!(parse_url("http://[::1/").is_err());
        assert!(parse_url("http://u:%zz@cam/").is_err());
        assert_eq!(
            parse_url("http://cam").ok().map(|u| (u.port, u.path)),
            Some((80, "/".into()))
        );
        assert!(parse_url("https://cam/").is_err());
        assert!(parse_url("http://cam:x/").is_err());
    }
}
