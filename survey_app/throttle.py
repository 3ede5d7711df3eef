"""Counters that limit how often something may happen: admin logins (with backoff) and new participants per address.

Every check-and-count runs in one transaction holding the counters' rows
(`locked_throttles`), so requests racing in many workers are counted exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import delete, select, update
from sqlalchemy.dialects.postgresql import insert as postgres_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.orm import Session

from survey_app.inputs import Rejected
from survey_app.models import LoginAttempt, Throttle, utcnow


def locked_throttles(session: Session, scopes: Sequence[str], now: datetime) -> dict[str, Throttle]:
    """The throttle rows of `scopes`, created if missing, locked for this transaction (in one order: no deadlock)."""
    ordered = sorted(set(scopes))
    insert = postgres_insert if session.get_bind().dialect.name == "postgresql" else sqlite_insert
    session.execute(
        insert(Throttle)
        .values([{"scope": scope, "count": 0, "window_start": now} for scope in ordered])
        .on_conflict_do_nothing(index_elements=["scope"])
    )
    rows = session.scalars(
        select(Throttle)
        .where(Throttle.scope.in_(ordered))
        .order_by(Throttle.scope)
        .with_for_update()
        .execution_options(populate_existing=True)
    )
    return {row.scope: row for row in rows}


@dataclass(frozen=True)
class Backoff:
    """`free` failures are allowed; every further one locks the scope for `base_s` doubling up to `cap_s`."""

    free: int
    base_s: float
    cap_s: float
    forget_after: timedelta  # a scope without failures for this long starts again from zero

    def lock_for(self, failures: int) -> timedelta:
        doublings = min(max(failures - self.free, 0), 30)
        return timedelta(seconds=min(self.base_s * 2**doublings, self.cap_s))


def reserve_login(
    session: Session, scopes: dict[str, Backoff], remote_addr: str, now: datetime | None = None
) -> tuple[datetime | None, int | None]:
    """Count one login attempt against every scope, unless one is locked; the caller commits.

    The attempt counts as a failure until `login_succeeded` says otherwise, so
    concurrent guesses are counted before any is checked. Returns (the time a
    locked scope opens again, None) when refused, else (None, the attempt's id).
    """
    now = now or utcnow()
    rows = locked_throttles(session, list(scopes), now)
    locked = [row.locked_until for row in rows.values() if row.locked_until is not None and row.locked_until > now]
    if locked:
        return max(locked), None
    for scope, policy in scopes.items():
        row = rows[scope]
        if now - row.window_start > policy.forget_after:
            row.count = 0
        row.count += 1
        row.window_start = now
        if row.count >= policy.free:
            row.locked_until = now + policy.lock_for(row.count)
    attempt = LoginAttempt(remote_addr=remote_addr, at=now, success=False)
    session.add(attempt)
    session.flush()
    return None, attempt.id


def login_succeeded(session: Session, scopes: Sequence[str], reset: Sequence[str], attempt_id: int) -> None:
    """Undo a checked attempt's count: `reset` scopes (the address, the browser) start again, others lose one."""
    rows = locked_throttles(session, scopes, utcnow())
    for scope, row in rows.items():
        if scope in reset:
            row.count, row.locked_until = 0, None
        else:
            row.count = max(row.count - 1, 0)
    session.execute(update(LoginAttempt).where(LoginAttempt.id == attempt_id).values(success=True))


def count_entry(session: Session, scope: str, limit: int, window: timedelta, now: datetime | None = None) -> None:
    """Count one new participant against `scope` (an address) in a fixed window; refused over `limit`."""
    now = now or utcnow()
    session.execute(delete(Throttle).where(Throttle.scope.startswith("entry:"), Throttle.window_start < now - window))
    row = locked_throttles(session, [scope], now)[scope]
    if now - row.window_start >= window:
        row.count, row.window_start = 0, now
    if row.count >= limit:
        minutes = max(1, round((row.window_start + window - now).total_seconds() / 60))
        raise Rejected(
            "too-many", f"Too many people have started the study from your network; please try again in {minutes} min."
        )
    row.count += 1


def unlock_logins(session: Session) -> int:
    """Clear every admin-login lock and count (the `unlock-admin` command); returns the scopes cleared."""
    return session.execute(delete(Throttle).where(Throttle.scope.startswith("login"))).rowcount  # type: ignore[attr-defined]
