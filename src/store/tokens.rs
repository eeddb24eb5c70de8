//! The SQL of bearer tokens. A token is printed once when it is made; the store keeps
//! only its SHA-256, so that a copy of the database gives no one a working token.

use serde::Serialize;
use sha2::{Digest, Sha256};

use super::{now_ms, Store, StoreError};

/// A token as the store knows it (never the token itself).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct TokenRecord {
    pub name: String,
    pub admin: bool,
    /// Unix milliseconds.
    pub created_at: i64,
}

/// A new token: its secret, to be shown once, and what is stored of it.
#[derive(Debug, Clone)]
pub struct Token {
    pub secret: String,
    pub record: TokenRecord,
}

/// Tokens start with this, so that one in a log or a paste is recognisable.
const PREFIX: &str = "spmhd_";

/// SHA-256 of a token, hex: what the store looks tokens up by. Tokens carry 244 random
/// bits, so a fast hash is enough (no password stretching is needed against guessing).
pub fn token_hash(secret: &str) -> String {
    hex::encode(Sha256::digest(secret.as_bytes()))
}

/// 244 random bits (two version-4 UUIDs, from the operating system's generator), hex.
fn new_secret() -> String {
    let a = uuid::Uuid::new_v4().simple().to_string();
    let b = uuid::Uuid::new_v4().simple().to_string();
    format!("{PREFIX}{a}{b}")
}

impl Store {
    /// Makes a token named `name`. `Ok(None)` if the name is taken.
    pub async fn create_token(&self, name: &str, admin: bool) -> Result<Option<Token>, StoreError> {
        let secret = new_secret();
        let created_at = now_ms();
        let done = on_pool!(self, |pool| sqlx::query(&self.sql(
            "INSERT INTO tokens (name, hash, admin, created_at) VALUES (?, ?, ?, ?) \
             ON CONFLICT (name) DO NOTHING"
        ),)
        .bind(name)
        .bind(token_hash(&secret))
        .bind(admin)
        .bind(created_at)
        .execute(pool)
        .await?
        .rows_affected());
        if done == 0 {
            return Ok(None);
        }
        Ok(Some(Token {
            secret,
            record: TokenRecord {
                name: name.to_string(),
                admin,
                created_at,
            },
        }))
    }

    pub async fn list_tokens(&self) -> Result<Vec<TokenRecord>, StoreError> {
        let rows: Vec<(String, bool, i64)> = on_pool!(self, |pool| sqlx::query_as(
            &self.sql("SELECT name, admin, created_at FROM tokens ORDER BY name")
        )
        .fetch_all(pool)
        .await?);
        Ok(rows
            .into_iter()
            .map(|(name, admin, created_at)| TokenRecord {
                name,
                admin,
                created_at,
            })
            .collect())
    }

    /// Revokes the token `name`; `false` if there is none. Its jobs keep their owner.
    pub async fn revoke_token(&self, name: &str) -> Result<bool, StoreError> {
        let done = on_pool!(self, |pool| sqlx::query(
            &self.sql("DELETE FROM tokens WHERE name = ?")
        )
        .bind(name)
        .execute(pool)
        .await?
        .rows_affected());
        Ok(done == 1)
    }

    /// Whether any token exists: once one does, every `/v1` route asks for one.
    pub async fn has_tokens(&self) -> Result<bool, StoreError> {
        let (any,): (bool,) = on_pool!(self, |pool| sqlx::query_as(
            &self.sql("SELECT EXISTS (SELECT 1 FROM tokens)")
        )
        .fetch_one(pool)
        .await?);
        Ok(any)
    }

    /// The token whose secret is `secret`, if any.
    pub async fn find_token(&self, secret: &str) -> Result<Option<TokenRecord>, StoreError> {
        let row: Option<(String, bool, i64)> = on_pool!(self, |pool| sqlx::query_as(
            &self.sql("SELECT name, admin, created_at FROM tokens WHERE hash = ?")
        )
        .bind(token_hash(secret))
        .fetch_optional(pool)
        .await?);
        Ok(row.map(|(name, admin, created_at)| TokenRecord {
            name,
            admin,
            created_at,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_token_is_found_by_its_secret_only_and_stored_as_a_hash() {
        let dir = tempfile::tempdir().expect("tempdir");
        let store = Store::open(&dir.path().join("s.sqlite"))
            .await
            .expect("store");
        assert!(!store.has_tokens().await.unwrap());
        let t = store
            .create_token("alice", false)
            .await
            .unwrap()
            .expect("new");
        assert!(t.secret.starts_with(PREFIX) && t.secret.len() == PREFIX.len() + 64);
        assert!(
            store.create_token("alice", true).await.unwrap().is_none(),
            "name taken"
        );
        assert!(store.has_tokens().await.unwrap());
        assert_eq!(
            store.find_token(&t.secret).await.unwrap(),
            Some(t.record.clone())
        );
        assert_eq!(store.find_token("spmhd_guess").await.unwrap(), None);
        let (stored,): (String,) =
            on_pool!(store, |pool| sqlx::query_as("SELECT hash FROM tokens")
                .fetch_one(pool)
                .await
                .unwrap());
        assert_eq!(stored, token_hash(&t.secret));
        assert_ne!(stored, t.secret);
        assert!(store.revoke_token("alice").await.unwrap());
        assert!(!store.revoke_token("alice").await.unwrap());
        assert_eq!(store.find_token(&t.secret).await.unwrap(), None);
    }
}
