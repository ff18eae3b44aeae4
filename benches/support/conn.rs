//! A small keep-alive HTTP/1.1 client for the load benchmarks: requests are written whole,
//! responses read with Content-Length or chunked bodies.

use std::net::SocketAddr;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// One keep-alive HTTP/1.1 connection.
pub struct Conn {
    addr: SocketAddr,
    stream: Option<TcpStream>,
    buf: Vec<u8>,
}

/// A response: its status and body.
pub struct Reply {
    pub status: u16,
    pub body: Vec<u8>,
}

/// Reads more of the response into `buf`.
async fn read_more(s: &mut TcpStream, buf: &mut Vec<u8>) -> Result<(), String> {
    let mut chunk = [0u8; 16 * 1024];
    let n = s.read(&mut chunk).await.map_err(|e| format!("read: {e}"))?;
    if n == 0 {
        return Err("the server closed the connection within a body".into());
    }
    buf.extend_from_slice(&chunk[..n]);
    Ok(())
}

/// Where the line starting at `buf[at..]` ends (its CRLF), reading more as needed.
async fn line_end(s: &mut TcpStream, buf: &mut Vec<u8>, at: usize) -> Result<usize, String> {
    loop {
        if let Some(i) = find(&buf[at..], b"\r\n") {
            return Ok(at + i);
        }
        if buf.len() - at > 1024 {
            return Err("a chunk line over 1 KiB".into());
        }
        read_more(s, buf).await?;
    }
}

/// A chunked body starting at `buf[start..]` (RFC 9112 §7.1), taken out of `buf`. A body cut
/// off before its last chunk is an error, as it is to any client.
async fn read_chunked(s: &mut TcpStream, buf: &mut Vec<u8>, start: usize) -> Result<Vec<u8>, String> {
    let mut body = Vec::new();
    let mut at = start;
    loop {
        let size_end = line_end(s, buf, at).await?;
        let line = std::str::from_utf8(&buf[at..size_end]).map_err(|_| "a chunk size not UTF-8")?;
        let hex = line.split(';').next().unwrap_or("").trim();
        let size = usize::from_str_radix(hex, 16).map_err(|_| format!("a bad chunk size '{hex}'"))?;
        at = size_end + 2;
        if size == 0 {
            // Trailers (none expected) end with an empty line.
            loop {
                let end = line_end(s, buf, at).await?;
                let empty = end == at;
                at = end + 2;
                if empty {
                    break;
                }
            }
            buf.drain(..at);
            return Ok(body);
        }
        while buf.len() < at + size + 2 {
            read_more(s, buf).await?;
        }
        body.extend_from_slice(&buf[at..at + size]);
        at += size + 2;
        // Keep the buffer short on long bodies.
        buf.drain(..at);
        at = 0;
    }
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

impl Conn {
    pub fn new(addr: SocketAddr) -> Conn {
        Conn {
            addr,
            stream: None,
            buf: Vec::with_capacity(16 * 1024),
        }
    }

    /// Sends a request and reads its response; on any fault the connection is dropped (the
    /// next request opens another).
    pub async fn call(&mut self, request: &[u8]) -> Result<Reply, String> {
        let r = self.exchange(request).await;
        if r.is_err() {
            self.stream = None;
        }
        r
    }

    async fn exchange(&mut self, request: &[u8]) -> Result<Reply, String> {
        if self.stream.is_none() {
            let s = TcpStream::connect(self.addr)
                .await
                .map_err(|e| format!("connect: {e}"))?;
            s.set_nodelay(true).map_err(|e| format!("nodelay: {e}"))?;
            self.stream = Some(s);
            self.buf.clear();
        }
        let s = self.stream.as_mut().expect("connected");
        s.write_all(request).await.map_err(|e| format!("write: {e}"))?;
        // The head.
        let head_end = loop {
            if let Some(i) = find(&self.buf, b"\r\n\r\n") {
                break i + 4;
            }
            if self.buf.len() > 64 * 1024 {
                return Err("a response head over 64 KiB".into());
            }
            let mut chunk = [0u8; 16 * 1024];
            let n = s.read(&mut chunk).await.map_err(|e| format!("read: {e}"))?;
            if n == 0 {
                return Err("the server closed the connection".into());
            }
            self.buf.extend_from_slice(&chunk[..n]);
        };
        let head = std::str::from_utf8(&self.buf[..head_end]).map_err(|_| "a response head not UTF-8")?;
        let status: u16 = head
            .split(' ')
            .nth(1)
            .and_then(|c| c.parse().ok())
            .ok_or_else(|| format!("a bad status line: {}", head.lines().next().unwrap_or("")))?;
        let mut length = None;
        let mut chunked = false;
        let mut close = false;
        for line in head.split("\r\n").skip(1) {
            if let Some((k, v)) = line.split_once(':') {
                let (k, v) = (k.trim(), v.trim());
                if k.eq_ignore_ascii_case("content-length") {
                    length = v.parse::<usize>().ok();
                } else if k.eq_ignore_ascii_case("transfer-encoding") {
                    if !v.eq_ignore_ascii_case("chunked") {
                        return Err(format!("transfer-encoding {v} is not supported by this client"));
                    }
                    chunked = true;
                } else if k.eq_ignore_ascii_case("connection") && v.eq_ignore_ascii_case("close") {
                    close = true;
                }
            }
        }
        if chunked {
            let body = read_chunked(s, &mut self.buf, head_end).await?;
            if close {
                self.stream = None;
            }
            return Ok(Reply { status, body });
        }
        // 204 and 304 have no body, and need no content-length.
        let length = match length {
            Some(n) => n,
            None if status == 204 || status == 304 => 0,
            None => return Err("a response without content-length".into()),
        };
        while self.buf.len() < head_end + length {
            let mut chunk = [0u8; 16 * 1024];
            let n = s.read(&mut chunk).await.map_err(|e| format!("read: {e}"))?;
            if n == 0 {
                return Err("the server closed the connection within a body".into());
            }
            self.buf.extend_from_slice(&chunk[..n]);
        }
        let body = self.buf[head_end..head_end + length].to_vec();
        self.buf.drain(..head_end + length);
        if close {
            self.stream = None;
        }
        Ok(Reply { status, body })
    }
}
