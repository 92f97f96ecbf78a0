//! Episode seeds: a keyed hash of (suite, scene, episode), so every agent
//! meets the same episodes and nobody without the secret can predict them.
//!
//! `seed = first 8 bytes (big-endian) of HMAC-SHA256(secret, message)` where
//! the message is `"octopus-arm/evaluate/v1"`, then the suite name, the scene
//! label (each preceded by its length as a big-endian u64, so no two inputs
//! share a message) and the episode index as a big-endian u32.
//!
//! The log records `seed_hash = hex(SHA-256(seed as 8 big-endian bytes))`:
//! once the organiser reveals the secret, anyone can recompute each seed and
//! check it against the log, while before that the hash gives nothing away.

use super::suite::Secret;
use hmac::{Hmac, Mac};
use sha2::{Digest, Sha256};

/// Domain separation: seeds of this scheme never collide with other uses
/// of the same secret.
const DOMAIN: &[u8] = b"octopus-arm/evaluate/v1";

/// The seed of episode `episode` of scene `scene` in suite `suite`.
pub fn episode_seed(secret: &Secret, suite: &str, scene: &str, episode: u32) -> u64 {
    // HMAC accepts keys of any length, so this cannot fail.
    let mut mac = Hmac::<Sha256>::new_from_slice(secret.as_bytes())
        .unwrap_or_else(|_| unreachable!("HMAC takes keys of any length"));
    mac.update(DOMAIN);
    for part in [suite.as_bytes(), scene.as_bytes()] {
        mac.update(&(part.len() as u64).to_be_bytes());
        mac.update(part);
    }
    mac.update(&episode.to_be_bytes());
    let out = mac.finalize().into_bytes();
    let mut first = [0u8; 8];
    first.copy_from_slice(&out[..8]);
    u64::from_be_bytes(first)
}

/// The public fingerprint of a seed, as written in the log.
pub fn seed_hash(seed: u64) -> String {
    hex(&Sha256::digest(seed.to_be_bytes()))
}

/// Lower-case hex of `bytes`.
fn hex(bytes: &[u8]) -> String {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    let mut s = String::with_capacity(bytes.len() * 2);
    for b in bytes {
        s.push(DIGITS[usize::from(b >> 4)] as char);
        s.push(DIGITS[usize::from(b & 0x0f)] as char);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn secret(s: &str) -> Secret {
        Secret::new(s.as_bytes()).unwrap()
    }

    #[test]
    fn seeds_depend_on_every_input_and_nothing_else() {
        let k = secret("k");
        let s = episode_seed(&k, "suite", "food", 0);
        assert_eq!(s, episode_seed(&k, "suite", "food", 0));
        assert_ne!(s, episode_seed(&k, "suite", "food", 1));
        assert_ne!(s, episode_seed(&k, "suite", "target", 0));
        assert_ne!(s, episode_seed(&k, "suite2", "food", 0));
        assert_ne!(s, episode_seed(&secret("k2"), "suite", "food", 0));
        // Length prefixes: moving a byte between the fields changes the seed.
        assert_ne!(
            episode_seed(&k, "ab", "c", 0),
            episode_seed(&k, "a", "bc", 0)
        );
    }

    #[test]
    fn the_seed_is_the_documented_hmac() {
        // Recomputed by hand from the definition with a reference HMAC: key
        // "k", message DOMAIN || len("s") || "s" || len("x") || "x" || 0u32.
        let mut mac = Hmac::<Sha256>::new_from_slice(b"k").unwrap();
        let mut msg = DOMAIN.to_vec();
        msg.extend_from_slice(&1u64.to_be_bytes());
        msg.push(b's');
        msg.extend_from_slice(&1u64.to_be_bytes());
        msg.push(b'x');
        msg.extend_from_slice(&7u32.to_be_bytes());
        mac.update(&msg);
        let out = mac.finalize().into_bytes();
        let want = u64::from_be_bytes(out[..8].try_into().unwrap());
        assert_eq!(episode_seed(&secret("k"), "s", "x", 7), want);
    }

    #[test]
    fn seed_hash_is_sha256_hex() {
        // SHA-256 of eight zero bytes.
        assert_eq!(
            seed_hash(0),
            "af5570f5a1810b7af78caf4bc70a660f0df51e42baf91d4de5b2328de0e83dfc"
        );
        assert_eq!(seed_hash(1).len(), 64);
        assert_ne!(seed_hash(1), seed_hash(2));
    }
}
