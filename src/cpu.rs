//! What the processor offers beyond the x86-64 baseline, for the hot loops built twice.
//!
//! The binary targets the baseline (SSE2), so it runs on any x86-64 processor; the few
//! loops that dominate a frame (the network's product, the descriptors, the ridge
//! updates) are also compiled inside a `#[target_feature(enable = "avx2,fma")]` wrapper
//! and take that copy when [`has_avx2_fma`] says the processor runs it. Rust never fuses
//! `a·b + c` on its own, so both copies compute the same values except where the code
//! asks for `mul_add`.

/// Whether the processor has AVX2 and F16C (8-lane registers, half-precision loads).
#[inline]
pub fn has_avx2_f16c() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("f16c")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether the processor has AVX2 and FMA (8-lane registers, fused multiply-adds).
/// The standard library asks the processor once and caches the answer.
#[inline]
pub fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
