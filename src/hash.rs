//! FNV-1a 64, the one hash behind every fingerprint: a training frame's (stored in the model
//! file and checked when a clip is opened), a model file's checksum, a pose's handles. Fast,
//! stable across builds and platforms, and not cryptographic: it tells contents apart, it
//! does not defend against forgery. Imports nothing.

/// The FNV-1a 64 offset basis: the hash of no bytes.
pub const FNV1A_BASIS: u64 = 0xcbf2_9ce4_8422_2325;

/// FNV-1a 64 hash of bytes (used as a per-frame fingerprint in model files).
pub fn fingerprint(bytes: &[u8]) -> u64 {
    fnv1a_continue(FNV1A_BASIS, bytes)
}

/// FNV-1a 64 of `bytes` continuing from the hash `h` of what came before them (so a hash can be
/// taken over several pieces without joining them).
pub fn fnv1a_continue(h: u64, bytes: &[u8]) -> u64 {
    bytes.iter().fold(h, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_known_values() {
        assert_eq!(fingerprint(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fingerprint(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fingerprint(b"foobar"), 0x8594_4171_f739_67e8);
        assert_eq!(fnv1a_continue(fingerprint(b"foo"), b"bar"), fingerprint(b"foobar"));
    }
}
