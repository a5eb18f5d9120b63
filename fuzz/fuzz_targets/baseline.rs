#![no_main]
//! `bumpstop::fuzzing`'s `baseline` target.

libfuzzer_sys::fuzz_target!(|data: &[u8]| bumpstop::fuzzing::run("baseline", data));
