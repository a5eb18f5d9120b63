#![no_main]
//! `bumpstop_harness::fuzzing`'s `suite` target.

libfuzzer_sys::fuzz_target!(|data: &[u8]| bumpstop_harness::fuzzing::run("suite", data));
