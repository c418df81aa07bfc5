//! Long fuzzing runs on the stable toolchain (no libFuzzer: cargo fuzz needs nightly): a mutation
//! fuzzer in the AFL "havoc" style — bit flips, interesting bytes, inserts, deletes, block copies,
//! dictionary tokens (`NaN`, `1e309`, `[workspace]`, …) and splices between corpus inputs — run
//! over every target of `tests/fuzz_targets` millions of times. An input whose refusal message
//! was never seen before joins the corpus (a cheap stand-in for coverage feedback: each new error
//! is a new path through the parser). A panic, a broken invariant, or an execution that runs past
//! the hang limit is a crash: the input is written to `tests/fuzz-crashes/`, which `cargo test
//! --test fuzz` replays on every run, as it replays the corpus saved with `--save-corpus`.
//!
//! ```text
//! cargo run --release --no-default-features --features fuzzing --bin fuzz_drive -- \
//!     [--execs N] [--target NAME|all] [--seed S] [--save-corpus]
//! ```
//! (a binary behind the `fuzzing` feature rather than an example, so that a release build of it
//! does not build the app's dev-dependencies). `tools/fuzz.sh` runs it for the README's figures.
#![allow(clippy::print_stdout, missing_docs)]

#[path = "../../tests/fuzz_targets/mod.rs"]
mod fuzz_targets;

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use fuzz_targets::{TARGETS, Target, VIOLATION};

/// An execution running longer than this is a hang.
const HANG_LIMIT: Duration = Duration::from_secs(10);
/// Largest input, bytes.
const MAX_LEN: usize = 16 * 1024;
/// Most inputs kept per target.
const MAX_CORPUS: usize = 512;

const TOKENS: &[&[u8]] = &[
    b"NaN",
    b"nan",
    b"inf",
    b"-inf",
    b"1e309",
    b"-1e309",
    b"1e-320",
    b"-0",
    b"0",
    b"-1",
    b"18446744073709551616",
    b"9223372036854775807",
    b"4294967296",
    b"0.5",
    b"1.0e3",
    b"null",
    b"true",
    b"false",
    b"\"\"",
    b"[]",
    b"{}",
    b"[",
    b"]",
    b"{",
    b"}",
    b",",
    b":",
    b"=",
    b"\n",
    b"\r\n",
    b"\t",
    b" ",
    b"#",
    b"'",
    b"\"",
    b"\\u0000",
    b"\xff\xfe",
    b"\xc3\xa9",
    b"[workspace]",
    b"[camera]",
    b"[marker]",
    b"[sheet]",
    b"[uncertainty]",
    b"schema",
    b"model = \"plane\"",
    b"camera_roll_deg",
    b"data: [",
    b"rows: 3",
    b"cols: 3",
    b"!!opencv-matrix",
    b"%YAML:1.0",
    b"---",
    b"- ",
    b"&a",
    b"*a",
    b"<<: *a",
    b"\"detections\":[",
    b"\"bbox_xyxy_px\":[",
    b"\"track_id\":",
    b"\"support\":\"air\"",
    b"\"frame\":",
    b"-1,-1,-1",
];

const INTERESTING_BYTES: &[u8] = b"\x00\xff\x7f\x80\"\n-.e9[]{},:= #'\\0";

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        // xorshift64*
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }

    fn pick<'a, T>(&mut self, v: &'a [T]) -> Option<&'a T> {
        v.get(self.below(v.len()))
    }
}

