//! The accept loop: HTTP/1.1 connections served by hyper with a header-read timeout (which
//! also bounds the idle wait between keep-alive requests), a cap on open connections (the
//! oldest connection not serving a request is closed to make room), and accept errors
//! (EMFILE, ENFILE, a reset before accept) that pause the loop instead of spinning or ending it.

use axum::Router;
use axum::body::Body;
use hyper::body::Incoming;
use hyper_util::rt::{TokioIo, TokioTimer};
use std::collections::BTreeMap;
use std::pin::Pin;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};
use tokio::net::TcpListener;
use tokio::sync::{Notify, watch};
use tower::ServiceExt;

/// Limits of the connection layer.
#[derive(Clone, Copy, Debug)]
pub struct ConnLimits {
    /// Time a client has to send a whole request head, from its connection (or the end of
    /// its previous response on a kept-alive connection) on.
    pub header_timeout: Duration,
    /// Open connections at most.
    pub max_connections: usize,
}

impl Default for ConnLimits {
    fn default() -> Self {
        ConnLimits {
            header_timeout: Duration::from_secs(10),
            max_connections: 4096,
        }
    }
}

/// How long the loop pauses after an accept error that is about resources (too many open
/// files): the pending connection stays in the backlog until a descriptor is free.
const ACCEPT_PAUSE: Duration = Duration::from_millis(50);

/// A connection as the cap sees it: requests it is serving now (a response whose body is
/// still being sent counts), and how to ask it to close.
struct Entry {
    busy: Arc<AtomicUsize>,
    close: Arc<Notify>,
    opened: Instant,
}

/// A connection gets at least this long to send its head before it can be closed to make
/// room (a client's request in flight is not taken for an idle connection).
const MIN_AGE: Duration = Duration::from_millis(50);

/// What the cap says of one more connection.
#[derive(Debug, PartialEq)]
enum Room {
    Yes,
    /// The oldest idle connection can be closed at this time.
    At(Instant),
    /// Every open connection is serving a request.
    No,
}

#[derive(Default)]
struct Conns {
    open: Mutex<BTreeMap<u64, Entry>>,
    next: AtomicUsize,
    /// Connection tasks still running (evicted ones included, until they end).
    alive: AtomicUsize,
    ended: Notify,
}

impl Conns {
    /// Makes room for one more connection under `cap`: closes the oldest idle one if need
    /// be (once it is [`MIN_AGE`] old).
    fn make_room(&self, cap: usize, now: Instant) -> Room {
        let mut open = self.open.lock().expect("connections");
        if open.len() < cap {
            return Room::Yes;
        }
        let idle = open
            .iter()
            .find(|(_, e)| e.busy.load(Ordering::SeqCst) == 0)
            .map(|(k, e)| (*k, e.opened + MIN_AGE));
        match idle {
            Some((k, at)) if at <= now => {
                if let Some(e) = open.remove(&k) {
                    e.close.notify_one();
                }
                Room::Yes
            }
            Some((_, at)) => Room::At(at),
            None => Room::No,
        }
    }

    fn add(self: &Arc<Self>) -> (u64, Arc<AtomicUsize>, Arc<Notify>) {
        let k = self.next.fetch_add(1, Ordering::Relaxed) as u64;
        let busy = Arc::new(AtomicUsize::new(0));
        let close = Arc::new(Notify::new());
        self.open.lock().expect("connections").insert(
            k,
            Entry {
                busy: busy.clone(),
                close: close.clone(),
                opened: Instant::now(),
            },
        );
        self.alive.fetch_add(1, Ordering::SeqCst);
        (k, busy, close)
    }

    fn remove(&self, k: u64) {
        self.open.lock().expect("connections").remove(&k);
        self.alive.fetch_sub(1, Ordering::SeqCst);
        self.ended.notify_waiters();
    }

    pub fn len(&self) -> usize {
        self.open.lock().expect("connections").len()
    }
}

/// Counts a request as being served until its response body is dropped.
struct Busy(Arc<AtomicUsize>);

impl Busy {
    fn new(c: &Arc<AtomicUsize>) -> Self {
        c.fetch_add(1, Ordering::SeqCst);
        Busy(c.clone())
    }
}

