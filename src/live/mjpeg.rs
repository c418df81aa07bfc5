//! A small MJPEG-over-HTTP client (`multipart/x-mixed-replace`, as IP cameras, `mjpg-streamer` and
//! robot camera nodes serve it): plain HTTP/1.1 over a `TcpStream`, the boundary from the
//! response's `Content-Type`, each part's JPEG by its `Content-Length` or, without one, by the JPEG
//! end marker. Reconnects with back-off through [`super::Live`].

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::time::Duration;

use anyhow::{Context as _, Result, bail};

use super::{Live, Sink};
use crate::source::Frame;

/// `http://host[:port]/path` split up.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HttpUrl {
    /// Host name or address.
    pub host: String,
    /// Port (80 by default).
    pub port: u16,
    /// Path with query, starting with `/`.
    pub path: String,
}

/// Parse an `http://` URL.
///
/// # Errors
/// Another scheme (`https` is not supported: put a local proxy in front), a bad port.
pub fn parse_url(url: &str) -> Result<HttpUrl> {
    let Some(rest) = url.strip_prefix("http://") else {
        bail!("{url}: only http:// MJPEG streams are supported");
    };
    let (authority, path) = match rest.find('/') {
        Some(i) => (rest.get(..i).unwrap_or(""), rest.get(i..).unwrap_or("/")),
        None => (rest, "/"),
    };
    let (host, port) = match authority.rsplit_once(':') {
        Some((h, p)) => (
            h,
            p.parse()
                .with_context(|| format!("{url}: bad port {p:?}"))?,
        ),
        None => (authority, 80),
    };
    if host.is_empty() {
        bail!("{url}: no host");
    }
    Ok(HttpUrl {
        host: host.to_owned(),
        port,
        path: path.to_owned(),
    })
}

fn read_line(r: &mut impl BufRead) -> Result<String> {
    let mut line = String::new();
    let n = r.read_line(&mut line)?;
    if n == 0 {
        bail!("the server closed the connection");
    }
    Ok(line.trim_end_matches(['\r', '\n']).to_owned())
}

/// Headers until the blank line, lower-cased names.
fn read_headers(r: &mut impl BufRead) -> Result<Vec<(String, String)>> {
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
            bail!("more than 100 header lines");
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
fn session(url: &HttpUrl, sink: &Sink) -> Result<()> {
    let addr = (url.host.as_str(), url.port)
        .to_socket_addrs()
        .with_context(|| format!("resolving {}", url.host))?
        .next()
        .with_context(|| format!("{} has no address", url.host))?;
    let mut stream = TcpStream::connect_timeout(&addr, Duration::from_secs(3))
        .with_context(|| format!("connecting to {addr}"))?;
    stream.set_read_timeout(Some(Duration::from_secs(5)))?;
    write!(
        stream,
        "GET {} HTTP/1.1\r\nHost: {}\r\nUser-Agent: deskrange\r\nAccept: multipart/x-mixed-replace\r\nConnection: close\r\n\r\n",
        url.path, url.host
    )?;
    let mut r = BufReader::with_capacity(1 << 16, stream);
    let status = read_line(&mut r)?;
    let code = status.split_whitespace().nth(1).unwrap_or("");
    if code != "200" {
        bail!("the server answered {status:?}");
    }
    let headers = read_headers(&mut r)?;
    let ctype = header(&headers, "content-type").unwrap_or("");
    if !ctype.to_ascii_lowercase().starts_with("multipart/") {
        bail!("not an MJPEG stream (Content-Type {ctype:?})");
    }
    let boundary = ctype
        .split(';')
        .find_map(|p| p.trim().strip_prefix("boundary="))
        .map(|b| b.trim_matches('"').trim_start_matches("--").to_owned())
        .context("the Content-Type has no boundary")?;
    let marker = format!("--{boundary}");
    while !sink.stopped() {
        // Skip to the next boundary line.
        let mut guard = 0;
        loop {
            let line = read_line(&mut r)?;
            if line.starts_with(&marker) {
                if line.ends_with("--") {
                    bail!("the stream ended (closing boundary)");
                }
                break;
            }
            guard += 1;
            if guard > 10_000 {
                bail!("no boundary {marker:?} in the stream");
            }
        }
        let part = read_headers(&mut r)?;
        let jpeg = match header(&part, "content-length").and_then(|v| v.parse::<usize>().ok()) {
            Some(n) if n <= 64 << 20 => {
                let mut buf = vec![0; n];
                r.read_exact(&mut buf)?;
                buf
            }
            Some(n) => bail!("a part of {n} bytes is too large"),
            None => read_until_jpeg_end(&mut r)?,
        };
        match image::load_from_memory_with_format(&jpeg, image::ImageFormat::Jpeg) {
            Ok(img) => sink.deliver(Frame::from_image(0, &img)),
            Err(_) => sink.corrupt(),
        }
    }
    Ok(())
}

/// A JPEG without `Content-Length`: bytes up to and including the end-of-image marker FF D9.
fn read_until_jpeg_end(r: &mut impl BufRead) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    loop {
        let buf = r.fill_buf()?;
        if buf.is_empty() {
            bail!("the server closed the connection inside a frame");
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
            bail!("no JPEG end marker in 64 MB");
        }
    }
}

/// Start reading an MJPEG stream.
///
/// # Errors
/// A URL that is not `http://`, or the thread could not start.
pub fn open(url: &str) -> Result<Live> {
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
                path: "/stream?x=1".into()
            })
        );
        assert_eq!(
            parse_url("http://cam").ok().map(|u| (u.port, u.path)),
            Some((80, "/".into()))
        );
        assert!(parse_url("https://cam/").is_err());
        assert!(parse_url("http://cam:x/").is_err());
    }
}
