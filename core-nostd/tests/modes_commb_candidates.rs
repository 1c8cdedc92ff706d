//! `commb::candidates` (the plausibility screen over Comm-B registers) against the register
//! pyModeS inferred for real DF20/21 replies: pyModeS 3.6.1 on the ulss7 capture
//! (fixtures/modes/pymodes361.tsv) and pyModeS 2.21.1 (fixtures/modes/golden_v2.tsv).
//! The screen must keep pyModeS's register (recall); how often it alone remains is printed.

use trajair_core::modes::{self, commb, Body, DecodeOptions};

fn hex_bytes(hex: &str) -> Vec<u8> {
    (0..hex.len() / 2)
        .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap())
        .collect()
}

/// (message hex, pyModeS registers as (x, y)) for every DF20/21 line with a `bds` label.
fn labelled(fixture: &str) -> Vec<(String, Vec<(u8, u8)>)> {
    let mut out = Vec::new();
    for line in fixture
        .lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
    {
        let mut cols = line.split('\t');
        let hex = cols.next().unwrap().to_string();
        let Some(label) = cols.find_map(|c| c.strip_prefix("bds=")) else {
            continue;
        };
        if label == "None" || !(hex.starts_with('a') || hex.starts_with('A')) {
            continue;
        }
        // "5,0" (pyModeS 3) or "BDS50,BDS60" (pyModeS 2).
        let regs = if label.starts_with("BDS") {
            label
                .split(',')
                .map(|r| {
                    let d = r.trim_start_matches("BDS").as_bytes();
                    ((d[0] - b'0'), (d[1] as char).to_digit(16).unwrap() as u8)
                })
                .collect()
        } else {
            let (x, y) = label.split_once(',').unwrap();
            vec![(x.parse().unwrap(), u8::from_str_radix(y, 16).unwrap())]
        };
        out.push((hex, regs));
    }
    out
}

fn check(fixture: &str, min_messages: usize) -> (usize, usize, usize) {
    let (mut total, mut kept, mut unique) = (0, 0, 0);
    let mut missed = Vec::new();
    for (hex, regs) in labelled(fixture) {
        let msg = modes::decode(&hex_bytes(&hex), &DecodeOptions::default()).unwrap();
        let (Body::CommBAltitude(c) | Body::CommBIdentity(c)) = msg.body else {
            panic!("{hex}")
        };
        let cands = commb::candidates(&c.mb);
        // Only the registers the screen knows are judged (pyModeS 2 also names 4,4 / 4,5).
        let known: Vec<(u8, u8)> = regs
            .iter()
            .copied()
            .filter(|r| {
                matches!(
                    r,
                    (1, 0) | (1, 7) | (2, 0) | (3, 0) | (4, 0) | (5, 0) | (6, 0)
                )
            })
            .collect();
        if known.is_empty() {
            continue;
        }
        total += 1;
        let all_kept = known.iter().all(|r| {
            [
                commb::Register::Bds10,
                commb::Register::Bds17,
                commb::Register::Bds20,
                commb::Register::Bds30,
                commb::Register::Bds40,
                commb::Register::Bds50,
                commb::Register::Bds60,
            ]
            .iter()
            .any(|reg| reg.number() == *r && cands.contains(*reg))
        });
        if all_kept {
            kept += 1;
        } else {
            missed.push(format!("{hex}: pyModeS {regs:?}, screen {cands:?}"));
        }
        if known.len() == 1 && cands.single().map(|r| r.number()) == Some(known[0]) {
            unique += 1;
        }
    }
    assert!(total >= min_messages, "{total}");
    assert!(
        missed.is_empty(),
        "{} of {total} dropped pyModeS's register:\n{}",
        missed.len(),
        missed.join("\n")
    );
    (total, kept, unique)
}

#[test]
fn screen_keeps_the_pymodes3_register() {
    let (total, kept, unique) = check(include_str!("fixtures/modes/pymodes361.tsv"), 100);
    println!("pyModeS 3.6.1: {kept}/{total} kept, {unique} resolved to that register alone");
}

#[test]
fn screen_keeps_the_pymodes2_registers() {
    let (total, kept, unique) = check(include_str!("fixtures/modes/golden_v2.tsv"), 350);
    println!("pyModeS 2.21.1: {kept}/{total} kept, {unique} resolved to that register alone");
}

#[test]
fn screen_rejects_most_random_fields() {
    // Uniformly random MBs are not registers; a screen that accepted them would be useless.
    let mut x = 0x0123_4567_89AB_CDEFu64;
    let (mut any, n) = (0u32, 100_000u32);
    for _ in 0..n {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let b = x.to_be_bytes();
        let mb = [b[0], b[1], b[2], b[3], b[4], b[5], b[6]];
        any += u32::from(!commb::candidates(&mb).is_empty());
    }
    println!("{any} of {n} random MBs pass the screen");
    assert!(any < n / 100, "{any} of {n}");
    assert!(commb::candidates(&[0; 7]).is_empty());
}
