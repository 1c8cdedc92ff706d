//! The HTTP server's connections: hyper's HTTP/1.1 over each accepted socket, under limits
//! that keep a box on the open internet (or a LAN with a misbehaving client) serving.
//!
//! - at most `max_connections` at once: at the cap, the oldest connection that has not sent
//!   a request yet is closed to make room (a silent or slowloris socket), and if every one
//!   is serving, the new connection is closed; both are counted;
//! - `header_timeout`: a request's head must arrive within it, and an idle keep-alive
//!   connection is closed after it (hyper 1.13 starts this timer whenever it waits for a
//!   request head, the first or the next);
//! - `write_timeout`: a response write (an SSE stream to a client that stopped reading, say)
//!   that makes no progress for this long closes the connection;
//! - graceful shutdown: new connections stop, each connection finishes the request it is
//!   serving, within [`SHUTDOWN_GRACE`].
//!
//! axum's own `serve` has none of these limits, hence this loop (the `Router` is still the
//! service).
use std::future::Future;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::TcpStream;
use tokio::sync::{watch, Notify};
use tower::ServiceExt;

use crate::listener::Acceptor;
use crate::telemetry::Gauge;

/// Time given to open connections to finish at shutdown.
pub const SHUTDOWN_GRACE: Duration = Duration::from_secs(2);

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub max_connections: usize,
    pub header_timeout: Duration,
    pub write_timeout: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Limits { max_connections: 256, header_timeout: Duration::from_secs(10), write_timeout: Duration::from_secs(30) }
    }
}

struct Entry {
    id: u64,
    accepted: Instant,
    /// Set when the connection's first request head arrived.
    served: Arc<AtomicBool>,
    close: Arc<Notify>,
}

/// The open connections, for the cap and for eviction.
#[derive(Default)]
struct Open {
    entries: Mutex<Vec<Entry>>,
    next_id: AtomicU64,
}

impl Open {
    fn len(&self) -> usize {
        self.entries.lock().unwrap_or_else(|e| e.into_inner()).len()
    }

    /// Closes the oldest connection that has not sent a request; false if there is none.
    /// It leaves the count at once (its task ends when it next runs).
    fn evict_idle(&self) -> bool {
        let mut entries = self.entries.lock().unwrap_or_else(|e| e.into_inner());
        let victim = entries
            .iter()
            .enumerate()
            .filter(|(_, e)| !e.served.load(Ordering::Relaxed))
            .min_by_key(|(_, e)| e.accepted)
            .map(|(i, _)| i);
        match victim {
            Some(i) => {
                entries.swap_remove(i).close.notify_one();
                true
            }
            None => false,
        }
    }

    fn add(&self) -> (u64, Arc<AtomicBool>, Arc<Notify>) {
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        let (served, close) = (Arc::new(AtomicBool::new(false)), Arc::new(Notify::new()));
        let mut entries = self.entries.lock().unwrap_or_else(|e| e.into_inner());
        entries.push(Entry { id, accepted: Instant::now(), served: served.clone(), close: close.clone() });
        (id, served, close)
    }

    fn remove(&self, id: u64) {
        self.entries.lock().unwrap_or_else(|e| e.into_inner()).retain(|e| e.id != id);
    }
}

