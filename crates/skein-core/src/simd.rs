//! # Instruction sets: one binary, the widest vectors the processor has
//!
//! The pair kernel ([`crate::control`]) is written once, as plain loops over
//! the lanes of a chunk, and compiled three times: for the x86-64 baseline
//! (SSE2, two numbers per instruction), for AVX2 with FMA (four) and for
//! AVX-512 (eight). [`dispatch`] runs the widest one the processor has, found
//! at run time, so no build is tied to one machine (`-C target-cpu` is not
//! needed). The compiled variants come from `pulp` (the crate `faer` is built
//! on): its `Arch` checks the processor once and calls the kernel inside a
//! function compiled with the matching target features, with no `unsafe`
//! here.
//!
//! **The same bits at every width.** Each lane computes what the scalar code
//! computes, operation for operation: IEEE-754 addition, multiplication,
//! division, square root and fused multiply-add are correctly rounded at
//! every width, Rust never contracts `a * b + c` by itself (the kernel asks
//! for its fused multiply-adds with `f64::mul_add`), and the partial sums
//! stay [`crate::control`]'s four interleaved ones whatever the vector
//! width. A trajectory is therefore bit-identical for every [`Level`]
//! (tested). A fused multiply-add is one instruction on AVX2 and AVX-512
//! (and on aarch64); at the SSE2 level it is a call to the C library's
//! `fma`, correctly rounded too but slower (docs/performance.md).
//!
//! **Two loops written per width.** The loop that fills the kernel's
//! chunks from an agent's Verlet list
//! ([`crate::control::ControlLaw::add_listed_pair_term`]) reads a vector of
//! the candidates of the agent's cell per turn from their copy
//! ([`crate::neighbors::CellCandidates`]), eight with AVX-512 and four with
//! AVX2, and compresses those in its mask and within range into the chunk:
//! `vcompresspd` on AVX-512, a permutation from a table of the 16 masks of
//! four lanes on AVX2, which has no compress instruction. The Verlet lists'
//! build ([`crate::neighbors::VerletList`]) tests a vector of a cell's
//! candidates per turn and keeps the comparison's mask as the point's
//! list. [`wide`] gives the token of the level that runs; at the SSE2
//! level both run one candidate per turn. Every form keeps the same pairs
//! in the same order, so the chunks, the lists and the bits are the same
//! (tested at every level the processor has).
//!
//! [`set_level`] caps the width for the whole process (to compare them, or
//! to measure one); [`level`] says which one runs.

use std::sync::atomic::{AtomicU8, Ordering};

use pulp::{Arch, WithSimd};

/// A SIMD width of the pair kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    /// The x86-64 baseline (and every other processor): SSE2, 2 lanes of `f64`.
    Sse2,
    /// AVX2 and FMA (x86-64-v3): 4 lanes.
    Avx2,
    /// AVX-512 F/BW/CD/DQ/VL (x86-64-v4): 8 lanes.
    Avx512,
}

impl Level {
    /// Every level, narrowest first.
    pub const ALL: [Level; 3] = [Level::Sse2, Level::Avx2, Level::Avx512];

    /// `sse2`, `avx2` or `avx512`.
    pub fn as_str(self) -> &'static str {
        match self {
            Level::Sse2 => "sse2",
            Level::Avx2 => "avx2",
            Level::Avx512 => "avx512",
        }
    }

    /// The level named by [`Level::as_str`].
    pub fn parse(name: &str) -> Option<Level> {
        Level::ALL.into_iter().find(|l| l.as_str() == name)
    }

    /// `f64` numbers per vector register.
    pub fn lanes(self) -> usize {
        match self {
            Level::Sse2 => 2,
            Level::Avx2 => 4,
            Level::Avx512 => 8,
        }
    }
}

