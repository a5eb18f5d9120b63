#![no_main]
//! `bumpstop::fuzzing`'s `calibration` target.

libfuzzer_sys::fuzz_target!(|data: &[u8]| bumpstop::fuzzing::run("calibration", data));
