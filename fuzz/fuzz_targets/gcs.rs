//! The whole ground-station side, socket-free: an input is a sequence of
//! chunks (datagrams, structured messages, control ticks, health), see
//! `autopilot::shell::gcs::fuzz`. Seeds: `fuzz/corpus/gcs/`
//! (`cargo test -p autopilot --test fuzz_corpus -- --ignored make_seed_corpus`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    autopilot::shell::gcs::fuzz::one_input(data);
});
