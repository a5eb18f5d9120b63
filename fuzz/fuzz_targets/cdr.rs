#![no_main]
//! `bumpstop_harness::fuzzing`'s `cdr` target.

libfuzzer_sys::fuzz_target!(|data: &[u8]| bumpstop_harness::fuzzing::run("cdr", data));
