//! TLS on the results server (`live --serve-tcp … --serve-tls-cert/--serve-tls-key
//! [--serve-tls-client-ca]`), against a rustls client with certificates made here by `rcgen`: a
//! client that trusts the server's CA (and sends the token) gets every line; a plain-TCP client,
//! a wrong token, no client certificate or one from another CA are dropped and counted; the
//! `live` command end to end; bad PEM files named.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use std::io::{BufRead as _, BufReader, Write as _};
use std::net::TcpStream;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use deskrange::live::results_tls::server_config;
use deskrange::live::robot::{Access, OutputStats, ResultOutput};
use rustls::pki_types::ServerName;

use crate::zenoh_tls::Pki;

type TlsClient = rustls::StreamOwned<rustls::ClientConnection, TcpStream>;

#[allow(deprecated, reason = "the server's provider, ring")]
fn provider() -> Arc<rustls::crypto::CryptoProvider> {
    Arc::new(rustls::crypto::ring::default_provider())
}

/// A TLS client of `address` trusting `ca`, with `identity` (cert, key) when given.
fn tls_client(address: &str, ca: &Path, identity: Option<(&Path, &Path)>) -> TlsClient {
    let mut roots = rustls::RootCertStore::empty();
    for c in rustls_pemfile::certs(&mut BufReader::new(std::fs::File::open(ca).unwrap())) {
        roots.add(c.unwrap()).unwrap();
    }
    let builder = rustls::ClientConfig::builder_with_provider(provider())
        .with_safe_default_protocol_versions()
        .unwrap()
        .with_root_certificates(roots);
    let config = match identity {
        None => builder.with_no_client_auth(),
        Some((cert, key)) => {
            let chain =
                rustls_pemfile::certs(&mut BufReader::new(std::fs::File::open(cert).unwrap()))
                    .collect::<Result<Vec<_>, _>>()
                    .unwrap();
            let key =
                rustls_pemfile::private_key(&mut BufReader::new(std::fs::File::open(key).unwrap()))
                    .unwrap()
                    .unwrap();
            builder.with_client_auth_cert(chain, key).unwrap()
        }
    };
    let conn =
        rustls::ClientConnection::new(Arc::new(config), ServerName::try_from("localhost").unwrap())
            .unwrap();
    let tcp = TcpStream::connect(address).unwrap();
    tcp.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    rustls::StreamOwned::new(conn, tcp)
}

