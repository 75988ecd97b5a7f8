//! The SQLite store: one writer connection behind an async mutex (every
//! state change is a short `BEGIN IMMEDIATE` transaction on it) and a pool of
//! read-only connections for the query endpoints. WAL mode lets readers run
//! beside the writer. `synchronous = NORMAL` in WAL mode: a commit has
//! written its frames to the WAL (in the OS's cache) before it returns, so
//! every transaction a client was told about survives a killed or crashed
//! server process; only an OS crash or power loss can lose the last
//! transactions before a checkpoint's fsync, and never corrupts the
//! database. `FULL` would fsync the WAL on every commit.

use crate::config::ServerConfig;
use crate::runtime::JobRuntime;
use crate::snapshot::Snapshots;
use sqlx::sqlite::{
    SqliteArguments, SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions,
    SqliteRow, SqliteSynchronous,
};
use sqlx::{
    Arguments, AssertSqlSafe, ConnectOptions, Connection, Encode, Sqlite, SqliteConnection, Type,
};
use std::collections::HashMap;
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::Mutex as SyncMutex;
use std::time::{Duration, Instant};
use tokio::sync::{Mutex, MutexGuard, Notify};

static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations");

/// The writer connection and the in-memory state derived from what it wrote.
pub struct Writer {
    pub conn: SqliteConnection,
    /// Hull and sampler of each active job, rebuilt from the points table
    /// when missing. Dropped whenever a write fails, so it never runs ahead
    /// of the database.
    pub runtimes: HashMap<String, JobRuntime>,
    /// Set while a transaction begun by hand (its `BEGIN IMMEDIATE` sent
    /// along with its first query, see `queue::Batch`) may be open; cleared
    /// once its `COMMIT` or `ROLLBACK` has run. An operation cancelled in
    /// between (its client went away) leaves it set, and the next user of
    /// the writer rolls back.
    pub unfinished: bool,
}

impl Writer {
    /// Rolls back a transaction an operation left open and drops the
    /// runtimes, which may have run ahead of the database.
    pub async fn settle(&mut self) {
        self.runtimes.clear();
        if !self.unfinished {
            return;
        }
        match sqlx::raw_sql("ROLLBACK").execute(&mut self.conn).await {
            Ok(_) => self.unfinished = false,
            // Its COMMIT had run after all: nothing to undo.
            Err(e) if e.to_string().contains("no transaction is active") => self.unfinished = false,
            // Stays set, so the next user tries again.
            Err(e) => tracing::warn!(error = %e, "rollback of an unfinished transaction failed"),
        }
    }
}

pub struct Store {
    pub reader: SqlitePool,
    writer: Mutex<Writer>,
    /// What readers see of each job's hull, published by the writer.
    pub snapshots: Snapshots,
    /// Woken when tasks become claimable (long-polling claims wait on it).
    pub work_available: Notify,
    /// Threads of each worker and when it was last heard from.
    workers: SyncMutex<HashMap<String, (u32, Instant)>>,
    worker_timeout: Duration,
    /// When a claim last looked for expired leases (unix ms).
    last_lease_check: AtomicI64,
}

/// WAL pages after which a commit of the writer checkpoints the WAL into
/// the database file (SQLite's default is 1000). A checkpoint syncs the WAL
/// and the database file, two fsyncs of several ms each, and the writer
/// holds the lock that every claim and result waits on while it runs: at
/// the default, a checkpoint came every 50 or so tasks and the fsyncs took
/// more time than all the statements. Each checkpoint copies every page
/// only once however often it changed, so a longer interval costs little
/// more per checkpoint; the WAL file grows to about 40 MB (4 KiB pages).
const WRITER_CHECKPOINT_PAGES: u32 = 10_000;

/// Claims look for expired leases at most this often; the sweeper covers
/// the time between.
const CLAIM_LEASE_CHECK_MS: i64 = 100;

/// How long a server waits for another that is creating the same
/// database file (the busy timeout's length).
const OPEN_BUSY_WAIT: Duration = Duration::from_secs(10);

