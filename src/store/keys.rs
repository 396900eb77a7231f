//! API keys: random, shown once, stored as their SHA-256.
//!
//! A plain (unsalted, fast) hash is enough here: the keys carry 256 random bits, so there is
//! no dictionary to try, and the lookup by hash stays one indexed query per request.

use super::{Result, hex, random_bytes};
use sha2::{Digest, Sha256};

/// What a key's text starts with, so it can be told apart in logs and secret scanners.
pub const KEY_PREFIX: &str = "pednav_";

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ApiKey {
    pub id: i64,
    pub name: String,
    pub created_at: String,
    pub revoked_at: Option<String>,
}

/// How a key is stored.
pub(super) fn hash(key: &str) -> String {
    hex(&Sha256::digest(key.as_bytes()))
}

/// A new key's text: the prefix and 256 random bits.
pub(super) fn new_key() -> Result<String> {
    Ok(format!("{KEY_PREFIX}{}", hex(&random_bytes::<32>()?)))
}