/// Serves `router` on the acceptor's socket until `shutdown` completes, then closes
/// gracefully. `open_gauge` is kept at the number of open connections.
pub async fn serve(
    mut acceptor: Acceptor,
    router: Router,
    limits: Limits,
    open_gauge: Gauge,
    shutdown: impl Future<Output = ()> + Send + 'static,
) {
    let open = Arc::new(Open::default());
    let (stop_tx, stop_rx) = watch::channel(false);
    let mut tasks = tokio::task::JoinSet::new();
    tokio::pin!(shutdown);
    loop {
        let (stream, _peer) = tokio::select! {
            // Out of descriptors: free a few held by silent sockets, so the backlog drains.
            c = acceptor.accept(|| for _ in 0..16 { if !open.evict_idle() { break } }) => c,
            () = &mut shutdown => break,
        };
        // Reap finished connection tasks as we go.
        while tasks.try_join_next().is_some() {}
        if open.len() >= limits.max_connections.max(1) {
            if open.evict_idle() {
                acceptor.stats.evicted.inc();
            } else {
                acceptor.stats.refused_at_cap.inc();
                drop(stream);
                continue;
            }
        }
        let (id, served, close) = open.add();
        open_gauge.set_u64(open.len() as u64);
        let (router, open, gauge, mut stop) = (router.clone(), open.clone(), open_gauge.clone(), stop_rx.clone());
        tasks.spawn(async move {
            let _ = stream.set_nodelay(true);
            let service = hyper::service::service_fn(move |request: hyper::Request<hyper::body::Incoming>| {
                served.store(true, Ordering::Relaxed);
                router.clone().oneshot(request)
            });
            let io = TokioIo::new(StallGuard::new(stream, limits.write_timeout));
            let conn = hyper::server::conn::http1::Builder::new()
                .timer(TokioTimer::new())
                .header_read_timeout(limits.header_timeout)
                .serve_connection(io, service);
            tokio::pin!(conn);
            tokio::select! {
                _ = conn.as_mut() => {}
                () = close.notified() => {}
                () = async { let _ = stop.wait_for(|s| *s).await; } => {
                    conn.as_mut().graceful_shutdown();
                    let _ = tokio::time::timeout(SHUTDOWN_GRACE, conn.as_mut()).await;
                }
            }
            open.remove(id);
            gauge.set_u64(open.len() as u64);
        });
    }
    let _ = stop_tx.send(true);
    let _ = tokio::time::timeout(SHUTDOWN_GRACE + Duration::from_millis(500), async {
        while tasks.join_next().await.is_some() {}
    })
    .await;
    tasks.abort_all();
}

/// A socket whose writes fail with `TimedOut` after making no progress for `limit`.
struct StallGuard {
    inner: TcpStream,
    limit: Duration,
    stalled: Option<Pin<Box<tokio::time::Sleep>>>,
}

impl StallGuard {
    fn new(inner: TcpStream, limit: Duration) -> Self {
        StallGuard { inner, limit, stalled: None }
    }

    fn guard<T>(&mut self, cx: &mut Context<'_>, poll: Poll<std::io::Result<T>>) -> Poll<std::io::Result<T>> {
        match poll {
            Poll::Ready(r) => {
                self.stalled = None;
                Poll::Ready(r)
            }
            Poll::Pending => {
                let limit = self.limit;
                let sleep = self.stalled.get_or_insert_with(|| Box::pin(tokio::time::sleep(limit)));
                if sleep.as_mut().poll(cx).is_ready() {
                    Poll::Ready(Err(std::io::Error::new(std::io::ErrorKind::TimedOut, "client stopped reading")))
                } else {
                    Poll::Pending
                }
            }
        }
    }
}

impl AsyncRead for StallGuard {
    fn poll_read(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_read(cx, buf)
    }
}

impl AsyncWrite for StallGuard {
    fn poll_write(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &[u8]) -> Poll<std::io::Result<usize>> {
        let poll = Pin::new(&mut self.inner).poll_write(cx, buf);
        self.guard(cx, poll)
    }
    fn poll_write_vectored(mut self: Pin<&mut Self>, cx: &mut Context<'_>, bufs: &[std::io::IoSlice<'_>]) -> Poll<std::io::Result<usize>> {
        let poll = Pin::new(&mut self.inner).poll_write_vectored(cx, bufs);
        self.guard(cx, poll)
    }
    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }
    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        let poll = Pin::new(&mut self.inner).poll_flush(cx);
        self.guard(cx, poll)
    }
    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}
