#![no_main]
//! `bumpstop::fuzzing`'s `scenario` target.

libfuzzer_sys::fuzz_target!(|data: &[u8]| bumpstop::fuzzing::run("scenario", data));
