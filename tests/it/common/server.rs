//! The real `hiermap serve` on a random port and a temporary SQLite file, and a small
//! blocking HTTP/1.1 client for it (one connection per request, `Connection: close`;
//! Content-Length and chunked bodies; server-sent events read until the stream ends).

use serde_json::Value;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// How long any one request may take before the test fails.
const IO_TIMEOUT: Duration = Duration::from_secs(30);

/// A running server process. Dropping it kills the process.
pub struct Server {
    pub child: Child,
    /// `127.0.0.1:PORT`.
    pub addr: String,
    pub db: PathBuf,
    /// The lines the server wrote to stdout after its address.
    pub log: std::sync::Arc<std::sync::Mutex<Vec<String>>>,
}

/// A temporary directory with a database file path in it.
pub fn temp_db() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let db = dir.path().join("hiermap.db");
    (dir, db)
}

impl Server {
    /// Starts `hiermap serve --addr 127.0.0.1:0 --db <db> <extra…>` and waits for the address
    /// it prints.
    pub fn start(db: &Path, extra: &[&str]) -> Server {
        Server::start_with_env(db, extra, &[])
    }

    /// [`Server::start`] with more environment variables (`HIERMAP_LOG` is `warn` unless
    /// given).
    pub fn start_with_env(db: &Path, extra: &[&str], env: &[(&str, &str)]) -> Server {
        Server::start_on(&super::base_url(db), db, extra, env)
    }

    /// [`Server::start`] on the SQLite file `db` (a test that reads or edits the file).
    pub fn start_sqlite(db: &Path, extra: &[&str]) -> Server {
        Server::start_on(&format!("sqlite://{}", db.display()), db, extra, &[])
    }

