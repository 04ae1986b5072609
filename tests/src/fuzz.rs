//! A mutation fuzzer on the stable toolchain (cargo-fuzz's libFuzzer needs nightly, which
//! this machine cannot fetch): seed inputs from `fuzz/corpus/<target>/`, mutated by byte
//! flips, insertions, deletions, repeats, splices of two seeds and dictionary tokens, fed
//! to a target that must never panic. No coverage guidance: it finds what mutation of real
//! inputs finds. A panic stops the run, saves the input under `fuzz/crashes/<target>/`
//! and fails with its path.
//!
//! `FUZZ_SECONDS=N` runs each target for N seconds (default: `FUZZ_CASES`, or 2,000
//! inputs, a smoke run for the test suite).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use crate::root;

/// The seeds of `target`: every file of `fuzz/corpus/<target>/`.
pub fn seeds(target: &str) -> Vec<Vec<u8>> {
    let dir = root().join("fuzz/corpus").join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    files.sort();
    let seeds: Vec<Vec<u8>> = files.iter().map(|f| std::fs::read(f).expect("seed")).collect();
    assert!(!seeds.is_empty(), "no seeds in {}", dir.display());
    seeds
}

/// What a run did.
#[derive(Debug, Clone, Copy)]
pub struct Run {
    pub executions: u64,
    pub seconds: f64,
}

/// Fuzzes `target` with mutations of its seeds and `tokens`; panics (after saving the
/// input) if the target panics.
pub fn fuzz(name: &str, tokens: &[&[u8]], target: impl Fn(&[u8])) -> Run {
    let seeds = seeds(name);
    let seconds = std::env::var("FUZZ_SECONDS").ok().and_then(|v| v.parse::<f64>().ok());
    let cases = std::env::var("FUZZ_CASES").ok().and_then(|v| v.parse::<u64>().ok()).unwrap_or(2000);
    let start = Instant::now();
    let done = |n: u64| match seconds {
        Some(s) => start.elapsed() >= Duration::from_secs_f64(s),
        None => n >= cases,
    };
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15 ^ name.len() as u64);
    let mut n = 0u64;
    // Every seed as it is first, then mutants.
    let mut input: Vec<u8>;
    while !done(n) {
        input = if (n as usize) < seeds.len() { seeds[n as usize].clone() } else { mutate(&seeds, tokens, &mut rng) };
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| target(&input)));
        if result.is_err() {
            let dir = root().join("fuzz/crashes").join(name);
            let _ = std::fs::create_dir_all(&dir);
            let path = dir.join(format!("crash-{n}"));
            let _ = std::fs::write(&path, &input);
            panic!("{name}: the target panicked on input {n}, saved as {}", path.display());
        }
        n += 1;
    }
    let run = Run { executions: n, seconds: start.elapsed().as_secs_f64() };
    eprintln!("fuzz {name}: {} executions in {:.1} s, no crash", run.executions, run.seconds);
    run
}

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        // xorshift64*
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    fn below(&mut self, n: usize) -> usize {
        if n == 0 { 0 } else { (self.next() % n as u64) as usize }
    }
}

/// One to eight mutations of a seed (or of a splice of two).
fn mutate(seeds: &[Vec<u8>], tokens: &[&[u8]], rng: &mut Rng) -> Vec<u8> {
    let mut v = seeds[rng.below(seeds.len())].clone();
    for _ in 0..1 + rng.below(8) {
        let at = rng.below(v.len() + 1);
        match rng.below(8) {
            0 if !v.is_empty() => {
                let i = rng.below(v.len());
                v[i] ^= 1 << rng.below(8);
            }
            1 if !v.is_empty() => {
                let i = rng.below(v.len());
                v[i] = rng.next() as u8;
            }
            2 => v.insert(at, rng.next() as u8),
            3 if !v.is_empty() => {
                let len = 1 + rng.below(16.min(v.len()));
                let from = rng.below(v.len() - len + 1);
                v.drain(from..from + len);
            }
            4 if !v.is_empty() => {
                let len = 1 + rng.below(32.min(v.len()));
                let from = rng.below(v.len() - len + 1);
                let piece: Vec<u8> = v[from..from + len].to_vec();
                v.splice(at..at, piece);
            }
            5 => {
                let other = &seeds[rng.below(seeds.len())];
                let cut = rng.below(other.len() + 1);
                v.truncate(at);
                v.extend_from_slice(&other[cut..]);
            }
            6 if !tokens.is_empty() => {
                let t = tokens[rng.below(tokens.len())];
                v.splice(at..at, t.iter().copied());
            }
            _ => {
                // Interesting numbers, as text, where a seed has digits.
                let n: &[u8] =
                    [&b"0"[..], b"-1", b"1e309", b"NaN", b"inf", b"-0", b"4294967296", b"1e-320"][rng.below(8)];
                v.splice(at..at, n.iter().copied());
            }
        }
    }
    v
}
