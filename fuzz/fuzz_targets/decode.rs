#![no_main]
//! `cargo fuzz run decode`: see `octopus_fuzz::decode` and docs/FUZZING.md.

libfuzzer_sys::fuzz_target!(|data: &[u8]| octopus_fuzz::decode::run(data));
