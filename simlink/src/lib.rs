//! The simulator link (under construction).
