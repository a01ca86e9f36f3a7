//! Content fingerprints: a stable 64-bit hash of what a model was trained on, so that a
//! model combined with the wrong input, or a run resumed on other data, is refused rather
//! than silently wrong.
//!
//! The hash is FNV-1a, 64-bit (Fowler, Noll and Vo; the offset basis and prime are those
//! of the IETF draft `draft-eastlake-fnv`): a few lines of std, the same on every
//! platform and Rust version (unlike `std::hash::DefaultHasher`, whose algorithm may
//! change), and fast enough for the datasets we train on (about 1 GB/s). It guards against
//! mistakes, not adversaries: nothing here is secret.
//!
//! Numbers are hashed as little-endian bytes, lengths before sequences, so that the same
//! content gives the same fingerprint whether it is in memory or read back from a file.

use serde::{Deserialize, Serialize};

/// A content fingerprint, written as 16 hexadecimal digits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Fingerprint(u64);

impl std::fmt::Display for Fingerprint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:016x}", self.0)
    }
}

impl From<Fingerprint> for String {
    fn from(f: Fingerprint) -> String {
        f.to_string()
    }
}

impl TryFrom<String> for Fingerprint {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        if s.len() != 16 || !s.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(format!("`{s}` is no fingerprint (16 hexadecimal digits)"));
        }
        u64::from_str_radix(&s, 16)
            .map(Fingerprint)
            .map_err(|e| format!("`{s}`: {e}"))
    }
}

/// An FNV-1a (64-bit) hasher over the parts of one thing.
#[derive(Debug, Clone)]
pub struct Hasher(u64);

impl Default for Hasher {
    fn default() -> Self {
        Hasher::new()
    }
}

impl Hasher {
    /// FNV-1a's 64-bit offset basis.
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    /// FNV-1a's 64-bit prime (2⁴⁰ + 2⁸ + 0xb3).
    const PRIME: u64 = 0x0000_0100_0000_01b3;

    /// A hasher of nothing yet.
    pub fn new() -> Self {
        Hasher(Self::OFFSET)
    }

    /// Hash `bytes`.
    pub fn bytes(&mut self, bytes: &[u8]) -> &mut Self {
        let mut h = self.0;
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(Self::PRIME);
        }
        self.0 = h;
        self
    }

    /// Hash a length or a count (as 8 bytes, whatever the platform's `usize`).
    pub fn count(&mut self, n: usize) -> &mut Self {
        self.bytes(&(n as u64).to_le_bytes())
    }

    /// Hash a labelled part: its label, then its bytes with their length before them, so
    /// that parts cannot run into each other.
    pub fn part(&mut self, label: &str, bytes: &[u8]) -> &mut Self {
        self.count(label.len()).bytes(label.as_bytes());
        self.count(bytes.len()).bytes(bytes)
    }

    /// Hash a labelled run of `f32`s, as little-endian bytes.
    pub fn f32s(&mut self, label: &str, values: &[f32]) -> &mut Self {
        self.count(label.len())
            .bytes(label.as_bytes())
            .count(values.len());
        for v in values {
            self.bytes(&v.to_le_bytes());
        }
        self
    }

    /// The fingerprint of everything hashed.
    pub fn finish(&self) -> Fingerprint {
        Fingerprint(self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_matches_the_published_test_vectors_and_round_trips_as_text() {
        // draft-eastlake-fnv, FNV-1a 64: "" and "a" and "foobar".
        assert_eq!(Hasher::new().finish().0, 0xcbf2_9ce4_8422_2325);
        assert_eq!(Hasher::new().bytes(b"a").finish().0, 0xaf63_dc4c_8601_ec8c);
        assert_eq!(
            Hasher::new().bytes(b"foobar").finish().0,
            0x8594_4171_f739_67e8
        );
        let f = Hasher::new().bytes(b"a").finish();
        let text = serde_json::to_string(&f).unwrap();
        assert_eq!(text, "\"af63dc4c8601ec8c\"");
        assert_eq!(serde_json::from_str::<Fingerprint>(&text).unwrap(), f);
        assert!(serde_json::from_str::<Fingerprint>("\"xyz\"").is_err());
        // Labelled parts do not run into each other.
        let ab = Hasher::new().part("x", b"ab").part("y", b"").finish();
        let a_b = Hasher::new().part("x", b"a").part("y", b"b").finish();
        assert_ne!(ab, a_b);
    }
}
