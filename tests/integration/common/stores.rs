//! The three store backends for tests: memory, SQLite in a fresh folder, and PostgreSQL in a fresh
//! schema of the database `SPALL_TEST_DATABASE_URL` names. Without that variable the PostgreSQL tests say
//! so loudly and skip; `SPALL_REQUIRE_POSTGRES=1` (set by `.ci/run`) makes that a failure.
#![allow(dead_code)]

use spall::store::{MemoryStore, PostgresStore, SqliteStore, Store};
use std::sync::Arc;

/// A backend under test.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    Memory,
    Sqlite,
    Postgres,
}

/// A fresh, empty store and what keeps it alive (its folder, its schema).
pub struct TestStore {
    pub store: Arc<dyn Store>,
    pub backend: Backend,
    /// The SQLite folder (removed on drop).
    pub dir: Option<tempfile::TempDir>,
    /// The PostgreSQL URL of this test's schema (for a second store on the same data).
    pub url: Option<String>,
    schema: Option<(String, String)>,
}

impl TestStore {
    /// A second store object on the same data (PostgreSQL: another replica; SQLite: refused by its lock).
    pub async fn reopen(&self) -> Result<Arc<dyn Store>, spall::store::OpenError> {
        match (self.backend, &self.dir, &self.url) {
            (Backend::Sqlite, Some(dir), _) => Ok(Arc::new(SqliteStore::open(&dir.path().join("spall.db"), 2).await?)),
            (Backend::Postgres, _, Some(url)) => Ok(Arc::new(PostgresStore::open(url, 4).await?)),
            _ => Ok(Arc::clone(&self.store)),
        }
    }

    /// Drops the PostgreSQL schema (call at the end of a test; a panicking test leaves it behind).
    pub async fn cleanup(self) {
        let TestStore { store, schema, .. } = self;
        drop(store);
        if let Some((base, schema)) = schema {
            drop_schema(&base, &schema).await;
        }
    }
}

/// The PostgreSQL URL tests use, or `None` (then the test prints why and returns) unless required.
pub fn postgres_url(test: &str) -> Option<String> {
    match std::env::var("SPALL_TEST_DATABASE_URL") {
        Ok(url) if !url.trim().is_empty() => Some(url),
        _ => {
            let required = std::env::var("SPALL_REQUIRE_POSTGRES").is_ok_and(|v| v == "1");
            assert!(!required, "{test}: SPALL_REQUIRE_POSTGRES=1 but SPALL_TEST_DATABASE_URL is not set");
            super::skip::skipped(
                test,
                "no PostgreSQL (set SPALL_TEST_DATABASE_URL, e.g. postgres://postgres@127.0.0.1:5432/test)",
            );
            None
        }
    }
}

/// A new schema in the database at `base` and the URL whose connections use it.
pub async fn fresh_schema(base: &str) -> (String, String) {
    let schema = format!("spall_test_{}", uuid::Uuid::now_v7().simple());
    let pool = sqlx::PgPool::connect(base).await.expect("the test database accepts connections");
    sqlx::query(sqlx::AssertSqlSafe(format!("CREATE SCHEMA {schema}"))).execute(&pool).await.expect("create schema");
    pool.close().await;
    let separator = if base.contains('?') { '&' } else { '?' };
    (schema.clone(), format!("{base}{separator}options=-c%20search_path%3D{schema}"))
}

async fn drop_schema(base: &str, schema: &str) {
    if let Ok(pool) = sqlx::PgPool::connect(base).await {
        let _ = sqlx::query(sqlx::AssertSqlSafe(format!("DROP SCHEMA {schema} CASCADE"))).execute(&pool).await;
        pool.close().await;
    }
}

/// A fresh store of `backend`, or `None` when PostgreSQL is not configured (and not required).
pub async fn fresh(backend: Backend, test: &str) -> Option<TestStore> {
    match backend {
        Backend::Memory => {
            Some(TestStore { store: Arc::new(MemoryStore::new()), backend, dir: None, url: None, schema: None })
        }
        Backend::Sqlite => {
            let dir = tempfile::tempdir().expect("a temporary folder");
            let store = SqliteStore::open(&dir.path().join("spall.db"), 4).await.expect("SQLite opens");
            Some(TestStore { store: Arc::new(store), backend, dir: Some(dir), url: None, schema: None })
        }
        Backend::Postgres => {
            let base = postgres_url(test)?;
            let (schema, url) = fresh_schema(&base).await;
            let store = PostgresStore::open(&url, 4).await.expect("PostgreSQL opens");
            Some(TestStore { store: Arc::new(store), backend, dir: None, url: Some(url), schema: Some((base, schema)) })
        }
    }
}

/// Runs `test` on a fresh store of `backend` and cleans it up; returns at once (skipping) when the
/// backend is PostgreSQL and none is configured.
pub async fn run_on<F, Fut>(backend: Backend, name: &str, test: F)
where
    F: FnOnce(TestStore) -> Fut,
    Fut: std::future::Future<Output = TestStore>,
{
    let Some(store) = fresh(backend, name).await else { return };
    test(store).await.cleanup().await;
}

/// Runs each `$test(TestStore) -> TestStore` once per backend, as three tests in modules `memory`,
/// `sqlite` and `postgres`.
#[macro_export]
macro_rules! per_backend {
    ($($test:ident),* $(,)?) => {
        mod memory { $( #[tokio::test(flavor = "multi_thread", worker_threads = 2)] async fn $test() { $crate::common::stores::run_on($crate::common::stores::Backend::Memory, stringify!($test), super::$test).await } )* }
        mod sqlite { $( #[tokio::test(flavor = "multi_thread", worker_threads = 2)] async fn $test() { $crate::common::stores::run_on($crate::common::stores::Backend::Sqlite, stringify!($test), super::$test).await } )* }
        mod postgres { $( #[tokio::test(flavor = "multi_thread", worker_threads = 2)] async fn $test() { $crate::common::stores::run_on($crate::common::stores::Backend::Postgres, stringify!($test), super::$test).await } )* }
    };
}
