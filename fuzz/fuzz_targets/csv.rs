#![no_main]
//! `bumpstop::fuzzing`'s `csv` target.

libfuzzer_sys::fuzz_target!(|data: &[u8]| bumpstop::fuzzing::run("csv", data));
