//! `trajaird decode` on hostile input: for every format, 2 MiB of seeded random bytes and
//! 2 MiB of mutated real Beast bytes (the bundled `firmware/fixtures/ulss7-head.beast` with
//! random byte flips, insertions and cuts) through stdin. The run must succeed, print only
//! valid JSON lines (any `lat` a valid latitude), and end with a summary whose byte count is
//! the input's and whose garbage count does not exceed it. (The framers' exact byte
//! accounting is tested on the framing side.)
use std::io::Write;
use std::process::{Command, Stdio};

use serde_json::Value;

const FIXTURE: &[u8] = include_bytes!("../../firmware/fixtures/ulss7-head.beast");

struct XorShift(u64);
impl XorShift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
}

fn mutated(rng: &mut XorShift, len: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(len + 1024);
    while out.len() < len {
        let start = (rng.next() as usize) % FIXTURE.len();
        let take = 1 + (rng.next() as usize) % 4096;
        let end = (start + take).min(FIXTURE.len());
        for &b in &FIXTURE[start..end] {
            match rng.next() % 200 {
                0 => out.push(rng.next() as u8),
                1 => {}
                2 => out.extend([b, 0x1a]),
                _ => out.push(b),
            }
        }
    }
    out
}

fn run(format: &str, input: &[u8]) -> Vec<Value> {
    let mut child = Command::new(env!("CARGO_BIN_EXE_trajaird"))
        .args(["decode", "--format", format, "--ref", "59.7,32.5", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let data = input.to_vec();
    let writer = std::thread::spawn(move || stdin.write_all(&data));
    let out = child.wait_with_output().unwrap();
    writer.join().unwrap().unwrap();
    assert!(out.status.success(), "{format}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout)
        .expect("utf-8")
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap_or_else(|e| panic!("{format}: bad JSON {l:?}: {e}")))
        .collect()
}

#[test]
fn hostile_bytes_every_format() {
    let mut rng = XorShift(0xdead_beef_cafe_f00d);
    let random: Vec<u8> = (0..2 << 20).map(|_| rng.next() as u8).collect();
    let beastish = mutated(&mut rng, 2 << 20);
    for format in ["beast", "avr", "uat", "gdl90"] {
        for (what, input) in [("random", &random), ("mutated beast", &beastish)] {
            let lines = run(format, input);
            let summary = &lines.last().unwrap_or_else(|| panic!("{format}/{what}: no output"))["summary"];
            assert_eq!(summary["bytes"].as_u64(), Some(input.len() as u64), "{format}/{what}");
            let garbage = summary["garbage_bytes"].as_u64().unwrap();
            assert!(garbage <= input.len() as u64, "{format}/{what}");
            for v in &lines[..lines.len() - 1] {
                if let Some(lat) = v.get("lat").and_then(Value::as_f64) {
                    assert!((-90.0..=90.0).contains(&lat), "{format}/{what}: {v}");
                }
            }
        }
    }
    // The mutated Beast stream still yields most of its real frames.
    let lines = run("beast", &beastish);
    let summary = &lines.last().unwrap()["summary"];
    assert!(summary["mode_s_decoded"].as_u64().unwrap() > 50_000, "{summary}");
    assert!(summary["resyncs"].as_u64().unwrap() > 0, "{summary}");
}