fn mutate(input: &mut Vec<u8>, corpus: &[Vec<u8>], rng: &mut Rng) {
    let rounds = 1 << rng.below(4);
    for _ in 0..rounds {
        let len = input.len();
        match rng.below(10) {
            0 if len > 0 => {
                let i = rng.below(len);
                if let Some(b) = input.get_mut(i) {
                    *b ^= 1 << rng.below(8);
                }
            }
            1 if len > 0 => {
                let i = rng.below(len);
                let v = rng.next() as u8;
                if let Some(b) = input.get_mut(i) {
                    *b = v;
                }
            }
            2 if len > 0 => {
                let i = rng.below(len);
                let v = *rng.pick(INTERESTING_BYTES).unwrap_or(&0);
                if let Some(b) = input.get_mut(i) {
                    *b = v;
                }
            }
            3 => {
                let i = rng.below(len + 1);
                input.insert(i, rng.next() as u8);
            }
            4 if len > 0 => {
                let i = rng.below(len);
                let n = (1 + rng.below(16)).min(len - i);
                input.drain(i..i + n);
            }
            5 if len > 0 => {
                // Copy a block somewhere else.
                let i = rng.below(len);
                let n = (1 + rng.below(64)).min(len - i);
                let block: Vec<u8> = input.get(i..i + n).map(<[u8]>::to_vec).unwrap_or_default();
                let at = rng.below(input.len() + 1);
                input.splice(at..at, block);
            }
            6 | 7 => {
                let token = *rng.pick(TOKENS).unwrap_or(&&b""[..]);
                let at = rng.below(len + 1);
                if rng.below(2) == 0 || len == 0 {
                    input.splice(at..at, token.iter().copied());
                } else {
                    let end = (at + token.len()).min(len);
                    input.splice(at..end, token.iter().copied());
                }
            }
            8 => {
                // Splice: the head of this input, the tail of another.
                if let Some(other) = corpus.get(rng.below(corpus.len())) {
                    let cut = rng.below(len + 1);
                    let from = rng.below(other.len() + 1);
                    input.truncate(cut);
                    input.extend_from_slice(other.get(from..).unwrap_or_default());
                }
            }
            _ => {
                // Replace a run of digits with an interesting number.
                if len > 0 {
                    let i = rng.below(len);
                    let start = (0..=i)
                        .rev()
                        .take_while(|&k| input.get(k).is_some_and(u8::is_ascii_digit))
                        .last();
                    if let Some(s) = start {
                        let mut e = s;
                        while input.get(e).is_some_and(u8::is_ascii_digit) {
                            e += 1;
                        }
                        let token = *rng
                            .pick(TOKENS.get(..14).unwrap_or(TOKENS))
                            .unwrap_or(&&b"0"[..]);
                        input.splice(s..e, token.iter().copied());
                    }
                }
            }
        }
    }
    input.truncate(MAX_LEN);
}

/// The error message with digits blanked: inputs refused for the same reason at another line
/// count as the same path.
fn error_class(e: &str) -> String {
    e.chars()
        .map(|c| if c.is_ascii_digit() { '#' } else { c })
        .take(120)
        .collect()
}

struct Outcome {
    execs: u64,
    crashes: u64,
    corpus: Vec<Vec<u8>>,
    classes: usize,
    elapsed: Duration,
}

fn crash_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-crashes")
}

fn corpus_dir(target: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz-corpus")
        .join(target)
}

fn save_crash(target: &str, input: &[u8], why: &str) {
    let dir = crash_dir();
    let _ = std::fs::create_dir_all(&dir);
    let hash = input.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x100_0000_01b3)
    });
    let path = dir.join(format!("{target}-{hash:016x}.bin"));
    let _ = std::fs::write(&path, input);
    println!("CRASH in {target}: {why} → {}", path.display());
}

