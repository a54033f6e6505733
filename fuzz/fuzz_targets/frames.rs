//! Pure framing: the input is one datagram's bytes (MAVLink v1/v2 frames,
//! signing, junk), fed as a single datagram chunk `[0][len lo][len hi]`.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let bytes = &data[..data.len().min(usize::from(u16::MAX))];
    let mut input = Vec::with_capacity(bytes.len() + 3);
    input.push(0);
    input.extend_from_slice(&(bytes.len() as u16).to_le_bytes());
    input.extend_from_slice(bytes);
    autopilot::shell::gcs::fuzz::one_input(&input);
});
