//! Beast binary TCP output (the "30005" stream feeders and `readsb --net-only` read).
//!
//! Format (shared/docs/reference/daemon.md section 1.4, from flightaware/dump1090
//! `net_io.c` `writeBeastMessage`): `0x1a`, a type byte (`'1'` Mode A/C with 2 data bytes,
//! `'2'` Mode S short with 7, `'3'` Mode S long with 14), a 6-byte big-endian 12 MHz
//! timestamp, one signal byte, then the message; every `0x1a` after the leading one is
//! doubled. An idle stream gets readsb's heartbeat (a zero Mode A/C frame) every
//! [`HEARTBEAT`].
//!
//! Fan-out: frames are encoded once and put on a `tokio::sync::broadcast` channel whose
//! capacity is the per-client queue bound. A client that falls that far behind (its socket
//! is not draining) gets `Lagged`: it is disconnected and counted in
//! `trajaird_beast_clients_dropped_total`, so one slow consumer never holds up the pipeline or
//! the other clients. UAT and GDL 90 frames have no Beast type and are not forwarded.
use crate::listener::AcceptStats;
use crate::telemetry::{Counter, Gauge, Registry};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::AsyncWriteExt;
use tokio::sync::broadcast;

/// readsb `--net-heartbeat` default.
pub const HEARTBEAT: Duration = Duration::from_secs(60);
/// A write that cannot complete this long means the client stopped reading: drop it
/// (while blocked in a write, a client would never see that its queue overflowed).
pub const WRITE_STALL_LIMIT: Duration = Duration::from_secs(10);
const ESCAPE: u8 = 0x1a;
/// The 12 MHz counter is 48 bits on the wire.
pub const TIMESTAMP_MASK: u64 = 0xFFFF_FFFF_FFFF;

/// Beast message types carried on the output.
// Named as the framing module's `FrameKind` names the same three kinds.
#[allow(clippy::enum_variant_names)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BeastType {
    ModeAc,
    ModeSShort,
    ModeSLong,
}

impl BeastType {
    pub fn type_byte(self) -> u8 {
        match self {
            BeastType::ModeAc => b'1',
            BeastType::ModeSShort => b'2',
            BeastType::ModeSLong => b'3',
        }
    }
    /// The Beast type for a payload of `len` bytes.
    pub fn for_len(len: usize) -> Option<Self> {
        match len {
            2 => Some(BeastType::ModeAc),
            7 => Some(BeastType::ModeSShort),
            14 => Some(BeastType::ModeSLong),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EncodeError {
    /// Payload length that no Beast type carries (e.g. a UAT frame).
    NoBeastType { len: usize },
}

impl std::fmt::Display for EncodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EncodeError::NoBeastType { len } => write!(f, "no Beast message type carries {len} data bytes"),
        }
    }
}
impl std::error::Error for EncodeError {}

fn push_escaped(out: &mut Vec<u8>, b: u8) {
    out.push(b);
    if b == ESCAPE {
        out.push(ESCAPE);
    }
}

/// Appends one Beast frame for `data` (2, 7 or 14 bytes) to `out`. The timestamp is cut to
/// its 48 wire bits; `None` sends 0, as dump1090 does for a source without MLAT time.
pub fn encode(timestamp: Option<u64>, signal: Option<u8>, data: &[u8], out: &mut Vec<u8>) -> Result<(), EncodeError> {
    let kind = BeastType::for_len(data.len()).ok_or(EncodeError::NoBeastType { len: data.len() })?;
    out.push(ESCAPE);
    out.push(kind.type_byte());
    let ts = timestamp.unwrap_or(0) & TIMESTAMP_MASK;
    for &b in &ts.to_be_bytes()[2..] {
        push_escaped(out, b);
    }
    push_escaped(out, signal.unwrap_or(0));
    for &b in data {
        push_escaped(out, b);
    }
    Ok(())
}

