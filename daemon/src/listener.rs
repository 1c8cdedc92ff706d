//! Accepting TCP connections within a file-descriptor budget, for the HTTP server and the
//! Beast output.
//!
//! A box with a serial port, a database and a METAR client must never run out of file
//! descriptors because of its network clients: each server has a cap on its connections
//! (`serve.http_max_connections`, `serve.beast_max_clients`), and when `accept` itself
//! fails for want of descriptors (EMFILE, ENFILE) or memory (ENOBUFS, ENOMEM) the loop
//! backs off and retries instead of spinning, counting every failure and logging it once
//! per [`LOG_EVERY`] (the pattern of nginx's "accept() failed (24: Too many open files)"
//! with its `accept_mutex_delay`).
//!
//! Layer: mechanism below the servers (http, beast_out).
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::net::{TcpListener, TcpStream};

use crate::telemetry::{Counter, Registry};

/// How long the accept loop sleeps after running out of descriptors.
pub const BACKOFF: Duration = Duration::from_millis(100);
/// At most one log line per this interval about failing accepts.
pub const LOG_EVERY: Duration = Duration::from_secs(10);

/// Accept failures and sheddings of one server, registered (label `server`).
#[derive(Debug, Default)]
pub struct AcceptStats {
    /// `accept` failed for want of file descriptors or memory.
    pub resource_errors: Counter,
    /// Connections closed at once because the server was at its cap.
    pub refused_at_cap: Counter,
    /// Connections closed to make room (the oldest that had not sent a request yet).
    pub evicted: Counter,
}

impl AcceptStats {
    pub fn register(r: &Registry, server: &'static str) -> Arc<Self> {
        Arc::new(AcceptStats {
            resource_errors: r.counter_with("trajaird_accept_resource_errors_total", "Accepts that failed for want of file descriptors or memory (the loop backs off).", &[("server", server)], None),
            refused_at_cap: r.counter_with("trajaird_connections_refused_total", "Connections closed at accept because the server was at its cap.", &[("server", server)], None),
            evicted: r.counter_with("trajaird_connections_evicted_total", "Idle connections (no request yet) closed to make room at the cap.", &[("server", server)], None),
        })
    }
}

/// Whether an accept error means "out of descriptors or memory" (back off) rather than a
/// failure of one connection (ECONNABORTED and the like: just go on).
pub fn is_resource_error(e: &std::io::Error) -> bool {
    matches!(e.raw_os_error(), Some(libc::EMFILE | libc::ENFILE | libc::ENOBUFS | libc::ENOMEM))
}

/// `listener.accept()` that never returns a resource error: it sleeps [`BACKOFF`] and
/// retries, calling `on_pressure` so the caller can free a descriptor (evict an idle
/// client), and logs once per [`LOG_EVERY`].
pub struct Acceptor {
    listener: TcpListener,
    what: &'static str,
    pub stats: Arc<AcceptStats>,
    last_log: Option<Instant>,
    since_log: u64,
}

impl Acceptor {
    pub fn new(listener: TcpListener, what: &'static str, stats: Arc<AcceptStats>) -> Self {
        Acceptor { listener, what, stats, last_log: None, since_log: 0 }
    }

    pub async fn accept(&mut self, mut on_pressure: impl FnMut()) -> (TcpStream, SocketAddr) {
        loop {
            match self.listener.accept().await {
                Ok(c) => return c,
                Err(e) if is_resource_error(&e) => {
                    self.stats.resource_errors.inc();
                    self.since_log += 1;
                    if self.last_log.is_none_or(|t| t.elapsed() >= LOG_EVERY) {
                        tracing::warn!(server = self.what, error = %e, failures = self.since_log,
                            "cannot accept connections (out of file descriptors or memory); backing off");
                        self.last_log = Some(Instant::now());
                        self.since_log = 0;
                    }
                    on_pressure();
                    tokio::time::sleep(BACKOFF).await;
                }
                Err(e) => {
                    tracing::debug!(server = self.what, error = %e, "accept failed for one connection");
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn descriptor_and_memory_errors_are_resource_errors_others_are_not() {
        for code in [libc::EMFILE, libc::ENFILE, libc::ENOBUFS, libc::ENOMEM] {
            assert!(is_resource_error(&std::io::Error::from_raw_os_error(code)));
        }
        for code in [libc::ECONNABORTED, libc::EINTR, libc::EPERM] {
            assert!(!is_resource_error(&std::io::Error::from_raw_os_error(code)));
        }
    }
}
