#![no_main]
//! `bumpstop::fuzzing`'s `cdr` target.

libfuzzer_sys::fuzz_target!(|data: &[u8]| bumpstop::fuzzing::run("cdr", data));
