//! Results out to robot controllers: one JSON line per frame ([`FrameLine`]: the frame, its
//! capture time, the frame id and its results rows in `deskrange solve`'s schema — empty when
//! nothing was seen), over TCP (every connected client gets every line: one writer thread for
//! all of them, each socket written without blocking, each client's backlog bounded) or UDP (one
//! datagram per line to a target address).

use std::io::{BufRead as _, Write as _};
use std::net::{Ipv4Addr, Ipv6Addr, SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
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

/// Lines between the pipeline and the clients' writer thread; a line that finds it full (the
/// writer has not run for this many frames) is not sent, and counted.
const WRITER_QUEUE_LINES: usize = 256;

/// How soon the writer tries again a client whose socket was full.
const RETRY: Duration = Duration::from_millis(10);

/// One connected TCP client: its connection (non-blocking) and the lines it has yet to take.
#[derive(Debug)]
struct Client {
    conn: Conn,
    /// Lines not yet (wholly) written, oldest first.
    pending: std::collections::VecDeque<Arc<str>>,
    /// Bytes of the oldest pending line already written.
    written: usize,
}

impl Hub {
    /// Add what the writer dropped and lost since the last call to `stats`.
    fn collect(&self, stats: &OutputStats) {
        let dropped = self.dropped.swap(0, Ordering::Relaxed);
        stats.dropped_clients.fetch_add(dropped, Ordering::Relaxed);
        let lost = self.lost.swap(0, Ordering::Relaxed);
        stats.lost_lines.fetch_add(lost, Ordering::Relaxed);
    }
}

impl Client {
    /// Write what the socket takes now, without waiting.
    ///
    /// # Errors
    /// The connection is gone.
    fn write_pending(&mut self) -> std::io::Result<()> {
        use std::io::ErrorKind;
        match &mut self.conn {
            Conn::Plain(socket) => loop {
                let Some(front) = self.pending.front() else {
                    return Ok(());
                };
                let rest = front.as_bytes().get(self.written..).unwrap_or_default();
                match socket.write(rest) {
                    Ok(0) => return Err(ErrorKind::WriteZero.into()),
                    Ok(n) if n >= rest.len() => {
                        self.pending.pop_front();
                        self.written = 0;
                    }
                    Ok(n) => self.written += n,
                    Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(()),
                    Err(e) if e.kind() == ErrorKind::Interrupted => {}
                    Err(e) => return Err(e),
                }
            },
            // rustls holds at most one line's records: the next goes in once those are out.
            Conn::Tls(tls) => loop {
                while tls.conn.wants_write() {
                    match tls.conn.write_tls(&mut tls.sock) {
                        Ok(0) => return Err(ErrorKind::WriteZero.into()),
                        Ok(_) => {}
                        Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(()),
                        Err(e) if e.kind() == ErrorKind::Interrupted => {}
                        Err(e) => return Err(e),
                    }
                }
                let Some(front) = self.pending.pop_front() else {
                    return Ok(());
                };
                tls.conn.writer().write_all(front.as_bytes())?;
            },
        }
    }
}

/// What the TCP server's accepting thread, its writer thread and the pipeline share.
#[derive(Debug, Default)]
pub struct Hub {
    /// Admitted clients the writer has not taken up yet.
    joining: Mutex<Vec<Client>>,
    /// Clients connected (joining or served).
    connected: std::sync::atomic::AtomicUsize,
    /// Clients dropped by the writer (too slow, or gone), not yet counted in an [`OutputStats`].
    dropped: AtomicU64,
    /// Lines that found the writer's queue full, not yet counted in an [`OutputStats`].
    lost: AtomicU64,
    /// Clients refused: no token, or a wrong one, within [`TOKEN_WAIT`].
    refused: AtomicU64,
}

/// How long [`ResultOutput::close`] waits for the clients to take the lines still queued.
pub const CLOSE_WAIT: Duration = Duration::from_secs(2);

/// The TCP server's one writer: every line from the pipeline to every client, each socket
/// written without blocking, a client more than [`CLIENT_QUEUE_LINES`] behind (or gone)
/// dropped. When the pipeline's end of `lines` closes, the clients get up to [`CLOSE_WAIT`] to
/// take what is queued for them; then every connection is closed.
fn run_writer(lines: &Receiver<Arc<str>>, hub: &Hub) {
    let mut clients: Vec<Client> = Vec::new();
    let serve = |clients: &mut Vec<Client>, line: Option<&Arc<str>>| {
        clients.append(&mut hub.joining.lock().unwrap_or_else(PoisonError::into_inner));
        let before = clients.len();
        clients.retain_mut(|c| {
            if let Some(line) = line {
                c.pending.push_back(Arc::clone(line));
            }
            let keep = c.pending.len() <= CLIENT_QUEUE_LINES && c.write_pending().is_ok();
            if !keep {
                let _ = c.conn.socket().shutdown(std::net::Shutdown::Both);
            }
            keep
        });
        let gone = before - clients.len();
        hub.dropped.fetch_add(gone as u64, Ordering::Relaxed);
        hub.connected.fetch_sub(gone, Ordering::Relaxed);
    };
    loop {
        let wait = if clients.iter().any(|c| !c.pending.is_empty()) {
            RETRY
        } else {
            Duration::from_millis(100)
        };
        match lines.recv_timeout(wait) {
            Ok(line) => serve(&mut clients, Some(&line)),
            Err(RecvTimeoutError::Timeout) => serve(&mut clients, None),
            Err(RecvTimeoutError::Disconnected) => break,
        }
    }
    let deadline = std::time::Instant::now() + CLOSE_WAIT;
    loop {
        serve(&mut clients, None);
        if clients.iter().all(|c| c.pending.is_empty()) || std::time::Instant::now() >= deadline {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    for c in clients {
        let _ = c.conn.socket().set_nonblocking(false);
        let _ = c
            .conn
            .socket()
            .set_write_timeout(Some(Duration::from_millis(100)));
        c.conn.close();
    }
    hub.connected.store(0, Ordering::Relaxed);
}

/// Where results go.
#[derive(Debug)]
pub enum ResultOutput {
    /// A TCP server: one thread accepts clients, one writes to all of them.
    Tcp {
        /// The bound address.
        address: SocketAddr,
        /// The clients, and what happened to them.
        hub: Arc<Hub>,
        /// The lines to the writer thread (`None` once closed).
        lines: Mutex<Option<SyncSender<Arc<str>>>>,
        /// The writer thread.
        writer: Mutex<Option<std::thread::JoinHandle<()>>>,
    },
    /// UDP datagrams.
    Udp {
        /// The socket.
        socket: UdpSocket,
        /// The receiver.
        target: SocketAddr,
    },
}

/// Lines sent, clients dropped (slow or gone) and lines lost.
#[derive(Debug, Default)]
pub struct OutputStats {
    /// Lines sent (to at least one client, or as datagrams).
    pub lines: AtomicU64,
    /// Clients dropped.
    pub dropped_clients: AtomicU64,
    /// Lines not sent because the writer thread was that far behind (it never waits on a
    /// client, so only a starved machine does this).
    pub lost_lines: AtomicU64,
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

/// A client's first line, read from `client` (at most `TOKEN_LINE_MAX` bytes), checked against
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
/// within [`TOKEN_WAIT`] must be it (else it is closed, logged and counted); then it joins the
/// writer's clients, its socket made non-blocking.
fn admit(stream: TcpStream, access: &Access, hub: &Hub) {
    let peer = stream.peer_addr().ok();
    let who = peer.map_or_else(|| "a client".to_owned(), |p| p.to_string());
    let refuse = |why: &str| {
        eprintln!("results server: {who} sent {why}: dropped");
        hub.refused.fetch_add(1, Ordering::Relaxed);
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
    let _ = stream.set_nodelay(true);
    if stream.set_nonblocking(true).is_err() {
        refuse("nothing (its socket cannot be made non-blocking)");
        return;
    }
    hub.connected.fetch_add(1, Ordering::Relaxed);
    hub.joining
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .push(Client {
            conn,
            pending: std::collections::VecDeque::new(),
            written: 0,
        });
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
        let hub: Arc<Hub> = Arc::default();
        let accepting = Arc::clone(&hub);
        let access = Arc::new(access);
        std::thread::Builder::new()
            .name("deskrange-results-tcp".to_owned())
            .spawn(move || {
                for stream in listener.incoming().flatten() {
                    if access.token.is_none() && access.tls.is_none() {
                        admit(stream, &access, &accepting);
                        continue;
                    }
                    // The handshake and the token are read on the client's own thread: a
                    // silent client never holds up the others.
                    let (access, accepting) = (Arc::clone(&access), Arc::clone(&accepting));
                    let _ = std::thread::Builder::new()
                        .name("deskrange-results-auth".to_owned())
                        .spawn(move || admit(stream, &access, &accepting));
                }
            })
            .map_err(OutputError::Thread)?;
        let (queue, lines) = sync_channel(WRITER_QUEUE_LINES);
        let writing = Arc::clone(&hub);
        let writer = std::thread::Builder::new()
            .name("deskrange-results-writer".to_owned())
            .spawn(move || run_writer(&lines, &writing))
            .map_err(OutputError::Thread)?;
        Ok(Self::Tcp {
            address,
            hub,
            lines: Mutex::new(Some(queue)),
            writer: Mutex::new(Some(writer)),
        })
    }

    /// Clients refused for want of the token (0 for UDP and servers without one).
    pub fn refused_count(&self) -> u64 {
        match self {
            Self::Tcp { hub, .. } => hub.refused.load(Ordering::Relaxed),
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

    /// The end of the run: the writer's queue is closed, and the clients given up to
    /// [`CLOSE_WAIT`] (all of them together) to take the lines still queued for them, so that a
    /// reading client gets the last frame too; then every connection is closed. What the writer
    /// dropped or lost since the last line is added to `stats`.
    pub fn close(&self, stats: &OutputStats) {
        let Self::Tcp {
            hub, lines, writer, ..
        } = self
        else {
            return;
        };
        drop(lines.lock().unwrap_or_else(PoisonError::into_inner).take());
        if let Some(writer) = writer.lock().unwrap_or_else(PoisonError::into_inner).take() {
            let _ = writer.join();
        }
        hub.collect(stats);
    }

    /// How many TCP clients are connected (0 for UDP).
    pub fn client_count(&self) -> usize {
        match self {
            Self::Tcp { hub, .. } => hub.connected.load(Ordering::Relaxed),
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
            Self::Tcp { hub, lines, .. } => {
                let sent = lines
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .as_ref()
                    .map(|queue| queue.try_send(Arc::from(line)));
                match sent {
                    Some(Ok(())) if self.client_count() > 0 => {
                        stats.lines.fetch_add(1, Ordering::Relaxed);
                    }
                    Some(Err(TrySendError::Full(_))) => {
                        hub.lost.fetch_add(1, Ordering::Relaxed);
                    }
                    _ => {}
                }
                hub.collect(stats);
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