/// The writer connection. Switching a database file that another
/// connection is creating to WAL answers SQLITE_BUSY at once, without the
/// busy handler (two servers starting on one new file: "database is
/// locked"), so the connection is retried until the other is done.
async fn connect_writer(options: &SqliteConnectOptions) -> anyhow::Result<SqliteConnection> {
    let options = options
        .clone()
        .pragma("wal_autocheckpoint", WRITER_CHECKPOINT_PAGES.to_string());
    let deadline = Instant::now() + OPEN_BUSY_WAIT;
    loop {
        match options.connect().await {
            Err(sqlx::Error::Database(e))
                if e.code().as_deref() == Some(SQLITE_BUSY) && Instant::now() < deadline =>
            {
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            other => return Ok(other?),
        }
    }
}

/// SQLite's primary result code for a database locked by another connection.
const SQLITE_BUSY: &str = "5";

/// Applies the migrations under SQLite's write lock. sqlx's migrator takes
/// no lock on SQLite (its `lock` does nothing there), so two servers
/// starting on one new database both applied the same migration and the
/// second failed ("duplicate column name"). Inside one `BEGIN IMMEDIATE`
/// transaction (each migration a savepoint of it) the second waits for the
/// first's commit, up to the busy timeout, and then finds them applied.
async fn migrate(conn: &mut SqliteConnection) -> anyhow::Result<()> {
    let mut tx = conn.begin_with("BEGIN IMMEDIATE").await?;
    MIGRATOR.run(&mut *tx).await?;
    tx.commit().await?;
    Ok(())
}

impl Store {
    pub async fn open(config: &ServerConfig) -> anyhow::Result<Store> {
        if let Some(dir) = config
            .database
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
        {
            std::fs::create_dir_all(dir)?;
        }
        let options = SqliteConnectOptions::new()
            .filename(&config.database)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Normal)
            .foreign_keys(true)
            .busy_timeout(Duration::from_secs(10));
        let mut conn = connect_writer(&options).await?;
        migrate(&mut conn).await?;
        stable_query_plans(&mut conn).await?;
        let reader = SqlitePoolOptions::new()
            .max_connections(config.reader_connections)
            .acquire_timeout(Duration::from_secs(10))
            .after_connect(|conn, _| Box::pin(stable_query_plans(conn)))
            .connect_with(options.read_only(true))
            .await?;
        Ok(Store {
            reader,
            writer: Mutex::new(Writer {
                conn,
                runtimes: HashMap::new(),
                unfinished: false,
            }),
            snapshots: Snapshots::default(),
            work_available: Notify::new(),
            workers: SyncMutex::new(HashMap::new()),
            worker_timeout: Duration::from_secs(config.worker_timeout_seconds),
            last_lease_check: AtomicI64::new(0),
        })
    }

    /// The writer, with no transaction open on it.
    pub async fn writer(&self) -> MutexGuard<'_, Writer> {
        let mut writer = self.writer.lock().await;
        if writer.unfinished {
            writer.settle().await;
        }
        writer
    }

    pub fn worker_seen(&self, worker_id: &str, threads: Option<u32>) {
        let mut workers = self.workers.lock().unwrap_or_else(|p| p.into_inner());
        let now = Instant::now();
        match workers.get_mut(worker_id) {
            Some(entry) => {
                if let Some(t) = threads {
                    entry.0 = t;
                }
                entry.1 = now;
            }
            None => {
                workers.insert(worker_id.to_string(), (threads.unwrap_or(1), now));
            }
        }
    }

    /// (workers, threads) heard from within the worker timeout.
    pub fn connected(&self) -> (usize, u64) {
        let mut workers = self.workers.lock().unwrap_or_else(|p| p.into_inner());
        let timeout = self.worker_timeout;
        workers.retain(|_, (_, seen)| seen.elapsed() <= timeout);
        (
            workers.len(),
            workers.values().map(|(t, _)| *t as u64).sum(),
        )
    }

    /// Whether a claim at `now` should look for expired leases.
    pub fn due_for_lease_check(&self, now: i64) -> bool {
        let last = self.last_lease_check.load(Ordering::Relaxed);
        now - last >= CLAIM_LEASE_CHECK_MS
            && self
                .last_lease_check
                .compare_exchange(last, now, Ordering::Relaxed, Ordering::Relaxed)
                .is_ok()
    }

    pub async fn ping(&self) -> Result<(), sqlx::Error> {
        self.reader.acquire().await?.ping().await
    }
}

