//! Executing a schedule on the real or the virtual clock.

pub mod clock;
pub(crate) mod executor;
pub mod open;
pub mod store;
pub mod truth;
