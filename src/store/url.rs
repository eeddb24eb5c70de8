//! Where the job store is: `sqlite://PATH` (the embedded default, a file) or
//! `postgres://USER:PASSWORD@HOST:PORT/DB` (a server that many hosts share).

use std::path::{Path, PathBuf};

/// A parsed `--store` URL.
#[derive(Clone, PartialEq, Eq)]
pub enum StoreUrl {
    /// An SQLite file, created if missing.
    Sqlite(PathBuf),
    /// A PostgreSQL connection URL, as given (`postgres://` or `postgresql://`).
    Postgres(String),
}

/// What a `--store` value cannot be.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error("--store '{given}': {reason}")]
pub struct StoreUrlError {
    /// The value with any password replaced (see [`redact`]).
    pub given: String,
    pub reason: &'static str,
}

impl StoreUrl {
    /// The store of `spmhd serve` without `--store`: `spmhd.sqlite` in the data folder.
    pub fn default_in(data: &Path) -> StoreUrl {
        StoreUrl::Sqlite(data.join("spmhd.sqlite"))
    }

    pub fn parse(text: &str) -> Result<StoreUrl, StoreUrlError> {
        let fail = |reason| StoreUrlError {
            given: redact(text),
            reason,
        };
        if let Some(path) = text.strip_prefix("sqlite://") {
            if path.is_empty() {
                return Err(fail(
                    "sqlite:// needs a file path, e.g. sqlite://./spmhd-data/spmhd.sqlite",
                ));
            }
            return Ok(StoreUrl::Sqlite(PathBuf::from(path)));
        }
        let rest = text
            .strip_prefix("postgres://")
            .or_else(|| text.strip_prefix("postgresql://"));
        match rest {
            Some(rest) if !rest.is_empty() && !rest.starts_with('/') => {
                Ok(StoreUrl::Postgres(text.to_string()))
            }
            Some(_) => Err(fail(
                "a PostgreSQL URL names its host: postgres://USER@HOST/DB",
            )),
            None => Err(fail(
                "one of sqlite://PATH or postgres://USER:PASSWORD@HOST/DB",
            )),
        }
    }

    /// Whether many hosts may share this store (a server, not a file).
    pub fn is_shared(&self) -> bool {
        matches!(self, StoreUrl::Postgres(_))
    }
}

/// The URL as it may be shown: with its password (if any) replaced by `***`.
impl std::fmt::Display for StoreUrl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StoreUrl::Sqlite(path) => write!(f, "sqlite://{}", path.display()),
            StoreUrl::Postgres(url) => f.write_str(&redact(url)),
        }
    }
}

/// Never prints a password, not even in a `{:?}` of a configuration.
impl std::fmt::Debug for StoreUrl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "StoreUrl({self})")
    }
}

/// `scheme://user:password@host/...` with the password replaced by `***`; also any
/// `password=` query parameter. Text without a password comes back as it is.
pub fn redact(url: &str) -> String {
    let (head, query) = match url.split_once('?') {
        Some((h, q)) => (h, Some(q)),
        None => (url, None),
    };
    let mut out = match head.split_once("://") {
        Some((scheme, rest)) => {
            // The authority ends at the first '/'; its user info at the last '@'.
            let (authority, path) = rest.split_at(rest.find('/').unwrap_or(rest.len()));
            let authority = match authority.rsplit_once('@') {
                Some((user_info, host)) => match user_info.split_once(':') {
                    Some((user, _password)) => format!("{user}:***@{host}"),
                    None => authority.to_string(),
                },
                None => authority.to_string(),
            };
            format!("{scheme}://{authority}{path}")
        }
        None => head.to_string(),
    };
    if let Some(query) = query {
        let params: Vec<String> = query
            .split('&')
            .map(|p| match p.split_once('=') {
                Some((k, _)) if k.eq_ignore_ascii_case("password") => format!("{k}=***"),
                _ => p.to_string(),
            })
            .collect();
        out.push('?');
        out.push_str(&params.join("&"));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passwords_never_show() {
        assert_eq!(
            redact("postgres://spmhd:s3cr:et@db.example:5432/jobs"),
            "postgres://spmhd:***@db.example:5432/jobs"
        );
        assert_eq!(
            redact("postgres://a:b@h/db?password=x&sslmode=require"),
            "postgres://a:***@h/db?password=***&sslmode=require"
        );
        assert_eq!(redact("postgres://alice@h/db"), "postgres://alice@h/db");
        let url = StoreUrl::parse("postgresql://u:hunter2@h/db").unwrap();
        assert!(!format!("{url} {url:?}").contains("hunter2"));
        let err = StoreUrl::parse("mysql://u:hunter2@h/db").unwrap_err();
        assert!(!err.to_string().contains("hunter2"), "{err}");
    }

    #[test]
    fn sqlite_and_postgres_urls_parse_others_do_not() {
        assert_eq!(
            StoreUrl::parse("sqlite://./d/s.sqlite"),
            Ok(StoreUrl::Sqlite(PathBuf::from("./d/s.sqlite")))
        );
        assert_eq!(
            StoreUrl::parse("sqlite:///abs/s.sqlite"),
            Ok(StoreUrl::Sqlite(PathBuf::from("/abs/s.sqlite")))
        );
        assert!(StoreUrl::parse("postgres://u@h/db").unwrap().is_shared());
        for bad in [
            "sqlite://",
            "postgres://",
            "postgres:///db",
            "./file.sqlite",
            "",
        ] {
            assert!(StoreUrl::parse(bad).is_err(), "{bad}");
        }
    }
}
