//! The u64 seed carried by two FMI Integers.

/// The plant's u64 seed from the two FMI Integers that carry it: `high:low`, each half read as an
/// unsigned 32-bit pattern (so seed 2^40 + 3 is high = 256, low = 3, and low = -1 is 2^32 - 1).
pub fn seed_from_halves(low: i32, high: i32) -> u64 {
    (u64::from(high as u32) << 32) | u64::from(low as u32)
}

/// The two FMI Integers (low, high) that carry a u64 seed; the inverse of [`seed_from_halves`].
pub fn seed_to_halves(seed: u64) -> (i32, i32) {
    ((seed & 0xFFFF_FFFF) as u32 as i32, (seed >> 32) as u32 as i32)
}
