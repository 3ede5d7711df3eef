"""Engines, schema migrations and the per-request session.

Sessions come in three kinds:

- `durable` (answers, consent, CLI work): the commit is on disk before it
  returns, SQLite synchronous=FULL or PostgreSQL's default, so an
  acknowledged answer survives even a power cut;
- `fast` (playback events, page-load stamps): the commit survives the server
  process being killed but may be lost with the machine (SQLite
  synchronous=NORMAL in WAL mode, PostgreSQL synchronous_commit=off); the
  next durable commit makes everything before it durable too;
- `read` (GET pages and videos): never take SQLite's write lock.

A request has exactly one Session (survey_app.context): POSTs write with
their kind from the first statement on; a GET page that must stamp a page
load ends its read transaction and begins a `fast` one on the same Session
(`begin_write`).

A database that cannot take the work right now (SQLite locked by another
process, a full disk, PostgreSQL waiting on a lock or refusing connections) is
an *outage* (`is_outage`): requests wait at most `BUSY_TIMEOUT_S` for a lock
and are then answered 503 with a page that retries, never a 500.

SQLite runs in WAL mode, so readers never block the writer, with foreign keys
on; writing sessions begin `BEGIN IMMEDIATE`, so concurrent gunicorn workers
queue for the write lock instead of failing on a stale snapshot. PostgreSQL
is used through psycopg 3.
"""

from __future__ import annotations

import fcntl
import sqlite3
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from sqlalchemy import Engine, create_engine, event, text
from sqlalchemy.engine import make_url
from sqlalchemy.exc import ArgumentError, DBAPIError
from sqlalchemy.exc import TimeoutError as PoolTimeout
from sqlalchemy.orm import Session, sessionmaker

from spinestudy.errors import SpineStudyError

MIGRATIONS_DIR = Path(__file__).with_name("migrations")
BUSY_TIMEOUT_S = 5.0  # longest wait for a lock before a request gets 503 (gunicorn kills a worker at 30 s)
MIGRATION_LOCK_ID = 24607  # any constant; names the advisory lock all workers queue on
WRITE_OPTION = "spinestudy_write"  # execution option: the SessionKind of a request's transaction
SessionKind = Literal["durable", "fast", "read"]
# PostgreSQL SQLSTATE classes and codes that mean "not now" rather than "bad request":
# 08 connection, 53 insufficient resources (53100 disk full), 55P03 lock timeout, 57 operator intervention.
POSTGRES_OUTAGE_STATES = ("08", "53", "55P03", "57")
SQLITE_OUTAGE_MESSAGES = ("database is locked", "database or disk is full", "disk i/o error", "unable to open database")


class DatabaseBusy(Exception):
    """SQLite's write lock was not free within BUSY_TIMEOUT_S (another process holds it)."""


def is_outage(err: BaseException) -> bool:
    """Whether `err` means the database is temporarily unable to work (answered 503), not a bug."""
    if isinstance(err, DatabaseBusy | PoolTimeout):
        return True
    if not isinstance(err, DBAPIError):
        return False
    if err.connection_invalidated:
        return True
    original = err.orig
    if isinstance(original, sqlite3.OperationalError):
        return str(original).lower().startswith(SQLITE_OUTAGE_MESSAGES)
    state = getattr(original, "sqlstate", None) or ""
    return state.startswith(POSTGRES_OUTAGE_STATES)


def normalise_url(url: str) -> str:
    """Accept plain `postgresql://` URLs and point them at psycopg 3."""
    try:
        parsed = make_url(url)
    except ArgumentError:
        raise SpineStudyError(f"not a database URL: {url!r} (try sqlite:///path/survey.db)") from None
    if parsed.drivername in ("postgresql", "postgres"):
        parsed = parsed.set(drivername="postgresql+psycopg")
    if parsed.drivername not in ("sqlite", "postgresql+psycopg"):
        raise SpineStudyError(f"unsupported database {parsed.drivername!r}: use sqlite:/// or postgresql://")
    if parsed.drivername == "sqlite" and parsed.database in (None, "", ":memory:"):
        raise SpineStudyError("the survey needs a SQLite file (sqlite:///path/survey.db), not an in-memory database")
    return parsed.render_as_string(hide_password=False)


def make_engine(url: str) -> Engine:
    url = normalise_url(url)
    if url.startswith("sqlite"):
        path = Path(make_url(url).database or "")
        path.parent.mkdir(parents=True, exist_ok=True)
        # A request holds one connection at a time (one Session), so a bounded pool cannot deadlock.
        engine = create_engine(
            url,
            connect_args={"timeout": BUSY_TIMEOUT_S, "isolation_level": None},
            pool_size=10,
            max_overflow=20,
            pool_timeout=BUSY_TIMEOUT_S,
        )
        queue = WriterQueue(Path(f"{path}.writers"), BUSY_TIMEOUT_S)
        event.listen(engine, "connect", _sqlite_pragmas)
        event.listen(engine, "connect", queue.open)
        event.listen(engine, "begin", queue.begin)
        event.listen(engine, "checkin", queue.release)
        event.listen(engine, "close", queue.close)
        return engine
    engine = create_engine(url, pool_size=10, max_overflow=20, pool_recycle=3600, pool_timeout=BUSY_TIMEOUT_S)
    event.listen(engine, "begin", _postgres_begin)
    return engine