/// readsb's heartbeat: `1a 31` and nine zero bytes (a Mode A/C frame of zeros).
pub fn heartbeat() -> Vec<u8> {
    let mut out = Vec::with_capacity(11);
    out.extend_from_slice(&[ESCAPE, b'1']);
    out.extend_from_slice(&[0; 9]);
    out
}

/// The Beast output's counters, registered in the daemon's registry.
#[derive(Debug, Clone)]
pub struct BeastCounters {
    pub clients: Gauge,
    pub clients_dropped: Counter,
    pub frames_sent: Counter,
    pub accept: Arc<AcceptStats>,
}

impl BeastCounters {
    pub fn register(r: &Registry) -> Self {
        BeastCounters {
            clients: r.gauge("trajaird_beast_clients", "Beast output clients connected.", Some(("beast_out", "clients"))),
            clients_dropped: r.counter("trajaird_beast_clients_dropped_total", "Beast output clients dropped for being too slow.", Some(("beast_out", "dropped"))),
            frames_sent: r.counter("trajaird_beast_frames_sent_total", "Frames written to Beast output clients.", Some(("beast_out", "frames_sent"))),
            accept: AcceptStats::register(r, "beast"),
        }
    }
}

/// The sending side that the pipeline holds: cheap to clone, never blocks.
#[derive(Clone)]
pub struct BeastHub {
    tx: broadcast::Sender<Arc<[u8]>>,
    counters: BeastCounters,
}

impl BeastHub {
    pub fn new(client_queue: usize, counters: BeastCounters) -> Self {
        let (tx, _) = broadcast::channel(client_queue.max(1));
        BeastHub { tx, counters }
    }

    /// Encodes a frame and queues it for every connected client. Frames without a Beast
    /// type give `Err` (the caller counts them); with no client connected this is a no-op.
    pub fn send(&self, timestamp: Option<u64>, signal: Option<u8>, data: &[u8]) -> Result<(), EncodeError> {
        let mut buf = Vec::with_capacity(2 + 2 * (7 + data.len()));
        encode(timestamp, signal, data, &mut buf)?;
        if self.tx.receiver_count() > 0 {
            let _ = self.tx.send(Arc::from(buf));
        }
        Ok(())
    }

    pub fn clients(&self) -> usize {
        self.tx.receiver_count()
    }
}

/// Accepts Beast clients on `listener` until the task is dropped; at most `max_clients` at
/// once (more are closed at accept and counted), backing off when descriptors run out.
pub async fn serve_on(listener: tokio::net::TcpListener, hub: BeastHub, max_clients: usize, heartbeat_every: Duration, write_stall_limit: Duration) {
    let mut acceptor = crate::listener::Acceptor::new(listener, "Beast output", hub.counters.accept.clone());
    loop {
        let (socket, peer) = acceptor.accept(|| {}).await;
        if hub.counters.clients.get() as usize >= max_clients {
            acceptor.stats.refused_at_cap.inc();
            tracing::debug!(%peer, max_clients, "Beast output at its client cap: connection closed");
            drop(socket);
            continue;
        }
        let rx = hub.tx.subscribe();
        let counters = hub.counters.clone();
        counters.clients.add(1.0);
        tracing::info!(%peer, "Beast output client connected");
        tokio::spawn(async move {
            let reason = run_client(socket, rx, &counters, heartbeat_every, write_stall_limit).await;
            counters.clients.add(-1.0);
            tracing::info!(%peer, reason, "Beast output client gone");
        });
    }
}


