//! Design analysis: discrete-time loop margins at candidate control rates.

pub mod margins;