impl Drop for Busy {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

/// A response body that keeps its connection counted as busy while it is sent (an event
/// stream is a request being served, not an idle connection).
struct Counted {
    inner: Body,
    _busy: Busy,
}

impl http_body::Body for Counted {
    type Data = axum::body::Bytes;
    type Error = axum::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<Self::Data>, Self::Error>>> {
        Pin::new(&mut self.inner).poll_frame(cx)
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> http_body::SizeHint {
        self.inner.size_hint()
    }
}

/// Serves `router` on `listener` until `stop` turns true; then open connections finish
/// their requests and close, and this returns once they all have (or `drain` has passed).
pub async fn run(
    listener: TcpListener,
    router: Router,
    limits: ConnLimits,
    mut stop: watch::Receiver<bool>,
    drain: Duration,
) {
    let conns = Arc::new(Conns::default());
    let mut builder = hyper::server::conn::http1::Builder::new();
    builder
        .timer(TokioTimer::new())
        .header_read_timeout(limits.header_timeout)
        .keep_alive(true);
    let builder = Arc::new(builder);
    let mut last_warned: Option<Instant> = None;
    loop {
        let accepted = tokio::select! {
            r = listener.accept() => r,
            _ = stop.wait_for(|s| *s) => break,
        };
        let (sock, _peer) = match accepted {
            Ok(x) => x,
            Err(e) => {
                // A connection reset before it was accepted is that client's problem; out of
                // descriptors is the server's: wait for some to be freed (no busy loop).
                if !matches!(
                    e.kind(),
                    std::io::ErrorKind::ConnectionAborted | std::io::ErrorKind::ConnectionReset
                ) {
                    if last_warned.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
                        tracing::warn!(error = %e, open = conns.len(), "accepting a connection");
                        last_warned = Some(Instant::now());
                    }
                    tokio::time::sleep(ACCEPT_PAUSE).await;
                }
                continue;
            }
        };
        let room = loop {
            match conns.make_room(limits.max_connections, Instant::now()) {
                Room::At(t) => tokio::time::sleep_until(t.into()).await,
                r => break r,
            }
        };
        if room == Room::No {
            // Every connection is serving a request: this one is closed unanswered.
            drop(sock);
            continue;
        }
        let _ = sock.set_nodelay(true);
        let (key, busy, close) = conns.add();
        let router = router.clone();
        let busy_now = busy.clone();
        let svc = hyper::service::service_fn(move |req: hyper::Request<Incoming>| {
            let guard = Busy::new(&busy);
            let call = router.clone().oneshot(req.map(Body::new));
            async move {
                let res = call.await?;
                Ok::<_, std::convert::Infallible>(res.map(|b| Body::new(Counted { inner: b, _busy: guard })))
            }
        });
        let (builder, conns, mut stop) = (builder.clone(), conns.clone(), stop.clone());
        tokio::spawn(async move {
            let conn = builder.serve_connection(TokioIo::new(sock), svc);
            let mut conn = std::pin::pin!(conn);
            let ended = tokio::select! {
                _ = conn.as_mut() => true,
                _ = close.notified() => false,
                _ = stop.wait_for(|s| *s) => false,
            };
            // Not serving a request (a head not yet complete, or idle between requests):
            // closed at once (hyper's graceful shutdown would wait for a first request's
            // head up to the header timeout); serving: it finishes the request, then closes.
            if !ended && busy_now.load(Ordering::SeqCst) > 0 {
                conn.as_mut().graceful_shutdown();
                let _ = conn.await;
            }
            conns.remove(key);
        });
    }
    drop(listener);
    let deadline = Instant::now() + drain;
    while conns.alive.load(Ordering::SeqCst) > 0 && Instant::now() < deadline {
        let _ = tokio::time::timeout(Duration::from_millis(50), conns.ended.notified()).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cap_closes_the_oldest_idle_connection_and_refuses_when_all_are_busy() {
        let conns = Arc::new(Conns::default());
        let (_, busy0, _) = conns.add();
        let (_, _, close1) = conns.add();
        let now = Instant::now();
        assert_eq!(conns.make_room(3, now), Room::Yes);
        let _b = Busy::new(&busy0);
        // Full: the oldest idle one (the second) is told to close, once it had its time.
        assert!(matches!(conns.make_room(2, now), Room::At(_)));
        assert_eq!(conns.make_room(2, now + MIN_AGE), Room::Yes);
        assert_eq!(conns.len(), 1);
        let told = close1.notified();
        let waker = futures_util::task::noop_waker();
        let mut cx = Context::from_waker(&waker);
        assert!(std::pin::pin!(told).poll(&mut cx).is_ready());
        // Only a busy one left under a cap of 1: no room.
        assert_eq!(conns.make_room(1, now + MIN_AGE), Room::No);
    }
}