async fn run_client(
    mut socket: tokio::net::TcpStream,
    mut rx: broadcast::Receiver<Arc<[u8]>>,
    counters: &BeastCounters,
    heartbeat_every: Duration,
    write_stall_limit: Duration,
) -> &'static str {
    let _ = socket.set_nodelay(true);
    let beat = heartbeat();
    let mut batch = Vec::with_capacity(16 * 1024);
    loop {
        let first = match tokio::time::timeout(heartbeat_every, rx.recv()).await {
            Err(_) => {
                if socket.write_all(&beat).await.is_err() {
                    return "write failed";
                }
                continue;
            }
            Ok(Err(broadcast::error::RecvError::Lagged(_))) => {
                counters.clients_dropped.inc();
                return "too slow: queue overflowed";
            }
            Ok(Err(broadcast::error::RecvError::Closed)) => return "output closed",
            Ok(Ok(frame)) => frame,
        };
        // Coalesce whatever is already queued into one write.
        batch.clear();
        batch.extend_from_slice(&first);
        let mut frames = 1u64;
        while batch.len() < 64 * 1024 {
            match rx.try_recv() {
                Ok(frame) => {
                    batch.extend_from_slice(&frame);
                    frames += 1;
                }
                Err(broadcast::error::TryRecvError::Lagged(_)) => {
                    counters.clients_dropped.inc();
                    return "too slow: queue overflowed";
                }
                Err(_) => break,
            }
        }
        match tokio::time::timeout(write_stall_limit, socket.write_all(&batch)).await {
            Ok(Ok(())) => {}
            Ok(Err(_)) => return "write failed",
            Err(_) => {
                counters.clients_dropped.inc();
                return "too slow: write stalled";
            }
        }
        counters.frames_sent.fetch_add(frames, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::SocketAddr;
    use tokio::io::AsyncReadExt;

    /// An independent Beast reader for the tests: (type, timestamp, signal, data) per frame.
    fn decode_all(mut bytes: &[u8]) -> Vec<(u8, u64, u8, Vec<u8>)> {
        let mut out = Vec::new();
        while !bytes.is_empty() {
            assert_eq!(bytes[0], ESCAPE, "frame must start with 0x1a");
            let kind = bytes[1];
            let len = match kind { b'1' => 2, b'2' => 7, b'3' => 14, k => panic!("type {k:#x}") };
            let mut body = Vec::new();
            let mut i = 2;
            while body.len() < 7 + len {
                let b = bytes[i];
                if b == ESCAPE {
                    assert_eq!(bytes[i + 1], ESCAPE, "lone 0x1a inside a frame");
                    i += 1;
                }
                body.push(b);
                i += 1;
            }
            let ts = body[..6].iter().fold(0u64, |acc, &b| acc << 8 | b as u64);
            out.push((kind, ts, body[6], body[7..].to_vec()));
            bytes = &bytes[i..];
        }
        out
    }

    #[test]
    fn escapes_every_0x1a_after_the_start() {
        let mut out = Vec::new();
        encode(Some(0x1a_00_1a_1a_00_01), Some(0x1a), &[0x1a, 0x02, 0x1a, 0, 0, 0, 0x1a], &mut out).unwrap();
        assert_eq!(
            out,
            vec![0x1a, b'2', 0x1a, 0x1a, 0, 0x1a, 0x1a, 0x1a, 0x1a, 0, 1, 0x1a, 0x1a, 0x1a, 0x1a, 2, 0x1a, 0x1a, 0, 0, 0, 0x1a, 0x1a]
        );
        assert_eq!(decode_all(&out), vec![(b'2', 0x1a_00_1a_1a_00_01, 0x1a, vec![0x1a, 0x02, 0x1a, 0, 0, 0, 0x1a])]);
    }

    #[test]
    fn refuses_payloads_without_a_beast_type_and_cuts_timestamps_to_48_bits() {
        let mut out = Vec::new();
        assert_eq!(encode(None, None, &[0; 18], &mut out), Err(EncodeError::NoBeastType { len: 18 }));
        assert!(out.is_empty());
        encode(Some(u64::MAX), None, &[0x5d; 7], &mut out).unwrap();
        assert_eq!(decode_all(&out)[0].1, TIMESTAMP_MASK);
        assert_eq!(heartbeat(), vec![0x1a, b'1', 0, 0, 0, 0, 0, 0, 0, 0, 0]);
    }

    /// Seeded xorshift so the frame mix is reproducible.
    fn frames(n: usize, seed: u64) -> Vec<(u64, u8, Vec<u8>)> {
        let mut s = seed;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        (0..n)
            .map(|_| {
                let r = next();
                let len = [2usize, 7, 14][(r % 3) as usize];
                // Bias towards 0x1a so escapes are exercised heavily.
                let mut byte = || { let v = next(); if v % 4 == 0 { 0x1a } else { v as u8 } };
                let ts = (0..6).fold(0u64, |acc, _| acc << 8 | byte() as u64);
                let signal = byte();
                (ts, signal, (0..len).map(|_| byte()).collect())
            })
            .collect()
    }

    async fn start(queue: usize, heartbeat_every: Duration) -> (SocketAddr, BeastHub, BeastCounters) {
        let telemetry = BeastCounters::register(&Registry::new());
        let hub = BeastHub::new(queue, telemetry.clone());
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        tokio::spawn(serve_on(listener, hub.clone(), 64, heartbeat_every, Duration::from_millis(300)));
        (addr, hub, telemetry)
    }

    async fn wait_for_clients(hub: &BeastHub, n: usize) {
        for _ in 0..500 {
            if hub.clients() == n {
                return;
            }
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
        panic!("{} clients, wanted {n}", hub.clients());
    }

    #[tokio::test]
    async fn every_client_re_decodes_to_the_input_frames() {
        let (addr, hub, telemetry) = start(crate::config::DEFAULT_BEAST_CLIENT_QUEUE, HEARTBEAT).await;
        let mut a = tokio::net::TcpStream::connect(addr).await.unwrap();
        let b = tokio::net::TcpStream::connect(addr).await.unwrap();
        wait_for_clients(&hub, 2).await;
        let input = frames(3000, 0x5eed);
        let expected_bytes: usize = input.iter().map(|(t, s, d)| { let mut v = Vec::new(); encode(Some(*t), Some(*s), d, &mut v).unwrap(); v.len() }).sum();
        let reader = |mut s: tokio::net::TcpStream| tokio::spawn(async move {
            let mut got = vec![0u8; expected_bytes];
            tokio::time::timeout(Duration::from_secs(10), s.read_exact(&mut got)).await.unwrap().unwrap();
            got
        });
        let (ra, rb) = (reader(a), reader(b));
        for (i, (t, s, d)) in input.iter().enumerate() {
            hub.send(Some(*t), Some(*s), d).unwrap();
            if i % 256 == 0 {
                tokio::task::yield_now().await;
            }
        }
        for got in [ra.await.unwrap(), rb.await.unwrap()] {
            let decoded = decode_all(&got);
            assert_eq!(decoded.len(), input.len());
            for ((kind, ts, sig, data), (t, s, d)) in decoded.iter().zip(&input) {
                assert_eq!((*ts, *sig, data), (*t, *s, d));
                assert_eq!(*kind, BeastType::for_len(d.len()).unwrap().type_byte());
            }
        }
        assert_eq!(telemetry.clients_dropped.get(), 0);
        assert_eq!(telemetry.frames_sent.get(), 2 * input.len() as u64);
        a = tokio::net::TcpStream::connect(addr).await.unwrap();
        drop(a);
    }

    #[tokio::test]
    async fn a_client_that_stops_reading_is_dropped_and_counted_the_others_keep_going() {
        let (addr, hub, telemetry) = start(2048, HEARTBEAT).await;
        // The stalled client shrinks its receive window so the server's writes block soon.
        let stalled = {
            let sock = tokio::net::TcpSocket::new_v4().unwrap();
            sock.set_recv_buffer_size(4096).unwrap();
            sock.connect(addr).await.unwrap()
        };
        let mut good = tokio::net::TcpStream::connect(addr).await.unwrap();
        wait_for_clients(&hub, 2).await;
        let total = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let counted = total.clone();
        let reader = tokio::spawn(async move {
            let mut buf = vec![0u8; 65536];
            loop {
                match tokio::time::timeout(Duration::from_secs(2), good.read(&mut buf)).await {
                    Ok(Ok(n)) if n > 0 => { counted.fetch_add(n, Ordering::Relaxed); }
                    _ => return,
                }
            }
        });
        let payload = [0x8d, 0xa1, 0x27, 0x9f, 0x58, 0xc3, 0x82, 0xd6, 0x90, 0xc8, 0xac, 0x28, 0x63, 0xa7];
        let mut sent = 0usize;
        for round in 0..400 {
            for _ in 0..1000 {
                hub.send(Some(round), Some(0x40), &payload).unwrap();
                sent += 1;
            }
            tokio::time::sleep(Duration::from_millis(1)).await;
            if telemetry.clients_dropped.get() == 1 {
                break;
            }
        }
        assert_eq!(telemetry.clients_dropped.get(), 1, "stalled client not dropped after {sent} frames");
        wait_for_clients(&hub, 1).await;
        // The reading client got (eventually) every frame.
        let frame_len = { let mut v = Vec::new(); encode(Some(0), Some(0x40), &payload, &mut v).unwrap(); v.len() };
        for _ in 0..1000 {
            if total.load(Ordering::Relaxed) >= sent * frame_len { break; }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        assert!(total.load(Ordering::Relaxed) >= sent * frame_len, "good client starved: {} of {}", total.load(Ordering::Relaxed), sent * frame_len);
        assert_eq!(telemetry.clients.get() as u64, 1);
        drop(stalled);
        reader.abort();
    }

    /// The project's own Beast framer (the one the serial input uses) reads our output back
    /// to the same frames, heartbeats included as zero Mode A/C frames.
    #[tokio::test]
    async fn the_core_beast_framer_re_decodes_the_tcp_output() {
        use trajair_core::framing::{BeastFramer, FrameKind};
        let (addr, hub, _) = start(crate::config::DEFAULT_BEAST_CLIENT_QUEUE, HEARTBEAT).await;
        let mut c = tokio::net::TcpStream::connect(addr).await.unwrap();
        wait_for_clients(&hub, 1).await;
        let input = frames(2000, 0xbea57);
        let expected_len: usize = input.iter().map(|(t, s, d)| { let mut v = Vec::new(); encode(Some(*t), Some(*s), d, &mut v).unwrap(); v.len() }).sum();
        let reader = tokio::spawn(async move {
            let mut got = vec![0u8; expected_len];
            tokio::time::timeout(Duration::from_secs(10), c.read_exact(&mut got)).await.unwrap().unwrap();
            got
        });
        for (i, (t, s, d)) in input.iter().enumerate() {
            hub.send(Some(*t), Some(*s), d).unwrap();
            if i % 256 == 0 {
                tokio::task::yield_now().await;
            }
        }
        let bytes = reader.await.unwrap();
        let mut framer = BeastFramer::new();
        let mut decoded = Vec::new();
        // Feed in odd-sized pieces: the framer keeps state across chunks, as on a socket.
        for piece in bytes.chunks(97) {
            framer.push(piece, |f| decoded.push((f.kind, f.timestamp, f.signal, f.data.to_vec())));
        }
        assert_eq!(decoded.len(), input.len(), "{:?}", framer.stats());
        for ((kind, ts, sig, data), (t, s, d)) in decoded.iter().zip(&input) {
            let want = match d.len() { 2 => FrameKind::ModeAc, 7 => FrameKind::ModeSShort, _ => FrameKind::ModeSLong };
            assert_eq!((*kind, *ts, *sig, data), (want, Some(*t), Some(*s), d));
        }
        assert_eq!(framer.stats().resyncs, 0);
        assert_eq!(framer.stats().garbage_bytes, 0);
    }

    #[tokio::test]
    async fn an_idle_stream_carries_heartbeats() {
        let (addr, hub, _) = start(16, Duration::from_millis(50)).await;
        let mut c = tokio::net::TcpStream::connect(addr).await.unwrap();
        wait_for_clients(&hub, 1).await;
        let mut buf = [0u8; 22];
        tokio::time::timeout(Duration::from_secs(5), c.read_exact(&mut buf)).await.unwrap().unwrap();
        assert_eq!(&buf[..11], &heartbeat()[..]);
        assert_eq!(&buf[11..], &heartbeat()[..]);
    }
}
