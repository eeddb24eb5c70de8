//! Stores for tests and benchmarks: a fresh PostgreSQL database per test, so that tests
//! running at once never see each other's jobs.

use sqlx::postgres::PgPoolOptions;

use super::{StoreError, StoreUrl};

/// The environment variable that names a PostgreSQL server for tests
/// (`postgres://USER:PASSWORD@127.0.0.1:5432/DB`; the user may create databases).
pub const POSTGRES_ENV: &str = "SPMHD_TEST_POSTGRES";

/// The server of [`POSTGRES_ENV`]: `None` when it is unset, unless `CI` is set, when a
/// test that needs it must fail rather than pass without it.
pub fn postgres_server() -> Option<String> {
    match std::env::var(POSTGRES_ENV) {
        Ok(url) if !url.is_empty() => Some(url),
        _ if std::env::var_os("CI").is_some_and(|v| v != "0" && !v.is_empty()) => {
            panic!("CI is set but {POSTGRES_ENV} is not: the PostgreSQL tests cannot be skipped")
        }
        _ => None,
    }
}

/// Creates an empty database on the server `admin_url` points to and returns its URL.
pub async fn fresh_postgres(admin_url: &str) -> Result<StoreUrl, StoreError> {
    let name = format!("spmhd_t_{}", uuid::Uuid::new_v4().simple());
    let admin = PgPoolOptions::new()
        .max_connections(1)
        .connect(admin_url)
        .await?;
    // A name of hex digits made here, not user input: safe to splice into the statement.
    sqlx::query(&format!("CREATE DATABASE {name}"))
        .execute(&admin)
        .await?;
    admin.close().await;
    let (base, query) = match admin_url.split_once('?') {
        Some((b, q)) => (b, format!("?{q}")),
        None => (admin_url, String::new()),
    };
    let server = base.rsplit_once('/').map_or(base, |(server, _db)| server);
    Ok(StoreUrl::Postgres(format!("{server}/{name}{query}")))
}
