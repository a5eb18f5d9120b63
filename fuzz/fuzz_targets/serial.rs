#![no_main]
//! `bumpstop::fuzzing`'s `serial` target.

libfuzzer_sys::fuzz_target!(|data: &[u8]| bumpstop::fuzzing::run("serial", data));