impl std::fmt::Display for Level {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The widest level this processor runs.
pub fn best() -> Level {
    #[cfg(target_arch = "x86_64")]
    match tokens() {
        (_, Some(_)) => return Level::Avx512,
        (Some(_), None) => return Level::Avx2,
        (None, None) => {}
    }
    Level::Sse2
}

/// The levels this processor runs, narrowest first.
pub fn available() -> Vec<Level> {
    Level::ALL.into_iter().filter(|&l| l <= best()).collect()
}

/// The cap of [`set_level`]: 0 for none, else `1 + Level as u8`.
static CAP: AtomicU8 = AtomicU8::new(0);

/// Caps the width for the whole process (`None`: the widest available).
/// An error naming what the processor has when it lacks `level`.
pub fn set_level(level: Option<Level>) -> Result<(), String> {
    if let Some(l) = level
        && l > best()
    {
        let have: Vec<&str> = available().iter().map(|l| l.as_str()).collect();
        return Err(format!("this processor has no {l} (it runs {})", have.join(", ")));
    }
    CAP.store(level.map_or(0, |l| 1 + l as u8), Ordering::Relaxed);
    Ok(())
}

/// The level [`dispatch`] runs now.
pub fn level() -> Level {
    match CAP.load(Ordering::Relaxed) {
        0 => best(),
        c => Level::ALL[(c - 1) as usize].min(best()),
    }
}

/// The processor's instruction-set tokens, detected once: `pulp`'s
/// `Arch::new` tests some twenty feature flags at every call, and the
/// kernel is called once or twice per agent and evaluation.
#[cfg(target_arch = "x86_64")]
fn tokens() -> (Option<pulp::x86::V3>, Option<pulp::x86::V4>) {
    static TOKENS: std::sync::OnceLock<(Option<pulp::x86::V3>, Option<pulp::x86::V4>)> = std::sync::OnceLock::new();
    *TOKENS.get_or_init(|| (pulp::x86::V3::try_new(), pulp::x86::V4::try_new()))
}

/// The token of the level [`level`] runs, for code written per width (it
/// must give the bits of the others).
#[cfg(target_arch = "x86_64")]
#[derive(Debug, Clone, Copy)]
pub enum Wide {
    /// [`Level::Avx512`].
    Avx512(pulp::x86::V4),
    /// [`Level::Avx2`].
    Avx2(pulp::x86::V3),
    /// [`Level::Sse2`]: the plain loops.
    None,
}

/// [`Wide`] for [`level`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub fn wide() -> Wide {
    match (level(), tokens()) {
        (Level::Avx512, (_, Some(v4))) => Wide::Avx512(v4),
        (Level::Avx2, (Some(v3), _)) => Wide::Avx2(v3),
        _ => Wide::None,
    }
}

/// Runs `op` compiled for [`level`].
#[inline(always)]
pub fn dispatch<Op: WithSimd>(op: Op) -> Op::Output {
    #[cfg(target_arch = "x86_64")]
    match (level(), tokens()) {
        (Level::Avx512, (_, Some(v4))) => return Arch::V4(v4).dispatch(op),
        (Level::Avx2, (Some(v3), _)) => return Arch::V3(v3).dispatch(op),
        _ => {}
    }
    Arch::Scalar.dispatch(op)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Held by the unit tests that set the level, so that each sees its own.
    pub(crate) static LEVEL: std::sync::Mutex<()> = std::sync::Mutex::new(());

    #[test]
    fn names_and_the_cap() {
        let _cap = LEVEL.lock().unwrap_or_else(|e| e.into_inner());
        for l in Level::ALL {
            assert_eq!(Level::parse(l.as_str()), Some(l));
        }
        assert_eq!(Level::parse("avx3"), None);
        assert_eq!(available()[0], Level::Sse2);
        assert_eq!(*available().last().unwrap(), best());
        // The narrowest always runs; a level above the processor's is refused
        // with what it has.
        set_level(Some(Level::Sse2)).unwrap();
        assert_eq!(level(), Level::Sse2);
        set_level(None).unwrap();
        assert_eq!(level(), best());
        if best() < Level::Avx512 {
            let e = set_level(Some(Level::Avx512)).unwrap_err();
            assert!(e.contains("no avx512") && e.contains("sse2"), "{e}");
            assert_eq!(level(), best());
        }
    }
}
