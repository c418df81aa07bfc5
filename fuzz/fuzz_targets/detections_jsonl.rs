#![no_main]
//! libFuzzer over the `detections_jsonl` target of tests/fuzz_targets/mod.rs: a panic or a broken invariant
//! is a crash.

#[path = "../../tests/fuzz_targets/mod.rs"]
mod fuzz_targets;

libfuzzer_sys::fuzz_target!(|data: &[u8]| fuzz_targets::check("detections_jsonl", data));