def _sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
    cursor = dbapi_connection.cursor()
    cursor.execute("PRAGMA journal_mode=WAL")
    cursor.execute("PRAGMA foreign_keys=ON")
    cursor.close()


class WriterQueue:
    """Makes SQLite writers of all workers wait in a blocking `flock` instead of SQLite's busy handler.

    The busy handler polls with sleeps growing to 100 ms, so under contention a
    writer waits far longer than the lock is held; a writer blocked in flock
    wakes the moment the previous one returns its connection to the pool.

    Waiting is bounded: every holder of the flock is one of our writers, which
    gives up at its own deadline, so after the flock a writer waits in SQLite's
    busy handler only for what is left of its `timeout_s`, and fails with
    DatabaseBusy once nothing is left (another process holding the lock).
    """

    def __init__(self, path: Path, timeout_s: float) -> None:
        self.path = path
        self.timeout_s = timeout_s

    def open(self, _dbapi_connection: Any, record: Any) -> None:
        record.info["writers"] = open(self.path, "a")  # noqa: SIM115 - held for the connection's life, closed by close()

    def begin(self, conn: Any) -> None:
        kind = conn.get_execution_options().get(WRITE_OPTION)
        if kind in (None, "read"):
            conn.exec_driver_sql("BEGIN")
            return
        deadline = time.monotonic() + self.timeout_s
        fcntl.flock(conn.connection.info["writers"], fcntl.LOCK_EX)
        conn.connection.info["writing"] = True
        left_ms = int((deadline - time.monotonic()) * 1000)
        if left_ms <= 0:
            raise DatabaseBusy("the database stayed locked by another writer")
        conn.exec_driver_sql(f"PRAGMA busy_timeout={left_ms}")
        conn.exec_driver_sql(f"PRAGMA synchronous={'FULL' if kind == 'durable' else 'NORMAL'}")
        conn.exec_driver_sql("BEGIN IMMEDIATE")

    def release(self, _dbapi_connection: Any, record: Any) -> None:
        """On return to the pool, after the commit or rollback."""
        if record.info.pop("writing", False):
            fcntl.flock(record.info["writers"], fcntl.LOCK_UN)

    def close(self, _dbapi_connection: Any, record: Any) -> None:
        handle = record.info.pop("writers", None)
        if handle is not None:
            handle.close()


def _postgres_begin(conn: Any) -> None:
    """Request transactions wait at most BUSY_TIMEOUT_S for a lock
    (start-up work, unmarked, waits as long as it takes)."""
    kind = conn.get_execution_options().get(WRITE_OPTION)
    if kind is None:
        return
    commit = "off" if kind == "fast" else "on"
    conn.exec_driver_sql(
        f"SELECT set_config('lock_timeout', '{int(BUSY_TIMEOUT_S * 1000)}ms', true), "
        f"set_config('synchronous_commit', '{commit}', true)"
    )


@contextmanager
def schema_lock(engine: Engine) -> Iterator[None]:
    """Serialise start-up work (migrations, loading stimuli) across worker processes."""
    if engine.dialect.name == "sqlite":
        lock_path = Path(f"{engine.url.database}.lock")
        with open(lock_path, "w") as handle:
            fcntl.flock(handle, fcntl.LOCK_EX)
            yield
        return
    with engine.connect() as conn:
        conn.execute(text("SELECT pg_advisory_lock(:id)"), {"id": MIGRATION_LOCK_ID})
        conn.commit()
        try:
            yield
        finally:
            conn.execute(text("SELECT pg_advisory_unlock(:id)"), {"id": MIGRATION_LOCK_ID})
            conn.commit()


def upgrade(engine: Engine) -> tuple[str | None, str | None]:
    """Bring the schema to the newest migration; the caller holds `schema_lock`. Returns the revisions
    before and after (None before: a new database)."""
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    with engine.begin() as conn:
        before = MigrationContext.configure(conn).get_current_revision()
        config.attributes["connection"] = conn
        command.upgrade(config, "head")
        return before, MigrationContext.configure(conn).get_current_revision()


def session_factory(engine: Engine, kind: SessionKind = "durable") -> sessionmaker[Session]:
    """Sessions whose transactions are of one kind (see the module docstring); durable unless there is a reason."""
    return sessionmaker(engine, expire_on_commit=False, execution_options={WRITE_OPTION: kind})


def begin_write(session: Session, kind: SessionKind = "fast") -> None:
    """Make the session's next transaction a writing one of `kind`, ending a read transaction first.

    For a GET that stamps something: reads so far stay loaded (expire_on_commit
    is off); the write then runs in its own short transaction, and the session
    goes back to reading after its commit.
    """
    if session.new or session.dirty or session.deleted:
        raise RuntimeError("begin_write with unflushed changes in a read transaction")
    session.commit()  # ends the read transaction, writing nothing
    session.connection(execution_options={WRITE_OPTION: kind})
