//! FNV-1a, 64 bits: the fingerprint of a config (a cell's key), of a sweep
//! plan, and of a checkpoint's tensors. Its value is fixed by its
//! definition (unlike std's hasher), so keys and checksums stay valid
//! across Rust releases and machines; it detects accidents, not attacks.
//! Public for the tests that fingerprint a run's files the same way
//! (`dac-cli/tests/golden_runs.rs`).

/// The offset basis: the hash of no bytes.
pub(crate) const OFFSET_BASIS: u64 = 0xcbf2_9ce4_8422_2325;

/// The FNV prime of 64 bits.
const PRIME: u64 = 0x0100_0000_01b3;

/// Continues `hash` over `bytes`.
pub(crate) fn extend(hash: &mut u64, bytes: &[u8]) {
    for &b in bytes {
        *hash ^= u64::from(b);
        *hash = hash.wrapping_mul(PRIME);
    }
}

/// The hash of `bytes`.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h = OFFSET_BASIS;
    extend(&mut h, bytes);
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_matches_its_reference_values() {
        // The published test vectors of FNV-1a 64.
        assert_eq!(fnv1a(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a(b"a"), 0xaf63dc4c8601ec8c);
        assert_eq!(fnv1a(b"foobar"), 0x85944171f73967e8);
    }
}
