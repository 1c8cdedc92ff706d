//! The send queue of one direction of the link (`docs/link.md`, "Sending"): encoded frames
//! in a fixed byte ring, handed to the UART as it can take them. A frame that does not fit
//! makes room by dropping the oldest frames first, counted; one already partly on the wire
//! is cut, which the receiver sees as one rejected candidate (every frame has its own
//! leading delimiter, so the frame after it is intact).
use heapless::Deque;

/// What the queue did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TxStats {
    /// Frames accepted by [`TxQueue::push`].
    pub queued: u32,
    /// Frames whose last byte was taken by [`TxQueue::consume`].
    pub sent: u32,
    /// Frames dropped to make room (oldest first), including those cut mid-send, and frames
    /// longer than the whole queue.
    pub dropped: u32,
    /// Of `dropped`, frames already partly sent.
    pub cut: u32,
    pub bytes_sent: u64,
}

/// `N` bytes of ring, at most `F` frames queued.
pub struct TxQueue<const N: usize, const F: usize> {
    buf: [u8; N],
    /// Read position and bytes queued.
    head: usize,
    len: usize,
    /// Bytes left of each queued frame, oldest first.
    frames: Deque<u16, F>,
    /// Bytes of the oldest frame already taken.
    head_sent: usize,
    stats: TxStats,
}

impl<const N: usize, const F: usize> Default for TxQueue<N, F> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize, const F: usize> TxQueue<N, F> {
    pub const fn new() -> Self {
        TxQueue { buf: [0; N], head: 0, len: 0, frames: Deque::new(), head_sent: 0, stats: TxStats { queued: 0, sent: 0, dropped: 0, cut: 0, bytes_sent: 0 } }
    }

    pub fn stats(&self) -> &TxStats {
        &self.stats
    }

    /// Bytes waiting.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Frames waiting (the oldest possibly partly sent).
    pub fn frames(&self) -> usize {
        self.frames.len()
    }

    fn drop_oldest(&mut self) {
        if let Some(left) = self.frames.pop_front() {
            let left = left as usize;
            self.head = (self.head + left) % N;
            self.len -= left;
            self.stats.dropped = self.stats.dropped.wrapping_add(1);
            if self.head_sent > 0 {
                self.stats.cut = self.stats.cut.wrapping_add(1);
            }
            self.head_sent = 0;
        }
    }

    /// Queues one encoded frame, dropping the oldest frames while it does not fit. Returns
    /// false (and counts it dropped) for a frame longer than the whole queue.
    pub fn push(&mut self, frame: &[u8]) -> bool {
        if frame.len() > N || frame.len() > u16::MAX as usize || frame.is_empty() {
            self.stats.dropped = self.stats.dropped.wrapping_add(1);
            return false;
        }
        while N - self.len < frame.len() || self.frames.is_full() {
            self.drop_oldest();
        }
        let tail = (self.head + self.len) % N;
        let first = frame.len().min(N - tail);
        self.buf[tail..tail + first].copy_from_slice(&frame[..first]);
        self.buf[..frame.len() - first].copy_from_slice(&frame[first..]);
        self.len += frame.len();
        // cannot fail: made room above
        let _ = self.frames.push_back(frame.len() as u16);
        self.stats.queued = self.stats.queued.wrapping_add(1);
        true
    }

    /// The next bytes to send (contiguous; may be fewer than [`TxQueue::len`]).
    pub fn peek(&self) -> &[u8] {
        let n = self.len.min(N - self.head);
        &self.buf[self.head..self.head + n]
    }

    /// Marks `n` bytes of [`TxQueue::peek`] as sent.
    pub fn consume(&mut self, n: usize) {
        let mut n = n.min(self.len);
        self.stats.bytes_sent = self.stats.bytes_sent.wrapping_add(n as u64);
        while n > 0 {
            let Some(front) = self.frames.front_mut() else { break };
            let take = n.min(*front as usize);
            *front -= take as u16;
            self.head = (self.head + take) % N;
            self.len -= take;
            n -= take;
            self.head_sent += take;
            if *front == 0 {
                self.frames.pop_front();
                self.head_sent = 0;
                self.stats.sent = self.stats.sent.wrapping_add(1);
            }
        }
    }
}
