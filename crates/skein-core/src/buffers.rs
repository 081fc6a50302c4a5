//! # Buffers sized to what they hold
//!
//! A `Vec` grows by doubling, so a buffer refilled as a swarm gathers ends
//! with up to twice the memory it uses. At 10⁶ agents the lists and graph
//! rows are hundreds of megabytes each; these helpers keep every such
//! buffer within a quarter above its length.

/// Clears `v` and resizes it to `len` copies of `value`, its capacity at
/// most a quarter above `len`. Where the old allocation is too small or too
/// large it is freed before the new one is made, so the two never coexist.
pub fn refill<T: Clone>(v: &mut Vec<T>, len: usize, value: T) {
    v.clear();
    if v.capacity() < len || v.capacity() > len + len / 4 {
        *v = Vec::new();
        v.reserve_exact(len);
    }
    v.resize(len, value);
}

/// Shrinks `v`'s capacity to an eighth above its length where it holds more
/// than a quarter spare.
pub fn trim_spare<T>(v: &mut Vec<T>) {
    let len = v.len();
    if v.capacity() > len + len / 4 {
        v.shrink_to(len + len / 8);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refilled_and_trimmed_buffers_hold_at_most_a_quarter_spare() {
        let mut v: Vec<u32> = Vec::new();
        for len in [1000, 1100, 5000, 40, 0, 3] {
            refill(&mut v, len, 7);
            assert_eq!(v.len(), len);
            assert!(v.iter().all(|&x| x == 7));
            assert!(v.capacity() >= len && v.capacity() <= len + len / 4, "{len}: capacity {}", v.capacity());
        }
        let mut w: Vec<u64> = Vec::new();
        for k in 0..1000 {
            w.push(k);
        }
        let cap = w.capacity();
        assert!(cap >= 1024, "doubling left {cap}");
        trim_spare(&mut w);
        assert!(w.capacity() <= 1000 + 250, "trimmed to {}", w.capacity());
        assert_eq!(w, (0..1000).collect::<Vec<u64>>());
        // Within a quarter: left as it is.
        let mut u: Vec<u8> = Vec::with_capacity(110);
        u.extend(0..100);
        trim_spare(&mut u);
        assert_eq!(u.capacity(), 110);
    }
}
