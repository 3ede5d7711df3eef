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

SQLite runs in WAL mode, so readers never block the writer, with foreign keys
on; writing sessions begin `BEGIN IMMEDIATE`, so concurrent gunicorn workers
queue for the write lock instead of failing on a stale snapshot. PostgreSQL
is used through psycopg 3.
"""

from __future__ import annotations

import fcntl
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal

from alembic import command
from alembic.config import Config
from sqlalchemy import Engine, create_engine, event, text
from sqlalchemy.engine import make_url
from sqlalchemy.exc import ArgumentError
from sqlalchemy.orm import Session, sessionmaker

from spinestudy.errors import SpineStudyError

MIGRATIONS_DIR = Path(__file__).with_name("migrations")
SQLITE_BUSY_TIMEOUT_S = 30.0
MIGRATION_LOCK_ID = 24607  # any constant; names the advisory lock all workers queue on
WRITE_OPTION = "spinestudy_write"  # execution option: "durable" or "fast" for sessions that write
SessionKind = Literal["durable", "fast", "read"]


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
        # Unbounded overflow: a GET page holds a read and a stamping connection at once,
        # so a bounded pool deadlocks once every pooled connection waits for a second one.
        engine = create_engine(
            url,
            connect_args={"timeout": SQLITE_BUSY_TIMEOUT_S, "isolation_level": None},
            pool_size=10,
            max_overflow=-1,
        )
        queue = WriterQueue(Path(f"{path}.writers"))
        event.listen(engine, "connect", _sqlite_pragmas)
        event.listen(engine, "connect", queue.open)
        event.listen(engine, "begin", queue.begin)
        event.listen(engine, "checkin", queue.release)
        event.listen(engine, "close", queue.close)
        return engine
    engine = create_engine(url, pool_size=10, max_overflow=20, pool_recycle=3600)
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
    """

    def __init__(self, path: Path) -> None:
        self.path = path

    def open(self, _dbapi_connection: Any, record: Any) -> None:
        record.info["writers"] = open(self.path, "a")  # closed with the connection, by close()

    def begin(self, conn: Any) -> None:
        kind = conn.get_execution_options().get(WRITE_OPTION)
        if kind is None:
            conn.exec_driver_sql("BEGIN")
            return
        fcntl.flock(conn.connection.info["writers"], fcntl.LOCK_EX)
        conn.connection.info["writing"] = True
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
    if conn.get_execution_options().get(WRITE_OPTION) == "fast":
        conn.exec_driver_sql("SET LOCAL synchronous_commit = off")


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


def upgrade(engine: Engine) -> None:
    """Bring the schema to the newest migration; the caller holds `schema_lock`."""
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    with engine.begin() as conn:
        config.attributes["connection"] = conn
        command.upgrade(config, "head")


def session_factory(engine: Engine, kind: SessionKind = "durable") -> sessionmaker[Session]:
    """Sessions of one kind (see the module docstring); durable unless there is a reason."""
    bind = engine if kind == "read" else engine.execution_options(**{WRITE_OPTION: kind})
    return sessionmaker(bind, expire_on_commit=False)
