#![no_main]
//! `cargo fuzz run frame`: see `octopus_fuzz::frame` and docs/FUZZING.md.

libfuzzer_sys::fuzz_target!(|data: &[u8]| octopus_fuzz::frame::run(data));
