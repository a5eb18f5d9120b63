#![no_main]
//! `bumpstop_harness::fuzzing`'s `csv` target.

libfuzzer_sys::fuzz_target!(|data: &[u8]| bumpstop_harness::fuzzing::run("csv", data));
