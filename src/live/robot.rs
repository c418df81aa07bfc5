//! Results out to robot controllers: one JSON line per frame ([`FrameLine`]: the frame, its
//! capture time, the frame id and its results rows in `deskrange solve`'s schema — empty when
//! nothing was seen), over TCP (every connected client gets every line, through its own writer
//! thread and bounded queue) or UDP (one datagram per line to a target address).

use std::io::{BufRead as _, Write as _};
use std::net::{Ipv4Addr, Ipv6Addr, SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use crate::formats::ResultRecord;
use crate::live::results_tls::Conn;

/// Why a results output could not be opened or fed.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The TCP port cannot be bound.
    #[error("listening on {addr}")]
    Listen {
        /// The address asked for.
        addr: SocketAddr,
        /// The bind error.
        #[source]
        source: std::io::Error,
    },
    /// The bound socket does not say its address.
    #[error("the address of the results server on {addr}")]
    LocalAddr {
        /// The address asked for.
        addr: SocketAddr,
        /// The socket's error.
        #[source]
        source: std::io::Error,
    },
    /// The thread accepting clients did not start.
    #[error("starting the results server thread")]
    Thread(#[source] std::io::Error),
    /// No UDP socket.
    #[error("opening a UDP socket")]
    Udp(#[source] std::io::Error),
    /// A record that cannot be written as JSON (never for valid records).
    #[error(transparent)]
    Serialize(#[from] serde_json::Error),
}

/// One frame's line: its results inside (empty when nothing was seen — a heartbeat, and a
/// frame the robot knows was seen), the frame's index and capture time, the positions' frame id.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrameLine {
    /// The frame's index in the stream.
    pub frame: u64,
    /// Seconds since the stream started.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_s: Option<f64>,
    /// When the frame was taken, seconds since the Unix epoch (UTC), when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub capture_time_unix_s: Option<f64>,
    /// The frame the positions are in (`deskrange_world`, as the ROS 2 messages name it).
    pub frame_id: String,
    /// The frame's results rows (`deskrange solve`'s schema), in detection order.
    pub detections: Vec<ResultRecord>,
}

impl FrameLine {
    /// The line of one frame of the pipeline, its positions in `frame_id`.
    pub fn of(out: &crate::pipeline::FrameOut, frame_id: &str) -> Self {
        Self {
            frame: out.record.frame,
            time_s: out.record.time_s,
            capture_time_unix_s: out.capture_time_unix_s.or(out.record.capture_time_unix_s),
            frame_id: frame_id.to_owned(),
            detections: out.results.clone(),
        }
    }
}

/// Lines waiting for one TCP client before it counts as too slow and is dropped.
pub const CLIENT_QUEUE_LINES: usize = 64;

/// One connected TCP client: its writer thread's queue.
#[derive(Debug)]
pub struct Client {
    /// Who it is.
    pub peer: Option<SocketAddr>,
    queue: SyncSender<Arc<str>>,
    writer: std::thread::JoinHandle<()>,
}

/// How long [`ResultOutput::close`] waits for the clients' writers to send what is queued.
pub const CLOSE_WAIT: Duration = Duration::from_secs(2);

/// Where results go.
#[derive(Debug)]
pub enum ResultOutput {
    /// A TCP server.
    Tcp {
        /// The bound address.
        address: SocketAddr,
        /// Connected clients.
        clients: Arc<Mutex<Vec<Client>>>,
        /// Clients refused: no token, or a wrong one, within [`TOKEN_WAIT`].
        refused: Arc<AtomicU64>,
    },
    /// UDP datagrams.
    Udp {
        /// The socket.
        socket: UdpSocket,
        /// The receiver.
        target: SocketAddr,
    },
}

/// Lines sent and clients dropped (slow or gone).
#[derive(Debug, Default)]
pub struct OutputStats {
    /// Lines sent (to at least one client, or as datagrams).
    pub lines: AtomicU64,
    /// Clients dropped.
    pub dropped_clients: AtomicU64,
}

/// A client's writer: lines from its queue to its connection until either end goes.
fn spawn_writer(
    mut conn: Conn,
    lines: Receiver<Arc<str>>,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new()
        .name("deskrange-results-client".to_owned())
        .spawn(move || {
            for line in lines {
                if conn
                    .write_all(line.as_bytes())
                    .and_then(|()| conn.flush())
                    .is_err()
                {
                    break;
                }
            }
            conn.close();
        })
}

/// What a results client must do before it gets any line.
#[derive(Debug, Default, Clone)]
pub struct Access {
    /// Send this as its first line.
    pub token: Option<String>,
    /// Complete a TLS handshake with this configuration (which may ask for its certificate).
    pub tls: Option<Arc<rustls::ServerConfig>>,
}

/// How long a client of a token-protected (or TLS) server has to send its token (or finish its
/// handshake).
pub const TOKEN_WAIT: Duration = Duration::from_secs(2);

/// The longest token line read, bytes.
const TOKEN_LINE_MAX: u64 = 4096;

/// Whether `sent` (a client's first line) is `token`, comparing every byte whatever differs.
fn token_matches(sent: &str, token: &str) -> bool {
    let (a, b) = (
        sent.trim_end_matches(['\r', '\n']).as_bytes(),
        token.as_bytes(),
    );
    let mut diff = u8::from(a.len() != b.len());
    for (i, x) in b.iter().enumerate() {
        diff |= x ^ a.get(i).copied().unwrap_or(0);
    }
    diff == 0
}

/// A client's first line, read from `client` (at most [`TOKEN_LINE_MAX`] bytes), checked against
/// `token`: `Err` says why it is refused. The TCP server's only parser of client input (fuzzed
/// by `fuzz/`).
///
/// # Errors
/// A wrong token, none (the client closed), or a read error (the 2 s timeout).
pub fn check_token(client: impl std::io::Read, token: &str) -> Result<(), &'static str> {
    let mut line = String::new();
    match std::io::BufReader::new(client.take(TOKEN_LINE_MAX)).read_line(&mut line) {
        Ok(n) if n > 0 && token_matches(&line, token) => Ok(()),
        Ok(n) if n > 0 => Err("a wrong token"),
        Ok(_) => Err("no token (it closed)"),
        Err(_) => Err("no token within 2 s"),
    }
}

/// A new client: with TLS, its handshake within [`TOKEN_WAIT`]; with a token, its first line
/// within [`TOKEN_WAIT`] must be it (else it is closed, logged and counted); then its writer
/// starts and it joins `clients`.
fn admit(stream: TcpStream, access: &Access, clients: &Mutex<Vec<Client>>, refused: &AtomicU64) {
    let peer = stream.peer_addr().ok();
    let who = peer.map_or_else(|| "a client".to_owned(), |p| p.to_string());
    let refuse = |why: &str| {
        eprintln!("results server: {who} sent {why}: dropped");
        refused.fetch_add(1, Ordering::Relaxed);
    };
    let _ = stream.set_read_timeout(Some(TOKEN_WAIT));
    let mut conn = match Conn::accept(stream, access.tls.as_ref()) {
        Ok(c) => c,
        Err(why) => {
            refuse(&why);
            return;
        }
    };
    if let Some(Err(why)) = access
        .token
        .as_deref()
        .map(|token| check_token(&mut conn, token))
    {
        refuse(why);
        conn.close();
        return;
    }
    let stream = conn.socket();
    let _ = stream.set_read_timeout(None);
    // Each client has its own writer thread and a bounded queue: one that falls
    // CLIENT_QUEUE_LINES behind is dropped, and none can stall the pipeline; a write blocked for
    // 5 s ends its writer.
    let _ = stream.set_write_timeout(Some(Duration::from_secs(5)));
    let _ = stream.set_nodelay(true);
    let (queue, lines) = sync_channel(CLIENT_QUEUE_LINES);
    if let Ok(writer) = spawn_writer(conn, lines) {
        clients
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .push(Client {
                peer,
                queue,
                writer,
            });
    }
}

impl ResultOutput {
    /// Serve results on `addr` (e.g. `127.0.0.1:7000`; port 0 picks one) to every client.
    ///
    /// # Errors
    /// The port cannot be bound.
    pub fn tcp(addr: SocketAddr) -> Result<Self, OutputError> {
        Self::tcp_with_token(addr, None)
    }

    /// As [`Self::tcp`]; with `token`, a client must send it as its first line within
    /// [`TOKEN_WAIT`] before it gets any result (one that does not is dropped and logged).
    ///
    /// # Errors
    /// The port cannot be bound.
    pub fn tcp_with_token(addr: SocketAddr, token: Option<String>) -> Result<Self, OutputError> {
        Self::tcp_serving(addr, Access { token, tls: None })
    }

    /// As [`Self::tcp`], admitting clients by `access`: a TLS handshake (and a client
    /// certificate, as its configuration asks) and a token first line, each within
    /// [`TOKEN_WAIT`]; a client that fails either is dropped, logged and counted.
    ///
    /// # Errors
    /// The port cannot be bound.
    pub fn tcp_serving(addr: SocketAddr, access: Access) -> Result<Self, OutputError> {
        let listener =
            TcpListener::bind(addr).map_err(|source| OutputError::Listen { addr, source })?;
        let address = listener
            .local_addr()
            .map_err(|source| OutputError::LocalAddr { addr, source })?;
        let clients: Arc<Mutex<Vec<Client>>> = Arc::default();
        let refused: Arc<AtomicU64> = Arc::default();
        let (accepted, refusals) = (clients.clone(), refused.clone());
        let access = Arc::new(access);
        std::thread::Builder::new()
            .name("deskrange-results-tcp".to_owned())
            .spawn(move || {
                for stream in listener.incoming().flatten() {
                    if access.token.is_none() && access.tls.is_none() {
                        admit(stream, &access, &accepted, &refusals);
                        continue;
                    }
                    // The handshake and the token are read on the client's own thread: a
                    // silent client never holds up the others.
                    let (access, accepted, refusals) =
                        (access.clone(), accepted.clone(), refusals.clone());
                    let _ = std::thread::Builder::new()
                        .name("deskrange-results-auth".to_owned())
                        .spawn(move || admit(stream, &access, &accepted, &refusals));
                }
            })
            .map_err(OutputError::Thread)?;
        Ok(Self::Tcp {
            address,
            clients,
            refused,
        })
    }

    /// Clients refused for want of the token (0 for UDP and servers without one).
    pub fn refused_count(&self) -> u64 {
        match self {
            Self::Tcp { refused, .. } => refused.load(Ordering::Relaxed),
            Self::Udp { .. } => 0,
        }
    }

    /// Send datagrams to `target`.
    ///
    /// # Errors
    /// No socket.
    pub fn udp(target: SocketAddr) -> Result<Self, OutputError> {
        let bind = if target.is_ipv4() {
            SocketAddr::from((Ipv4Addr::UNSPECIFIED, 0))
        } else {
            SocketAddr::from((Ipv6Addr::UNSPECIFIED, 0))
        };
        let socket = UdpSocket::bind(bind).map_err(OutputError::Udp)?;
        Ok(Self::Udp { socket, target })
    }

    /// The end of the run: every client's queue is closed, and its writer given up to
    /// [`CLOSE_WAIT`] (all of them together) to send the lines still queued, so that a reading
    /// client gets the last frame too; one still writing then is left (and ends with the
    /// process).
    pub fn close(&self) {
        let Self::Tcp { clients, .. } = self else {
            return;
        };
        let taken: Vec<Client> =
            std::mem::take(&mut *clients.lock().unwrap_or_else(PoisonError::into_inner));
        // Every queue closed first: each writer sends what it holds, then ends.
        let writers: Vec<_> = taken.into_iter().map(|c| c.writer).collect();
        let deadline = std::time::Instant::now() + CLOSE_WAIT;
        for writer in writers {
            while !writer.is_finished() && std::time::Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(5));
            }
            if writer.is_finished() {
                let _ = writer.join();
            }
        }
    }

    /// How many TCP clients are connected (0 for UDP).
    pub fn client_count(&self) -> usize {
        match self {
            Self::Tcp { clients, .. } => {
                clients.lock().unwrap_or_else(PoisonError::into_inner).len()
            }
            Self::Udp { .. } => 0,
        }
    }

    /// Send one frame's line (never blocks on a client).
    ///
    /// # Errors
    /// Serialisation (never for valid records).
    pub fn send_frame(&self, line: &FrameLine, stats: &OutputStats) -> Result<(), OutputError> {
        let mut text = serde_json::to_string(line)?;
        text.push('\n');
        self.send_line(&text, stats);
        Ok(())
    }

    /// Send one text line (ending in a newline) to every client, or as one datagram.
    pub fn send_line(&self, line: &str, stats: &OutputStats) {
        match self {
            Self::Tcp { clients, .. } => {
                let line: Arc<str> = Arc::from(line);
                let mut clients = clients.lock().unwrap_or_else(PoisonError::into_inner);
                let before = clients.len();
                // Full (too slow) or disconnected (gone): dropped either way.
                clients.retain(|c| c.queue.try_send(line.clone()).is_ok());
                let gone = before - clients.len();
                stats
                    .dropped_clients
                    .fetch_add(gone as u64, Ordering::Relaxed);
                if !clients.is_empty() {
                    stats.lines.fetch_add(1, Ordering::Relaxed);
                }
            }
            Self::Udp { socket, target } => {
                if socket.send_to(line.as_bytes(), target).is_ok() {
                    stats.lines.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{BufRead, BufReader, Read as _};

    #[test]
    fn tokens_compare_whole() {
        assert!(token_matches("s3cret\n", "s3cret"));
        assert!(token_matches("s3cret\r\n", "s3cret"));
        assert!(!token_matches("s3cre\n", "s3cret"));
        assert!(!token_matches("s3cretX\n", "s3cret"));
        assert!(!token_matches("\n", "s3cret"));
    }

    /// A client with the token gets the lines; one with a wrong token and one that says nothing
    /// are closed without a line, and counted.
    #[test]
    fn only_a_client_with_the_token_gets_results() {
        let out = ResultOutput::tcp_with_token(
            SocketAddr::from(([127, 0, 0, 1], 0)),
            Some("s3cret".to_owned()),
        )
        .unwrap();
        let ResultOutput::Tcp { address, .. } = &out else {
            panic!("a TCP server");
        };
        let address = *address;
        let mut good = TcpStream::connect(address).unwrap();
        good.write_all(b"s3cret\n").unwrap();
        let mut wrong = TcpStream::connect(address).unwrap();
        wrong.write_all(b"guess\n").unwrap();
        let mut silent = TcpStream::connect(address).unwrap();
        // Wait (not a timing assertion) until the good client is admitted.
        for _ in 0..200 {
            if out.client_count() == 1 {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        assert_eq!(out.client_count(), 1);
        let stats = OutputStats::default();
        out.send_line("{\"frame\":0}\n", &stats);
        let mut line = String::new();
        good.set_read_timeout(Some(Duration::from_secs(10)))
            .unwrap();
        BufReader::new(&good).read_line(&mut line).unwrap();
        assert_eq!(line, "{\"frame\":0}\n");
        // The others: closed, nothing sent (EOF), within the token wait and a margin.
        for s in [&mut wrong, &mut silent] {
            s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
            let mut buf = Vec::new();
            let n = s.read_to_end(&mut buf).unwrap_or(0);
            assert_eq!(n, 0, "{:?}", String::from_utf8_lossy(&buf));
        }
        for _ in 0..200 {
            if out.refused_count() == 2 {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        assert_eq!(out.refused_count(), 2);
    }
}
