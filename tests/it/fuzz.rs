//! Parser and solver fuzzing. Three harnesses share the targets of `tests/fuzz_targets`:
//! - `fuzz/` (`tools/fuzz-cov.sh`): coverage-guided fuzzing with libFuzzer (cargo-fuzz, nightly),
//!   the long runs; its corpus is kept in `fuzz/corpus/<target>/`;
//! - here, proptest: byte-level mutations of the seeds (real files: the demo's profile and
//!   detections, a ROS camera_info, an OpenCV YAML, MOT lines, YOLO txt, an MJPEG response, a
//!   chunked body, Foxglove client messages, a token line, a Detection3DArray, a cell's MCAP) and
//!   arbitrary strings and floats, 2 000 cases per target (`PROPTEST_CASES` for more); failures
//!   are shrunk and kept in `tests/fuzz.proptest-regressions`;
//! - `src/bin/fuzz_drive.rs` (`tools/fuzz.sh`): the earlier havoc-style mutation fuzzer on the
//!   stable toolchain, whose corpus is `tests/fuzz-corpus/`.
//!
//! Every saved input (both corpora and the crashes kept as regressions in `tests/fuzz-crashes/`)
//! is replayed by `saved_inputs_replay` on every run.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    missing_docs
)]

use crate::fuzz_targets::{TARGETS, Target, VIOLATION};
use proptest::prelude::*;

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000)
}

fn target(name: &str) -> &'static Target {
    TARGETS.iter().find(|t| t.name == name).unwrap()
}

/// Run a target: refusals are fine, a broken invariant fails the case (a panic fails it too).
fn check(name: &str, bytes: &[u8]) -> Result<(), TestCaseError> {
    match (target(name).run)(bytes) {
        Err(e) if e.starts_with(VIOLATION) => Err(TestCaseError::fail(e)),
        _ => Ok(()),
    }
}

/// A seed with a few random byte edits (replace, insert, delete).
fn mutated(seed: &'static [u8]) -> impl Strategy<Value = Vec<u8>> {
    let len = seed.len().max(1);
    proptest::collection::vec((0..len, 0u8..=255, 0u8..3), 0..12).prop_map(move |edits| {
        let mut bytes = seed.to_vec();
        for (at, b, kind) in edits {
            let at = at.min(bytes.len());
            match kind {
                0 if at < bytes.len() => bytes[at] = b,
                1 => bytes.insert(at, b),
                _ if at < bytes.len() => {
                    bytes.remove(at);
                }
                _ => {}
            }
        }
        bytes
    })
}

fn any_input(name: &str) -> impl Strategy<Value = Vec<u8>> {
    let seed = target(name).seeds[0];
    prop_oneof![
        4 => mutated(seed),
        1 => ".{0,200}".prop_map(String::into_bytes),
        1 => proptest::collection::vec(any::<u8>(), 0..64),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn profile_loader(b in any_input("profile")) { check("profile", &b)?; }

    #[test]
    fn detections_jsonl(b in any_input("detections_jsonl")) { check("detections_jsonl", &b)?; }

    #[test]
    fn mot_reader(b in any_input("mot")) { check("mot", &b)?; }

    #[test]
    fn yolo_txt_reader(b in any_input("yolo_txt")) { check("yolo_txt", &b)?; }

    #[test]
    fn ros_importer(b in any_input("ros_camera_info")) { check("ros_camera_info", &b)?; }

    #[test]
    fn opencv_importer(b in any_input("opencv_yaml")) { check("opencv_yaml", &b)?; }

    #[test]
    fn mjpeg_stream(b in any_input("mjpeg_stream")) { check("mjpeg_stream", &b)?; }

    #[test]
    fn http_chunked(b in any_input("http_chunked")) { check("http_chunked", &b)?; }

    #[test]
    fn foxglove_client(b in any_input("foxglove_client")) { check("foxglove_client", &b)?; }

    #[test]
    fn tcp_token(b in any_input("tcp_token")) { check("tcp_token", &b)?; }

    #[test]
    fn zenoh_payload(b in any_input("zenoh_payload")) { check("zenoh_payload", &b)?; }

    #[test]
    fn fuse_mcap(b in any_input("fuse_mcap")) { check("fuse_mcap", &b)?; }

    #[test]
    fn solver_on_arbitrary_floats(
        b in proptest::array::uniform4(prop_oneof![any::<f64>(), -5000.0..5000.0f64]),
        hint in 0u8..3,
    ) {
        let mut bytes: Vec<u8> = b.iter().flat_map(|v| v.to_le_bytes()).collect();
        bytes.push(hint);
        check("solver", &bytes)?;
    }
}

/// Every input the long runs saved — libFuzzer's corpus, the havoc driver's, and any crash —
/// goes through its target again: refused or accepted, never a panic or a broken invariant.
#[test]
fn saved_inputs_replay() {
    let manifest = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let root = manifest.join("tests");
    let mut replayed = 0;
    for t in TARGETS {
        let mut files: Vec<std::path::PathBuf> = Vec::new();
        for dir in [
            root.join("fuzz-corpus").join(t.name),
            manifest.join("fuzz/corpus").join(t.name),
            manifest.join("fuzz/seeds").join(t.name),
        ] {
            if let Ok(d) = std::fs::read_dir(dir) {
                files.extend(d.flatten().map(|e| e.path()));
            }
        }
        if let Ok(d) = std::fs::read_dir(root.join("fuzz-crashes")) {
            files.extend(d.flatten().map(|e| e.path()).filter(|p| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with(&format!("{}-", t.name)))
            }));
        }
        for f in files {
            let bytes = std::fs::read(&f).unwrap();
            if let Err(e) = (t.run)(&bytes)
                && e.starts_with(VIOLATION)
            {
                panic!("{}: {e}", f.display());
            }
            replayed += 1;
        }
        // The seeds themselves are accepted.
        for s in t.seeds {
            assert_eq!((t.run)(s), Ok(()), "{}: its seed is refused", t.name);
        }
    }
    // libFuzzer's corpus committed under fuzz/corpus (one folder per target) is all replayed: a
    // missing or moved folder fails here instead of passing on nothing.
    let committed: usize = TARGETS
        .iter()
        .map(|t| {
            let dir = manifest.join("fuzz/corpus").join(t.name);
            let n = std::fs::read_dir(&dir).map_or(0, Iterator::count);
            assert!(n > 0, "{}: no saved inputs", dir.display());
            n
        })
        .sum();
    assert!(replayed >= committed, "replayed {replayed} of {committed}");
    eprintln!("replayed {replayed} saved inputs ({committed} of libFuzzer's corpus)");
}