    /// [`Server::start_with_env`] on the base at `url` (`db`: the file it is, if any).
    pub fn start_on(url: &str, db: &Path, extra: &[&str], env: &[(&str, &str)]) -> Server {
        let mut child = Command::new(env!("CARGO_BIN_EXE_hiermap"))
            .args(["serve", "--addr", "127.0.0.1:0", "--db", url])
            .args(extra)
            .env("HIERMAP_LOG", "warn")
            .envs(env.iter().copied())
            .env_remove("HIERMAP_API_TOKEN")
            .env_remove("HIERMAP_ADDR")
            .env_remove("HIERMAP_DB")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("the hiermap binary starts");
        let stdout = child.stdout.take().expect("piped stdout");
        let mut lines = BufReader::new(stdout).lines();
        let addr = loop {
            match lines.next() {
                Some(Ok(line)) => {
                    if let Some(a) = line.strip_prefix("hiermap listening on http://") {
                        break a.trim().to_string();
                    }
                }
                other => {
                    let status = child.wait();
                    panic!("the server ended before listening: {other:?}, {status:?}");
                }
            }
        };
        // Keep draining stdout so the server never blocks on a full pipe.
        let log = std::sync::Arc::new(std::sync::Mutex::new(vec![]));
        let sink = log.clone();
        std::thread::spawn(move || {
            for line in lines.map_while(Result::ok) {
                sink.lock().expect("the log lock").push(line);
            }
        });
        Server {
            child,
            addr,
            db: db.to_path_buf(),
            log,
        }
    }

    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    /// Sends `signal` and waits (with a deadline) for the process to end; its exit status.
    pub fn stop_with(&mut self, signal: i32, within: Duration) -> std::process::ExitStatus {
        // SAFETY: kill(2) on our own child's pid, which is not yet reaped.
        let r = unsafe { libc::kill(self.pid(), signal) };
        assert_eq!(r, 0, "kill({}, {signal})", self.pid());
        let deadline = Instant::now() + within;
        loop {
            if let Some(status) = self.child.try_wait().expect("waiting for the server") {
                return status;
            }
            assert!(
                Instant::now() < deadline,
                "the server did not stop within {within:?} after signal {signal}"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// SIGTERM, then the process must end cleanly.
    pub fn terminate(&mut self) {
        let status = self.stop_with(libc::SIGTERM, Duration::from_secs(20));
        assert!(status.success(), "the server ended with {status:?} after SIGTERM");
    }

    /// SIGKILL: the process dies at once, as in a crash.
    pub fn kill9(&mut self) {
        self.stop_with(libc::SIGKILL, Duration::from_secs(10));
    }
}

impl Api for Server {
    fn request(&self, method: &str, path: &str, headers: &[(&str, &str)], body: Option<&[u8]>) -> Response {
        request(&self.addr, method, path, headers, body)
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Requests to the API, in-process ([`super::app::App`]) or over a socket ([`Server`]).
pub trait Api {
    /// One request; the answer with its body read whole.
    fn request(&self, method: &str, path: &str, headers: &[(&str, &str)], body: Option<&[u8]>) -> Response;

    fn get(&self, path: &str) -> Response {
        self.request("GET", path, &[], None)
    }

    fn delete(&self, path: &str) -> Response {
        self.request("DELETE", path, &[], None)
    }

    /// `POST /api/plans/{id}/cancel`.
    fn cancel(&self, id: i64) -> Response {
        self.request("POST", &format!("/api/plans/{id}/cancel"), &[], None)
    }

    fn post_json(&self, path: &str, body: &Value) -> Response {
        self.post_raw(path, body.to_string().as_bytes())
    }

    fn post_raw(&self, path: &str, body: &[u8]) -> Response {
        self.request("POST", path, &[("Content-Type", "application/json")], Some(body))
    }

    /// Polls `GET path` until `done` holds for its JSON, within `within`; the last answer.
    fn poll(&self, path: &str, within: Duration, done: impl Fn(&Value) -> bool) -> Value {
        let deadline = Instant::now() + within;
        loop {
            let r = self.get(path);
            assert_eq!(r.status, 200, "GET {path}: {}", r.text());
            let v = r.json();
            if done(&v) {
                return v;
            }
            assert!(
                Instant::now() < deadline,
                "GET {path} did not reach the wanted state within {within:?}: {v}"
            );
            std::thread::sleep(Duration::from_millis(15));
        }
    }

    /// Polls the plan until its status is final; the plan.
    fn wait_final(&self, id: i64, within: Duration) -> Value {
        self.poll(&format!("/api/plans/{id}"), within, |v| {
            !matches!(v["status"].as_str(), Some("queued" | "running"))
        })
    }

    /// The server-sent events of `path`, read in order until the stream ends.
    fn events(&self, path: &str) -> (Response, Vec<SseEvent>) {
        let r = self.get(path);
        let events = parse_sse(&r.text());
        (r, events)
    }
}

/// An HTTP response: status, headers (names in lower case), the decoded body.
#[derive(Debug)]
pub struct Response {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl Response {
    pub fn header(&self, name: &str) -> Option<&str> {
        let name = name.to_ascii_lowercase();
        self.headers.iter().find(|(k, _)| *k == name).map(|(_, v)| v.as_str())
    }

    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }

    pub fn json(&self) -> Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}), status {}: {}", self.status, self.text()))
    }

    /// The `{"error": {"code", "message", …}}` of an error answer, checked for shape.
    pub fn error(&self) -> Value {
        assert_eq!(
            self.header("content-type"),
            Some("application/json"),
            "an error answer is JSON: {self:?}"
        );
        let v = self.json();
        let e = v["error"].clone();
        assert!(e["code"].is_string(), "error.code: {v}");
        assert!(
            e["message"].as_str().is_some_and(|m| !m.is_empty()),
            "error.message: {v}"
        );
        e
    }
}

/// One request on a new connection.
pub fn request(addr: &str, method: &str, path: &str, headers: &[(&str, &str)], body: Option<&[u8]>) -> Response {
    let mut s = TcpStream::connect(addr).unwrap_or_else(|e| panic!("connecting to {addr}: {e}"));
    s.set_read_timeout(Some(IO_TIMEOUT)).expect("a read timeout");
    s.set_write_timeout(Some(IO_TIMEOUT)).expect("a write timeout");
    let mut head = format!("{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n");
    for (k, v) in headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    if let Some(b) = body {
        head.push_str(&format!("Content-Length: {}\r\n", b.len()));
    }
    head.push_str("\r\n");
    let mut out = head.into_bytes();
    out.extend_from_slice(body.unwrap_or_default());
    // The server may answer (413) and close before reading a large body: a failed write is
    // fine as long as the answer can be read.
    let _ = s.write_all(&out);
    let mut raw = vec![];
    if let Err(e) = s.read_to_end(&mut raw) {
        assert!(
            !raw.is_empty() && e.kind() == std::io::ErrorKind::ConnectionReset,
            "{method} {path}: reading the answer: {e}"
        );
    }
    parse_response(&raw).unwrap_or_else(|| {
        panic!(
            "{method} {path}: not an HTTP response: {:?}",
            String::from_utf8_lossy(&raw)
        )
    })
}

fn parse_response(raw: &[u8]) -> Option<Response> {
    let end = raw.windows(4).position(|w| w == b"\r\n\r\n")?;
    let head = std::str::from_utf8(&raw[..end]).ok()?;
    let mut lines = head.split("\r\n");
    let status_line = lines.next()?;
    let status = status_line.split(' ').nth(1)?.parse().ok()?;
    let headers: Vec<(String, String)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_string()))
        .collect();
    let rest = &raw[end + 4..];
    let chunked = headers
        .iter()
        .any(|(k, v)| k == "transfer-encoding" && v.eq_ignore_ascii_case("chunked"));
    let body = if chunked {
        dechunk(rest)?
    } else if let Some((_, n)) = headers.iter().find(|(k, _)| k == "content-length") {
        let n: usize = n.parse().ok()?;
        assert!(rest.len() >= n, "a body shorter than its Content-Length");
        rest[..n].to_vec()
    } else {
        rest.to_vec()
    };
    Some(Response { status, headers, body })
}

