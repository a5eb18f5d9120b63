#![no_main]
//! `bumpstop_harness::fuzzing`'s `sample` target.

libfuzzer_sys::fuzz_target!(|data: &[u8]| bumpstop_harness::fuzzing::run("sample", data));