/// What the fuzzers found, refused with a reason instead of aborting the process or allocating
/// what a header claims or hanging: an MCAP chunk claiming 2^59 bytes, a chunk whose data ends
/// before its claimed size, one whose record overruns it, a CDR string claiming 4 GiB, an MJPEG header line that never ends.
#[test]
fn hostile_inputs_are_refused_with_their_reason() {
    let crashes = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-crashes");
    let read = |name: &str| std::fs::read(crashes.join(name)).unwrap();
    let mcap = (target("fuse_mcap").run)(&read("fuse_mcap-chunk-claims-2e59-bytes")).unwrap_err();
    assert!(
        mcap.contains("cell.mcap: not a readable MCAP file"),
        "{mcap}"
    );
    // A chunk whose compressed bytes end before its claimed size: mcap 0.25 looped for ever.
    let cut = (target("fuse_mcap").run)(&read("fuse_mcap-truncated-record-hang")).unwrap_err();
    assert!(cut.contains("cell.mcap: not a readable MCAP file"), "{cut}");
    // A record longer than what is left of its chunk: mcap 0.26 overflowed a length (a panic).
    let over =
        (target("fuse_mcap").run)(&read("fuse_mcap-chunk-record-overruns-chunk")).unwrap_err();
    assert!(over.contains("not a readable MCAP file"), "{over}");
    // An attachment record too short for its own fields: mcap 0.26's parser sliced past it (a
    // panic); fuse no longer parses attachments.
    let short = (target("fuse_mcap").run)(&read("fuse_mcap-short-attachment"));
    assert!(
        short.as_ref().is_err_and(|e| !e.starts_with(VIOLATION)),
        "{short:?}"
    );
    let cdr = (target("zenoh_payload").run)(&read("zenoh_payload-string-claims-4GiB")).unwrap_err();
    assert!(!cdr.starts_with(VIOLATION), "{cdr}");
    let mjpeg =
        (target("mjpeg_stream").run)(&read("mjpeg_stream-endless-header-line")).unwrap_err();
    assert!(mjpeg.contains("longer than 65536 bytes"), "{mjpeg}");
    // A desk reading from a box 6.6e-322 px wide, then the object lifted: Eq. 11's width ratio
    // underflowed to a depth of 0 ± 0. A box under 0.001 px wide is now no detection.
    let narrow = (target("solver").run)(&read("solver-desk-reference-6e-322-px-wide")).unwrap_err();
    assert!(!narrow.starts_with(VIOLATION), "{narrow}");
    let mut solver = deskrange::solver::Solver::new(
        deskrange::solver::Profile::load_str(include_str!("../../assets/demo/profile.toml"))
            .unwrap()
            .1,
    );
    let err = solver
        .solve(&deskrange::solver::Detection {
            track_id: Some(1),
            bbox_xyxy_px: [600.0, 500.0, 600.0 + 1e-10, 700.0],
            support: Some(deskrange::solver::Support::Desk),
        })
        .unwrap_err();
    assert!(err.to_string().contains("narrower than 0.001 px"), "{err}");
}