/// Statements sent to the writer's SQLite thread as one query, their `?`
/// values bound in order, followed by `COMMIT`. Every query is a round trip
/// to that thread, and on a loaded machine waiting for it to be scheduled
/// costs more than the statements themselves: the claim and result paths
/// send all their writes, and the commit, as one batch.
#[derive(Default)]
pub struct Batch {
    sql: String,
    args: SqliteArguments,
    error: Option<String>,
}

impl Batch {
    /// Appends one statement (without its `;`).
    pub fn sql(&mut self, statement: &str) -> &mut Self {
        self.sql.push_str(statement);
        self.sql.push_str(";\n");
        self
    }

    /// Binds the next `?` of the batch.
    pub fn bind<'q, T: Encode<'q, Sqlite> + Type<Sqlite>>(&mut self, value: T) -> &mut Self {
        if let Err(e) = self.args.add(value) {
            self.error.get_or_insert(e.to_string());
        }
        self
    }

    /// Runs the statements in one round trip, inside a transaction the
    /// caller holds; returns the rows their RETURNING clauses produced.
    pub async fn run(self, conn: &mut SqliteConnection) -> Result<Vec<SqliteRow>, sqlx::Error> {
        if let Some(e) = self.error {
            return Err(sqlx::Error::Encode(e.into()));
        }
        if self.sql.is_empty() {
            return Ok(Vec::new());
        }
        sqlx::query_with(AssertSqlSafe(self.sql), self.args)
            .fetch_all(conn)
            .await
    }

    /// Runs the statements and `COMMIT` in one round trip, inside the
    /// transaction the writer's first query began; returns the rows their
    /// RETURNING clauses produced. On failure the transaction stays open
    /// for [`Writer::settle`] to roll back.
    pub async fn commit(mut self, writer: &mut Writer) -> Result<Vec<SqliteRow>, sqlx::Error> {
        if let Some(e) = self.error {
            return Err(sqlx::Error::Encode(e.into()));
        }
        self.sql.push_str("COMMIT");
        let rows = sqlx::query_with(AssertSqlSafe(self.sql), self.args)
            .fetch_all(&mut writer.conn)
            .await?;
        writer.unfinished = false;
        Ok(rows)
    }
}

/// Turns on SQLite's query planner stability guarantee for `conn`: plans
/// are made without looking at bound values. Without it SQLite marks a
/// statement whose plan could depend on a parameter (`LIMIT ?`, an equality
/// the chosen index does not cover, such as `t.id = ?` in a join) to be
/// parsed and planned again after every rebinding, and sqlx rebinds cached
/// statements on every use: the claim and result statements were being
/// recompiled on every request, a quarter of the writer's time.
async fn stable_query_plans(conn: &mut SqliteConnection) -> Result<(), sqlx::Error> {
    let mut handle = conn.lock_handle().await?;
    let db = handle.as_raw_handle().as_ptr();
    let mut enabled: std::ffi::c_int = 0;
    // SAFETY: the locked handle guarantees no other thread uses `db` during
    // the call; ENABLE_QPSG takes an int (1 = on) and an int* it writes the
    // new setting into, which points at a live local.
    let rc = unsafe {
        libsqlite3_sys::sqlite3_db_config(
            db,
            libsqlite3_sys::SQLITE_DBCONFIG_ENABLE_QPSG,
            1 as std::ffi::c_int,
            &mut enabled as *mut std::ffi::c_int,
        )
    };
    if rc != libsqlite3_sys::SQLITE_OK || enabled != 1 {
        return Err(sqlx::Error::Configuration(
            format!("cannot enable the SQLite query planner stability guarantee (code {rc})")
                .into(),
        ));
    }
    Ok(())
}

