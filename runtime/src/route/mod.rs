//! Transfer routing over the DCG. See `README.md` beside this file.

pub mod sdc;

pub use sdc::{ChannelState, Hop, Route};

/// How a scheduler finds fetch paths.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RoutePolicy {
    /// Smallest Datapath Contention: earliest arrival over any path, channel load included.
    Sdc,
    /// A single direct hop from the best source (fewest hops where there is none).
    Direct,
}