/// Wait (consumer-paced: for the server to have admitted or refused) until `done`.
fn wait_until(what: &str, mut done: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while !done() {
        assert!(Instant::now() < deadline, "{what}: never");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Whether the server closed `stream` on us without a results line (it may have sent a TLS
/// alert first): read to its end or its error.
fn refused(mut stream: impl std::io::Read) -> bool {
    let mut got = Vec::new();
    let _ = stream.read_to_end(&mut got);
    !String::from_utf8_lossy(&got).contains("frame")
}

#[test]
fn tls_clients_get_every_line_and_the_others_are_dropped() {
    let dir = tempfile::tempdir().unwrap();
    let pki = Pki::new(dir.path(), "results");
    let (cert, key) = pki.issue(dir.path(), "server", &["localhost"]);
    let config = server_config(&cert, &key, None).unwrap();
    let out = ResultOutput::tcp_serving(
        "127.0.0.1:0".parse().unwrap(),
        Access {
            token: Some("s3cret".to_owned()),
            tls: Some(config),
        },
    )
    .unwrap();
    let ResultOutput::Tcp { address, .. } = &out else {
        unreachable!()
    };
    let address = address.to_string();
    let stats = OutputStats::default();

    let mut good = tls_client(&address, &pki.ca, None);
    good.write_all(b"s3cret\n").unwrap();
    good.flush().unwrap();
    wait_until("the TLS client admitted", || out.client_count() == 1);
    // Plain TCP with the right token: not a TLS handshake.
    let mut plain = TcpStream::connect(&address).unwrap();
    plain
        .set_read_timeout(Some(Duration::from_secs(30)))
        .unwrap();
    plain.write_all(b"s3cret\n").unwrap();
    // TLS with a wrong token.
    let mut wrong = tls_client(&address, &pki.ca, None);
    wrong.write_all(b"guess\n").unwrap();
    wrong.flush().unwrap();
    wait_until("both refused", || out.refused_count() == 2);
    assert!(refused(&mut plain), "the plain client got data");
    assert!(refused(&mut wrong), "the wrong token got data");

    for i in 0..50 {
        out.send_line(&format!("{{\"frame\":{i}}}\n"), &stats);
    }
    let mut lines = BufReader::new(&mut good).lines();
    for i in 0..50 {
        assert_eq!(lines.next().unwrap().unwrap(), format!("{{\"frame\":{i}}}"));
    }
    assert_eq!(out.client_count(), 1);
}

#[test]
fn mutual_tls_asks_for_a_certificate_from_its_ca() {
    let dir = tempfile::tempdir().unwrap();
    let pki = Pki::new(dir.path(), "cell");
    let other = Pki::new(dir.path(), "other");
    let (cert, key) = pki.issue(dir.path(), "server", &["localhost"]);
    let (robot_cert, robot_key) = pki.issue(dir.path(), "robot", &["robot"]);
    let (stranger_cert, stranger_key) = other.issue(dir.path(), "stranger", &["robot"]);
    let out = ResultOutput::tcp_serving(
        "127.0.0.1:0".parse().unwrap(),
        Access {
            token: None,
            tls: Some(server_config(&cert, &key, Some(&pki.ca)).unwrap()),
        },
    )
    .unwrap();
    let ResultOutput::Tcp { address, .. } = &out else {
        unreachable!()
    };
    let address = address.to_string();
    // The client finishes its side of the handshake on its first read or write.
    let mut none = tls_client(&address, &pki.ca, None);
    let _ = none.flush();
    let mut stranger = tls_client(&address, &pki.ca, Some((&stranger_cert, &stranger_key)));
    let _ = stranger.flush();
    wait_until("both refused", || out.refused_count() == 2);
    assert!(refused(&mut none));
    assert!(refused(&mut stranger));
    let mut robot = tls_client(&address, &pki.ca, Some((&robot_cert, &robot_key)));
    while robot.conn.is_handshaking() {
        robot.conn.complete_io(&mut robot.sock).unwrap();
    }
    wait_until("the robot admitted", || out.client_count() == 1);
    out.send_line("{\"frame\":0}\n", &OutputStats::default());
    let mut line = String::new();
    BufReader::new(&mut robot).read_line(&mut line).unwrap();
    assert_eq!(line, "{\"frame\":0}\n");
    assert_eq!(out.refused_count(), 2);
}

#[test]
fn bad_pem_files_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let pki = Pki::new(dir.path(), "results");
    let (cert, key) = pki.issue(dir.path(), "server", &["localhost"]);
    let (_, other_key) = pki.issue(dir.path(), "other", &["localhost"]);
    let empty = dir.path().join("empty.pem");
    std::fs::write(&empty, "not a certificate\n").unwrap();
    let e = server_config(&empty, &key, None).unwrap_err().to_string();
    assert!(e.contains("empty.pem: no PEM certificate"), "{e}");
    let e = server_config(&cert, &empty, None).unwrap_err().to_string();
    assert!(e.contains("empty.pem: no PEM private key"), "{e}");
    let e = server_config(&cert, &dir.path().join("gone.pem"), None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("gone.pem"), "{e}");
    // A key that is not the certificate's.
    let e = server_config(&cert, &other_key, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("other-key.pem"), "{e}");
    let e = server_config(&cert, &key, Some(&empty))
        .unwrap_err()
        .to_string();
    assert!(e.contains("empty.pem: no PEM certificate"), "{e}");
}

/// `deskrange live --serve-tcp 0 --serve-tls-cert … --serve-tls-key …` on the demo replay: it
/// says `tls://`, and a TLS client trusting the CA reads its JSON lines.
#[test]
fn live_serves_its_lines_over_tls() {
    let dir = tempfile::tempdir().unwrap();
    let pki = Pki::new(dir.path(), "results");
    let (cert, key) = pki.issue(dir.path(), "server", &["localhost"]);
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut live = crate::helpers::spawn_announcing(
        std::process::Command::new(env!("CARGO_BIN_EXE_deskrange"))
            .args(["live", "--replay"])
            .arg(root.join("assets/demo"))
            .args(["--replay-fps", "10", "--profile"])
            .arg(root.join("assets/demo/profile.toml"))
            .args(["--backend", "workspace", "--no-hands", "--background"])
            .arg(root.join("assets/demo/background/empty.png"))
            .args(["--serve-tcp", "0", "--frames", "40", "--serve-tls-cert"])
            .arg(&cert)
            .arg("--serve-tls-key")
            .arg(&key),
        "serving results on tls://",
    );
    let address = live
        .announced
        .recv_timeout(Duration::from_secs(120))
        .unwrap();
    let client = tls_client(&address, &pki.ca, None);
    let frames: Vec<u64> = BufReader::new(client)
        .lines()
        .map_while(Result::ok)
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(&l).unwrap()["frame"]
                .as_u64()
                .unwrap()
        })
        .collect();
    let status = live.child.wait().unwrap();
    let log = live.stderr.join().unwrap();
    assert!(status.success(), "{log}");
    assert!(!frames.is_empty(), "no line over TLS: {log}");
    assert!(frames.windows(2).all(|w| w[1] > w[0]), "{frames:?}");
}
