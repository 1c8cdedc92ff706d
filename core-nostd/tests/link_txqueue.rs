//! The link's send queue (`trajair_core::link::TxQueue`): frames come out whole and in
//! order; a full queue drops the oldest first and counts; a frame cut mid-send costs the
//! receiver that one candidate; random push / partial-send sequences keep the byte
//! accounting and decode to a suffix-preserving subsequence of what was pushed.
use trajair_core::framing::TICKS_PER_SECOND;
use trajair_core::link::{self, FirmwareMessage, Heartbeat, LinkDecoder, TxQueue, MAX_FRAME};

/// A heartbeat frame of the same length for every `seq` below 2^27 (fixed-width varints).
fn frame(seq: u32) -> Vec<u8> {
    let base = 1u64 << 40;
    let m = FirmwareMessage::Heartbeat(Heartbeat { uptime_ms: base + seq as u64, sequence: BASE + seq, event_ticks: Some(base * TICKS_PER_SECOND + seq as u64) });
    let mut out = [0u8; MAX_FRAME];
    let n = link::encode(&m, &mut out).unwrap();
    out[..n].to_vec()
}

const BASE: u32 = 1 << 21;

fn drain<const N: usize, const F: usize>(q: &mut TxQueue<N, F>, step: usize) -> Vec<u8> {
    let mut out = Vec::new();
    while !q.is_empty() {
        let b = q.peek();
        let k = b.len().min(step);
        out.extend_from_slice(&b[..k]);
        q.consume(k);
    }
    out
}

fn sequences(bytes: &[u8]) -> (Vec<u32>, u32) {
    let mut dec = LinkDecoder::new();
    let mut seqs = Vec::new();
    dec.push::<FirmwareMessage, _>(bytes, |r| {
        if let Ok(FirmwareMessage::Heartbeat(h)) = r {
            seqs.push(h.sequence - BASE)
        }
    });
    (seqs, dec.stats().rejected())
}

#[test]
fn frames_come_out_whole_and_in_order() {
    let mut q: TxQueue<256, 16> = TxQueue::new();
    let mut expect = Vec::new();
    for i in 0..5 {
        let f = frame(i);
        expect.extend_from_slice(&f);
        assert!(q.push(&f));
    }
    assert_eq!(q.frames(), 5);
    let out = drain(&mut q, 3);
    assert_eq!(out, expect);
    assert_eq!((q.stats().queued, q.stats().sent, q.stats().dropped), (5, 5, 0));
    assert_eq!(q.stats().bytes_sent as usize, expect.len());
}

#[test]
fn a_full_queue_drops_the_oldest_and_counts() {
    let len = frame(0).len();
    assert_eq!(frame(9).len(), len);
    // room for 4 frames of this size, wrapping many times
    let mut q: TxQueue<128, 16> = TxQueue::new();
    assert!(len * 4 <= 128 && len * 5 > 128, "frame length {len}");
    for i in 0..10 {
        q.push(&frame(i));
    }
    assert_eq!(q.stats().dropped, 6);
    let (seqs, bad) = sequences(&drain(&mut q, 7));
    assert_eq!(seqs, [6, 7, 8, 9], "the newest survive");
    assert_eq!(bad, 0);
    // the frame-count limit drops oldest too
    let mut q: TxQueue<4096, 3> = TxQueue::new();
    for i in 0..5 {
        q.push(&frame(i));
    }
    assert_eq!(q.stats().dropped, 2);
    assert_eq!(sequences(&drain(&mut q, 100)).0, [2, 3, 4]);
    // longer than the whole ring: refused, counted, nothing else lost
    let mut q: TxQueue<16, 4> = TxQueue::new();
    assert!(q.push(&[0, 1, 0]));
    assert!(!q.push(&[7u8; 17]));
    assert_eq!((q.stats().dropped, q.frames()), (1, 1));
}

#[test]
fn a_frame_cut_mid_send_costs_one_candidate() {
    let len = frame(0).len();
    let mut q: TxQueue<128, 16> = TxQueue::new();
    for i in 0..4 {
        q.push(&frame(i));
    }
    // half of frame 0 goes out, then two more frames force it out
    let mut wire = q.peek()[..len / 2].to_vec();
    q.consume(len / 2);
    q.push(&frame(4));
    assert_eq!((q.stats().dropped, q.stats().cut), (1, 1));
    wire.extend(drain(&mut q, 5));
    let (seqs, bad) = sequences(&wire);
    assert_eq!(seqs, [1, 2, 3, 4]);
    assert_eq!(bad, 1, "the cut frame is one rejected candidate");
}

struct Rng(u64);
impl Rng {
    fn below(&mut self, n: usize) -> usize {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 % n as u64) as usize
    }
}

#[test]
fn random_pushes_and_sends_keep_the_accounting() {
    let mut r = Rng(0x7e57_0016);
    let mut q: TxQueue<300, 8> = TxQueue::new();
    let mut wire = Vec::new();
    let mut pushed = 0u64;
    for seq in 0..20_000u32 {
        let f = frame(seq);
        if q.push(&f) {
            pushed += f.len() as u64;
        }
        for _ in 0..r.below(3) {
            let b = q.peek();
            let k = r.below(b.len() + 1);
            wire.extend_from_slice(&b[..k]);
            q.consume(k);
        }
        let s = *q.stats();
        assert!(q.len() <= 300 && q.frames() <= 8);
        // every byte pushed was sent, is queued, or belonged to a dropped frame
        assert!(s.bytes_sent + q.len() as u64 <= pushed);
        assert_eq!(s.queued, seq + 1);
        assert_eq!(s.queued, s.sent + s.dropped + q.frames() as u32, "seq {seq}");
    }
    wire.extend(drain(&mut q, 64));
    let (seqs, bad) = sequences(&wire);
    let s = q.stats();
    // every frame sent whole decodes; a cut one only if all but its trailing delimiter went
    // out (the next frame's leading delimiter ends it); one cut after its leading delimiter
    // only is an empty candidate (skipped); each other cut frame is one reject
    let cut_whole = seqs.len() as u32 - s.sent.min(seqs.len() as u32);
    assert!(seqs.len() as u32 >= s.sent && cut_whole <= s.cut, "{} decoded, {s:?}", seqs.len());
    assert!(bad + cut_whole <= s.cut && bad > 0, "{bad} rejects, {cut_whole} cut but whole, {s:?}");
    assert!(seqs.windows(2).all(|w| w[0] < w[1]), "in order");
    assert!(s.dropped > 1000 && s.cut > 0, "{s:?}");
}
