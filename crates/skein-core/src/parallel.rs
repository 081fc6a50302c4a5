//! # Parallel switch
//!
//! The agents of a swarm are computed in parallel (feature `parallel`,
//! rayon) from a size on; below it, waking the other threads costs more
//! than it saves. Each agent's sum runs over its candidates in a fixed
//! order whatever the thread count, so results are bit-identical with and
//! without threads. [`split_lengths`] cuts one flat output buffer into the
//! parts the blocks of agents fill.

/// Swarms (or edge lists) at least this large are processed in parallel.
pub const PARALLEL_MIN_AGENTS: usize = 512;

/// `v` cut into consecutive parts of the given lengths (summing to at most
/// `v.len()`): one part per block of agents, for blocks filled in parallel
/// into one flat buffer.
pub fn split_lengths<T>(mut v: &mut [T], lengths: impl IntoIterator<Item = usize>) -> Vec<&mut [T]> {
    lengths
        .into_iter()
        .map(|len| {
            let (part, rest) = std::mem::take(&mut v).split_at_mut(len);
            v = rest;
            part
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_are_consecutive_with_the_given_lengths() {
        let mut v: Vec<u32> = (0..10).collect();
        let parts = split_lengths(&mut v, [3, 0, 4, 2]);
        let got: Vec<Vec<u32>> = parts.iter().map(|p| p.to_vec()).collect();
        assert_eq!(got, vec![vec![0, 1, 2], vec![], vec![3, 4, 5, 6], vec![7, 8]]);
    }
}
