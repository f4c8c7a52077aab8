//! `spall keys create|list|revoke`: API keys in the configured store (the same as `/v1/keys` for
//! admins). Runs beside a running server: SQLite's own locking covers the few rows it writes.

use crate::auth::{NewKey, issue_key, revoke_key};
use crate::config::{Config, StoreBackend};
use crate::store::{KeyRecord, PostgresStore, QuotaOverrides, Role, SqliteStore, Store};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

/// Arguments of `spall keys`.
#[derive(Debug, clap::Args)]
pub struct KeysArgs {
    /// A TOML file layered over the embedded config/default.toml (it names the store).
    #[arg(long, value_name = "FILE", global = true)]
    pub config: Option<PathBuf>,
    #[command(subcommand)]
    command: KeysCommand,
}

#[derive(Debug, clap::Subcommand)]
enum KeysCommand {
    /// Make a key; it is printed once (only its hash is stored).
    Create {
        /// The tenant whose work the key acts on.
        #[arg(long)]
        tenant: String,
        /// read (GET only), submit (read + create/cancel its tenant's work) or admin (every tenant, keys).
        #[arg(long, value_parser = parse_role)]
        role: Role,
        /// A label for people, e.g. what uses the key.
        #[arg(long, default_value = "")]
        name: String,
        /// Override auth.quotas.max_queued_jobs for this key.
        #[arg(long)]
        max_queued_jobs: Option<u64>,
        /// Override auth.quotas.max_running_jobs for this key.
        #[arg(long)]
        max_running_jobs: Option<u64>,
        /// Override auth.quotas.requests_per_s for this key.
        #[arg(long)]
        requests_per_s: Option<f64>,
        /// Override auth.quotas.burst for this key.
        #[arg(long)]
        burst: Option<u64>,
    },
    /// List every key (never the secrets): id, tenant, role, created, revoked, name.
    List,
    /// Revoke a key by its id: every replica refuses it from the next request on.
    Revoke {
        /// The key's id (the 12 hex digits after `spall_`).
        id: String,
    },
}

fn parse_role(text: &str) -> Result<Role, String> {
    Role::parse(text).ok_or_else(|| format!("{text:?} is not a role: read, submit or admin"))
}

async fn open(config: &Config) -> Result<Arc<dyn Store>, String> {
    let s = &config.store;
    match s.backend {
        StoreBackend::Sqlite => Ok(Arc::new(SqliteStore::open_for_tools(&s.path).await.map_err(|e| e.to_string())?)),
        StoreBackend::Postgres => Ok(Arc::new(PostgresStore::open(&s.url, 1).await.map_err(|e| e.to_string())?)),
        StoreBackend::Memory => Err("store.backend = \"memory\" keeps keys inside the server process: use \
             POST /v1/keys with an admin key, or a durable store"
            .into()),
    }
}

fn row(k: &KeyRecord) -> String {
    let revoked = k.revoked_at.map_or_else(|| "-".to_string(), |t| t.to_rfc3339());
    format!("{}\t{}\t{}\t{}\t{}\t{}", k.id, k.tenant, k.role.as_str(), k.created_at.to_rfc3339(), revoked, k.name)
}

async fn act(config: Config, command: KeysCommand) -> Result<String, String> {
    let store = open(&config).await?;
    match command {
        KeysCommand::Create { tenant, role, name, max_queued_jobs, max_running_jobs, requests_per_s, burst } => {
            let quotas = QuotaOverrides { max_queued_jobs, max_running_jobs, requests_per_s, burst };
            let (key, record) =
                issue_key(store.as_ref(), NewKey { tenant, role, name, quotas }).await.map_err(|e| e.to_string())?;
            tracing::info!(target: "audit", action = "key_create", new_key = %record.id, tenant = %record.tenant,
                role = record.role.as_str(), "API key created (spall keys)");
            eprintln!(
                "key {} for tenant {:?}, role {}; shown once, only its hash is stored:",
                record.id,
                record.tenant,
                record.role.as_str()
            );
            Ok(key.reveal())
        }
        KeysCommand::List => {
            let mut out = String::from("id\ttenant\trole\tcreated_at\trevoked_at\tname\n");
            for k in store.keys().await.map_err(|e| e.to_string())? {
                out.push_str(&row(&k));
                out.push('\n');
            }
            Ok(out)
        }
        KeysCommand::Revoke { id } => match revoke_key(store.as_ref(), &id).await.map_err(|e| e.to_string())? {
            Some(k) => {
                tracing::info!(target: "audit", action = "key_revoke", revoked_key = %k.id, tenant = %k.tenant,
                    "API key revoked (spall keys)");
                Ok(row(&k))
            }
            None => Err(format!("no key {id:?} (spall keys list shows them)")),
        },
    }
}

/// Runs `spall keys`.
pub fn run(args: KeysArgs) -> ExitCode {
    let config = match Config::load(args.config.as_deref()) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("spall keys: {e}");
            return ExitCode::from(2);
        }
    };
    // The audit lines of key changes go where the server's logs go (stderr, in log.format).
    super::serve::init_logging(&config);
    let runtime = match tokio::runtime::Builder::new_current_thread().enable_all().build() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("spall keys: {e}");
            return ExitCode::FAILURE;
        }
    };
    match runtime.block_on(act(config, args.command)) {
        Ok(text) => super::print_out(&text),
        Err(e) => {
            eprintln!("spall keys: {e}");
            ExitCode::FAILURE
        }
    }
}
