#![no_main]
//! `bumpstop::fuzzing`'s `monitor` target.

libfuzzer_sys::fuzz_target!(|data: &[u8]| bumpstop::fuzzing::run("monitor", data));
