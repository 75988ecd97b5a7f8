//! `ignition keys create|list|revoke`: API keys, written straight into the
//! server's database (the first admin key has no one to ask over the API;
//! later ones can also be made by admins with `POST /v1/keys`). A key's
//! secret is printed once, at creation.

use anyhow::{Context, Result};
use ignition_server::config::{load_layered, ENV_PREFIX};
use ignition_server::ServerConfig;
use ignition_shared::protocol::KeyRole;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Where {
    /// The server's settings file (its `database` key is used).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The server's SQLite database (overrides the settings).
    #[arg(long)]
    pub database: Option<PathBuf>,
}

#[derive(clap::Subcommand)]
pub enum Command {
    /// Create a key and print it (the only time it is shown).
    Create {
        #[arg(long)]
        name: String,
        /// read, submit, admin, or worker (a work-protocol credential).
        #[arg(long)]
        role: KeyRole,
        #[command(flatten)]
        at: Where,
    },
    /// List the keys (never their secrets).
    List {
        #[command(flatten)]
        at: Where,
    },
    /// Revoke a key by its id (`key_...`); it stops working at once.
    Revoke {
        id: String,
        #[command(flatten)]
        at: Where,
    },
}

async fn store(at: &Where) -> Result<ignition_server::store::Store> {
    let mut overrides = Vec::new();
    if let Some(db) = &at.database {
        overrides.push(("database".to_string(), db.display().to_string()));
    }
    // No validation: the worker token and the listener do not matter here.
    let config: ServerConfig = load_layered(
        at.config.as_deref(),
        ENV_PREFIX,
        std::env::vars(),
        &overrides,
    )?;
    ignition_server::store::Store::open(&config)
        .await
        .with_context(|| format!("opening {}", config.database.display()))
}

pub fn run(command: Command) -> Result<()> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        match command {
            Command::Create { name, role, at } => {
                let store = store(&at).await?;
                let mut writer = store.writer().await;
                let k = ignition_server::auth::create_key(&mut writer.conn, &name, role).await?;
                println!("{}", k.key);
                eprintln!(
                    "key {} ({}, role {}): shown once; give it as `Authorization: Bearer KEY`, IGNITION_API_KEY or --key-file",
                    k.info.id, k.info.name, k.info.role
                );
            }
            Command::List { at } => {
                let store = store(&at).await?;
                let mut writer = store.writer().await;
                println!("{:<16}  {:<7}  {:<24}  {:<24}  name", "id", "role", "created", "revoked");
                for k in ignition_server::auth::list_keys(&mut writer.conn).await? {
                    println!(
                        "{:<16}  {:<7}  {:<24}  {:<24}  {}",
                        k.id,
                        k.role.as_str(),
                        k.created_at,
                        k.revoked_at.as_deref().unwrap_or("-"),
                        k.name
                    );
                }
            }
            Command::Revoke { id, at } => {
                let store = store(&at).await?;
                let mut writer = store.writer().await;
                let k = ignition_server::auth::revoke_key(&mut writer.conn, &id).await?;
                println!(
                    "key {} revoked at {}",
                    k.id,
                    k.revoked_at.as_deref().unwrap_or("-")
                );
            }
        }
        Ok(())
    })
}
