//! Which compiled path the hot loops take on this CPU.

/// True when this CPU runs the x86-64-v3 paths (AVX2 and FMA): the ball loop, the Newmark step
/// and the decimator's dot products are compiled twice and chosen by this at construction.
pub fn x86_64_v3_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
