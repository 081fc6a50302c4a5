//! # Parallel switch
//!
//! The agents of a swarm are computed in parallel (feature `parallel`,
//! rayon) from a size on; below it, waking the other threads costs more
//! than it saves. Each agent's sum runs over its candidates in a fixed
//! order whatever the thread count, so results are bit-identical with and
//! without threads.

/// Swarms (or edge lists) at least this large are processed in parallel.
pub const PARALLEL_MIN_AGENTS: usize = 512;