/// Decodes a chunked body; the stream must end with the last (empty) chunk.
fn dechunk(mut rest: &[u8]) -> Option<Vec<u8>> {
    let mut body = vec![];
    loop {
        let eol = rest.windows(2).position(|w| w == b"\r\n")?;
        let size_text = std::str::from_utf8(&rest[..eol]).ok()?;
        let size = usize::from_str_radix(size_text.split(';').next()?.trim(), 16).ok()?;
        rest = &rest[eol + 2..];
        if size == 0 {
            return Some(body);
        }
        body.extend_from_slice(rest.get(..size)?);
        rest = rest.get(size + 2..)?;
    }
}

/// A server-sent event: its `event:` name and `data:` (lines joined).
#[derive(Clone, Debug)]
pub struct SseEvent {
    pub event: String,
    pub data: String,
}

impl SseEvent {
    pub fn json(&self) -> Value {
        serde_json::from_str(&self.data).unwrap_or_else(|e| panic!("event data is not JSON ({e}): {self:?}"))
    }
}

/// The events of an event-stream text (comments, such as keep-alives, are skipped).
pub fn parse_sse(text: &str) -> Vec<SseEvent> {
    let mut out = vec![];
    for block in text.replace("\r\n", "\n").split("\n\n") {
        let mut event = String::new();
        let mut data: Vec<&str> = vec![];
        for line in block.lines() {
            if let Some(v) = line.strip_prefix("event:") {
                event = v.trim_start().to_string();
            } else if let Some(v) = line.strip_prefix("data:") {
                data.push(v.strip_prefix(' ').unwrap_or(v));
            }
        }
        if !data.is_empty() || !event.is_empty() {
            out.push(SseEvent {
                event: if event.is_empty() { "message".into() } else { event },
                data: data.join("\n"),
            });
        }
    }
    out
}

/// The value of `name` in Prometheus text (a sample line `name value`, labels included in
/// `name` as written).
pub fn metric(text: &str, name: &str) -> Option<f64> {
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.trim().parse().ok())
}
