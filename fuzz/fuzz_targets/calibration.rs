#![no_main]
//! `bumpstop_harness::fuzzing`'s `calibration` target.

libfuzzer_sys::fuzz_target!(|data: &[u8]| bumpstop_harness::fuzzing::run("calibration", data));