fn run_target(
    target: &Target,
    execs: u64,
    seed: u64,
    current: &Mutex<(String, Vec<u8>)>,
    tick: &AtomicU64,
) -> Outcome {
    let mut rng = Rng(seed ^ 0x9E37_79B9_7F4A_7C15 ^ (target.name.len() as u64) << 32);
    let mut corpus: Vec<Vec<u8>> = target.seeds.iter().map(|s| s.to_vec()).collect();
    if let Ok(entries) = std::fs::read_dir(corpus_dir(target.name)) {
        for e in entries.flatten() {
            if let Ok(b) = std::fs::read(e.path()) {
                corpus.push(b);
            }
        }
    }
    let mut classes: HashSet<String> = HashSet::new();
    let mut crashes = 0;
    let started = Instant::now();
    let mut input = Vec::new();
    for n in 0..execs {
        input.clear();
        if let Some(base) = corpus.get(rng.below(corpus.len())) {
            input.extend_from_slice(base);
        }
        mutate(&mut input, &corpus, &mut rng);
        if let Ok(mut c) = current.lock() {
            c.1.clear();
            c.1.extend_from_slice(&input);
        }
        let result = std::panic::catch_unwind(|| (target.run)(&input));
        tick.fetch_add(1, Ordering::Relaxed);
        match result {
            Err(p) => {
                crashes += 1;
                let why = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                    .unwrap_or_else(|| "panic".to_owned());
                save_crash(target.name, &input, &format!("panic: {why}"));
            }
            Ok(Err(e)) if e.starts_with(VIOLATION) => {
                crashes += 1;
                save_crash(target.name, &input, &e);
            }
            Ok(Err(e)) => {
                if classes.insert(error_class(&e)) && corpus.len() < MAX_CORPUS {
                    corpus.push(input.clone());
                }
            }
            Ok(Ok(())) => {
                if classes.insert("ok".to_owned()) && corpus.len() < MAX_CORPUS {
                    corpus.push(input.clone());
                }
            }
        }
        if (n + 1) % 1_000_000 == 0 {
            let s = started.elapsed().as_secs_f64();
            println!(
                "  {}: {} M execs, {:.0} /s, corpus {}, {} error classes",
                target.name,
                (n + 1) / 1_000_000,
                (n + 1) as f64 / s,
                corpus.len(),
                classes.len()
            );
        }
    }
    Outcome {
        execs,
        crashes,
        corpus,
        classes: classes.len(),
        elapsed: started.elapsed(),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let execs: u64 = value("--execs")
        .and_then(|v| v.parse().ok())
        .unwrap_or(1_000_000);
    let seed: u64 = value("--seed").and_then(|v| v.parse().ok()).unwrap_or(1);
    let only = value("--target").unwrap_or_else(|| "all".to_owned());
    let save_corpus = args.iter().any(|a| a == "--save-corpus");
    let targets: Vec<&Target> = TARGETS
        .iter()
        .filter(|t| only == "all" || only.split(',').any(|o| o == t.name))
        .collect();
    if targets.is_empty() {
        eprintln!(
            "no target {only:?}; targets: {}",
            TARGETS
                .iter()
                .map(|t| t.name)
                .collect::<Vec<_>>()
                .join(", ")
        );
        std::process::exit(2);
    }
    // Panics are caught and recorded; keep their default report off the terminal.
    std::panic::set_hook(Box::new(|_| {}));
    // The hang watchdog: an execution that has not finished after HANG_LIMIT is saved and the
    // run stops.
    let current = Arc::new(Mutex::new((String::new(), Vec::<u8>::new())));
    let tick = Arc::new(AtomicU64::new(0));
    let done = Arc::new(AtomicBool::new(false));
    {
        let (current, tick, done) = (Arc::clone(&current), Arc::clone(&tick), Arc::clone(&done));
        std::thread::spawn(move || {
            let mut last = (tick.load(Ordering::Relaxed), Instant::now());
            while !done.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(500));
                let t = tick.load(Ordering::Relaxed);
                if t != last.0 {
                    last = (t, Instant::now());
                } else if last.1.elapsed() > HANG_LIMIT {
                    let c = current.lock().unwrap_or_else(PoisonError::into_inner);
                    save_crash(&c.0, &c.1, "hang (no progress for 10 s)");
                    std::process::exit(3);
                }
            }
        });
    }
    println!("| target | executions | crashes | corpus | error classes | time | execs/s |");
    println!("|---|---:|---:|---:|---:|---:|---:|");
    let mut lines = Vec::new();
    let mut total_crashes = 0;
    for t in targets {
        if let Ok(mut c) = current.lock() {
            c.0 = t.name.to_owned();
        }
        let o = run_target(t, execs, seed, &current, &tick);
        total_crashes += o.crashes;
        let line = format!(
            "| {} | {} | {} | {} | {} | {:.0} s | {:.0} |",
            t.name,
            o.execs,
            o.crashes,
            o.corpus.len(),
            o.classes,
            o.elapsed.as_secs_f64(),
            o.execs as f64 / o.elapsed.as_secs_f64().max(1e-9)
        );
        println!("{line}");
        lines.push(line);
        if save_corpus {
            let dir = corpus_dir(t.name);
            let _ = std::fs::create_dir_all(&dir);
            // The first inputs of new error classes (at most 64 per target) become the
            // committed regression corpus.
            for (i, input) in o.corpus.iter().enumerate().skip(t.seeds.len()).take(64) {
                let _ = std::fs::write(dir.join(format!("{i:04}.bin")), input);
            }
        }
    }
    done.store(true, Ordering::Relaxed);
    println!("\n{}", lines.join("\n"));
    if total_crashes > 0 {
        println!("{total_crashes} crash(es): see tests/fuzz-crashes/");
        std::process::exit(1);
    }
}
