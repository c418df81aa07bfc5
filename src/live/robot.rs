//! Results out to robot controllers: one JSON line per detection per frame, the schema of
//! `deskrange solve`'s results, over TCP (every connected client gets every line) or UDP (one
//! datagram per line to a target address).

use std::io::Write as _;
use std::net::{Ipv4Addr, Ipv6Addr, SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use crate::formats::ResultRecord;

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

/// Where results go.
#[derive(Debug)]
pub enum ResultOutput {
    /// A TCP server.
    Tcp {
        /// The bound address.
        address: SocketAddr,
        /// Connected clients.
        clients: Arc<Mutex<Vec<TcpStream>>>,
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

impl ResultOutput {
    /// Serve results on `addr` (e.g. `127.0.0.1:7000`; port 0 picks one).
    ///
    /// # Errors
    /// The port cannot be bound.
    pub fn tcp(addr: SocketAddr) -> Result<Self, OutputError> {
        let listener =
            TcpListener::bind(addr).map_err(|source| OutputError::Listen { addr, source })?;
        let address = listener
            .local_addr()
            .map_err(|source| OutputError::LocalAddr { addr, source })?;
        let clients: Arc<Mutex<Vec<TcpStream>>> = Arc::default();
        let accepted = clients.clone();
        std::thread::Builder::new()
            .name("deskrange-results-tcp".to_owned())
            .spawn(move || {
                for stream in listener.incoming().flatten() {
                    // A client too slow to take a line within 200 ms is dropped, so it can
                    // never stall the pipeline.
                    let _ = stream.set_write_timeout(Some(Duration::from_millis(200)));
                    let _ = stream.set_nodelay(true);
                    accepted
                        .lock()
                        .unwrap_or_else(PoisonError::into_inner)
                        .push(stream);
                }
            })
            .map_err(OutputError::Thread)?;
        Ok(Self::Tcp { address, clients })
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

    /// How many TCP clients are connected (0 for UDP).
    pub fn client_count(&self) -> usize {
        match self {
            Self::Tcp { clients, .. } => {
                clients.lock().unwrap_or_else(PoisonError::into_inner).len()
            }
            Self::Udp { .. } => 0,
        }
    }

    /// Send one frame's results.
    ///
    /// # Errors
    /// Serialisation (never for valid records).
    pub fn send(&self, records: &[ResultRecord], stats: &OutputStats) -> Result<(), OutputError> {
        for r in records {
            let mut line = serde_json::to_string(r)?;
            line.push('\n');
            match self {
                Self::Tcp { clients, .. } => {
                    let mut clients = clients.lock().unwrap_or_else(PoisonError::into_inner);
                    let before = clients.len();
                    clients.retain_mut(|c| c.write_all(line.as_bytes()).is_ok());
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
        Ok(())
    }
}
