#![no_main]
//! `bumpstop::fuzzing`'s `sample` target.

libfuzzer_sys::fuzz_target!(|data: &[u8]| bumpstop::fuzzing::run("sample", data));
