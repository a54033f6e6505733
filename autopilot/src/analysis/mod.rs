//! Analysis: discrete-time loop margins at candidate control rates, and the
//! running error statistics of flight reports.

pub mod margins;
pub mod stats;
