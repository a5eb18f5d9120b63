#![no_main]
//! `bumpstop::fuzzing`'s `mcap` target.

libfuzzer_sys::fuzz_target!(|data: &[u8]| bumpstop::fuzzing::run("mcap", data));
