#![no_main]
//! `bumpstop::fuzzing`'s `suite` target.

libfuzzer_sys::fuzz_target!(|data: &[u8]| bumpstop::fuzzing::run("suite", data));
