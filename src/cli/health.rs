//! `hiermap health`: asks a server whether it is serving (`GET /api/health`), for container
//! health checks that have no HTTP client to hand. Exit 0 when it answers 200, 1 otherwise.

use std::io::{Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::time::Duration;

#[derive(clap::Args, Clone, Debug)]
pub struct HealthArgs {
    /// The server's address (`host:port`; the one `serve` listens on).
    #[arg(long, env = "HIERMAP_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: String,
    /// Seconds to wait for the answer (1 to 60).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u64).range(1..=60))]
    pub timeout_s: u64,
}

pub fn run(args: HealthArgs) -> i32 {
    match ask(&args) {
        Ok(200) => 0,
        Ok(status) => {
            eprintln!("hiermap health: {} answered {status}", args.addr);
            1
        }
        Err(e) => {
            eprintln!("hiermap health: {}: {e}", args.addr);
            1
        }
    }
}

/// The status of `GET /api/health`. A server bound to every interface (`0.0.0.0`) is asked
/// on loopback, where it answers to `localhost`.
fn ask(args: &HealthArgs) -> std::io::Result<u16> {
    let timeout = Duration::from_secs(args.timeout_s);
    let port = args.addr.rsplit_once(':').map_or("8080", |(_, p)| p);
    let host = match args.addr.rsplit_once(':').map(|(h, _)| h) {
        Some("0.0.0.0" | "[::]" | "") | None => "127.0.0.1",
        Some(h) => h,
    };
    let addr = format!("{host}:{port}")
        .to_socket_addrs()?
        .next()
        .ok_or_else(|| std::io::Error::other("no address"))?;
    let mut s = TcpStream::connect_timeout(&addr, timeout)?;
    s.set_read_timeout(Some(timeout))?;
    s.set_write_timeout(Some(timeout))?;
    write!(
        s,
        "GET /api/health HTTP/1.1\r\nHost: localhost:{port}\r\nConnection: close\r\n\r\n"
    )?;
    let mut head = [0u8; 64];
    let mut n = 0;
    while n < 12 {
        let got = s.read(&mut head[n..])?;
        if got == 0 {
            break;
        }
        n += got;
    }
    let line = String::from_utf8_lossy(&head[..n]);
    line.split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .ok_or_else(|| std::io::Error::other(format!("not an HTTP answer: {line:?}")))
}
