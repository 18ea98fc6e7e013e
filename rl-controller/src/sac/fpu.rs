//! Denormal floats flushed to zero while the learner updates.
//!
//! Adam's moments of a weight whose gradient is zero (a dead ReLU unit, a saturated output)
//! decay geometrically towards zero and become denormal after a few hundred steps; on x86 each
//! arithmetic operation on a denormal takes a microcode assist of a hundred cycles or more. With
//! flush-to-zero and denormals-are-zero set in MXCSR (what `torch.set_flush_denormal(True)`
//! does) such values are zero instead: below 1.2e-38 they change no update measurably. The
//! mode is set for the duration of one update and then restored, so nothing else on the thread
//! (the plant simulation) sees it.

/// Runs `f` with denormals flushed to zero (x86-64; elsewhere `f` runs unchanged).
pub(crate) fn without_denormals<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        /// MXCSR flush-to-zero (bit 15) and denormals-are-zero (bit 6).
        const FTZ_DAZ: u32 = (1 << 15) | (1 << 6);
        let saved = mxcsr();
        set_mxcsr(saved | FTZ_DAZ);
        let out = f();
        set_mxcsr(saved);
        out
    }
    #[cfg(not(target_arch = "x86_64"))]
    f()
}

#[cfg(target_arch = "x86_64")]
fn mxcsr() -> u32 {
    let mut value = 0u32;
    // SAFETY: `stmxcsr` stores the 32-bit MXCSR register (SSE, part of x86-64) at the address,
    // a live, aligned u32.
    unsafe {
        std::arch::asm!("stmxcsr [{}]", in(reg) &mut value, options(nostack, preserves_flags));
    }
    value
}

#[cfg(target_arch = "x86_64")]
fn set_mxcsr(value: u32) {
    // SAFETY: `ldmxcsr` loads MXCSR from a live, aligned u32; the values written are the
    // thread's own with only the FTZ and DAZ bits changed, which alter nothing but how this
    // thread treats denormal floats.
    unsafe {
        std::arch::asm!("ldmxcsr [{}]", in(reg) &value, options(nostack, preserves_flags, readonly));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn denormals_are_zero_inside_and_kept_outside() {
        let tiny = std::hint::black_box(f32::MIN_POSITIVE);
        let half = |x: f32| std::hint::black_box(x) * std::hint::black_box(0.5);
        assert!(half(tiny) > 0.0, "a denormal outside");
        #[cfg(target_arch = "x86_64")]
        assert_eq!(without_denormals(|| half(tiny)), 0.0);
        assert!(half(tiny) > 0.0, "the mode is restored");
    }
}