/// Unix time in milliseconds.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

/// RFC 3339 UTC text of a unix-millisecond time (times before 1970 are
/// clamped to it: every stored time is a `now_ms`).
pub fn rfc3339(ms: i64) -> String {
    let at = std::time::UNIX_EPOCH + Duration::from_millis(ms.max(0) as u64);
    humantime::format_rfc3339_millis(at).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    async fn scenarios(writer: &mut Writer) -> i64 {
        sqlx::query_scalar("SELECT COUNT(*) FROM scenarios")
            .fetch_one(&mut writer.conn)
            .await
            .unwrap()
    }

    /// A request cancelled between its `BEGIN` and its `COMMIT` leaves the
    /// writer in a transaction: the next user gets it rolled back, and one
    /// whose `COMMIT` had run keeps its writes.
    #[tokio::test]
    async fn the_next_writer_settles_a_transaction_left_open() {
        let dir =
            std::env::temp_dir().join(format!("ignition-store-settle-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let config = ServerConfig {
            database: dir.join("store.sqlite"),
            worker_token: "t".into(),
            ..ServerConfig::default()
        };
        let store = Store::open(&config).await.unwrap();
        let insert = |hash: &str| {
            format!(
                "INSERT INTO scenarios (hash, name, document, created_at) VALUES ('{hash}', 'n', '{{}}', 0)"
            )
        };
        {
            let mut w = store.writer().await;
            w.unfinished = true;
            sqlx::raw_sql(AssertSqlSafe(format!("BEGIN IMMEDIATE; {}", insert("a"))))
                .execute(&mut w.conn)
                .await
                .unwrap();
        }
        {
            let mut w = store.writer().await;
            assert!(!w.unfinished);
            assert_eq!(
                scenarios(&mut w).await,
                0,
                "the open transaction rolled back"
            );
            w.unfinished = true;
            let mut batch = Batch::default();
            batch.sql(&format!("BEGIN IMMEDIATE; {}", insert("b")));
            batch.commit(&mut w).await.unwrap();
            assert!(!w.unfinished, "a committed batch clears the flag");
            w.unfinished = true;
        }
        let mut w = store.writer().await;
        assert!(!w.unfinished);
        assert_eq!(scenarios(&mut w).await, 1, "the committed write stays");
        drop(w);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Two servers started at once on one new database (a rolling restart,
    /// two replicas on one volume) both come up: one applies the
    /// migrations, the other waits for its write lock and finds them
    /// applied.
    #[tokio::test]
    async fn two_servers_opening_one_new_database_both_start() {
        let dir = std::env::temp_dir().join(format!("ignition-store-race-{}", std::process::id()));
        for round in 0..20 {
            let _ = std::fs::remove_dir_all(&dir);
            let config = ServerConfig {
                database: dir.join("store.sqlite"),
                worker_token: "t".into(),
                ..ServerConfig::default()
            };
            let (a, b) = tokio::join!(Store::open(&config), Store::open(&config));
            let (a, b) = match (a, b) {
                (Ok(a), Ok(b)) => (a, b),
                (a, b) => panic!(
                    "round {round}: {:?} / {:?}",
                    a.err().map(|e| e.to_string()),
                    b.err().map(|e| e.to_string())
                ),
            };
            let applied: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM _sqlx_migrations")
                .fetch_one(&a.reader)
                .await
                .unwrap();
            assert_eq!(applied, MIGRATOR.iter().count() as i64);
            drop((a, b));
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn rfc3339_matches_known_instants() {
        assert_eq!(rfc3339(0), "1970-01-01T00:00:00.000Z");
        // 2000-02-29T12:34:56.789Z: a leap day of a century leap year.
        assert_eq!(rfc3339(951_827_696_789), "2000-02-29T12:34:56.789Z");
        // 2024-12-31T23:59:59.999Z
        assert_eq!(rfc3339(1_735_689_599_999), "2024-12-31T23:59:59.999Z");
    }
}
