#![no_main]
//! `cargo fuzz run session`: see `octopus_fuzz::session` and docs/FUZZING.md.

libfuzzer_sys::fuzz_target!(|data: &[u8]| octopus_fuzz::session::run(data));
