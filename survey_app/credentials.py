"""The session secret and the admin password: never a built-in default.

Both are read from the environment when set, else from the database's
`setting` table, so every gunicorn worker (and every restart) agrees on them.
A new password or a rotated key logs every admin out (their server-side
sessions are deleted).
"""

from __future__ import annotations

import os
import secrets

from sqlalchemy import delete
from sqlalchemy.orm import Session
from werkzeug.security import check_password_hash, generate_password_hash
from zxcvbn import zxcvbn

from spinestudy.errors import SpineStudyError
from survey_app import store
from survey_app.models import AdminSession

SECRET_KEY_ENV = "SPINESTUDY_SECRET_KEY"
ADMIN_HASH_ENV = "SPINESTUDY_ADMIN_PASSWORD_HASH"
MIN_PASSWORD_CHARS = 12
MIN_PASSWORD_SCORE = 3  # zxcvbn's 0-4: 3 is "safely unguessable" (about 10^8 guesses and more)


def secret_key(session: Session) -> str:
    """The key that signs session cookies; generated once and stored. The caller holds the schema lock."""
    from_env = os.environ.get(SECRET_KEY_ENV)
    if from_env:
        return from_env
    stored = store.get_setting(session, "secret_key")
    if stored is None:
        stored = secrets.token_hex(32)
        store.put_setting(session, "secret_key", stored)
        session.commit()
    return stored


def admin_password_hash(session: Session) -> str | None:
    return os.environ.get(ADMIN_HASH_ENV) or store.get_setting(session, "admin_password_hash")


def rotate_secret_key(session: Session) -> None:
    """A new stored session key: cookies signed with the old one stop working once the workers restart;
    admin sessions end at once."""
    store.put_setting(session, "secret_key", secrets.token_hex(32))
    session.execute(delete(AdminSession))
    session.commit()


def set_admin_password(session: Session, password: str) -> None:
    store.put_setting(session, "admin_password_hash", hash_password(password))
    session.execute(delete(AdminSession))
    session.commit()


def check_strength(password: str) -> None:
    """Refuse a guessable admin password, saying why (zxcvbn's estimate, Dropbox's strength model)."""
    if len(password) < MIN_PASSWORD_CHARS:
        raise SpineStudyError(f"the admin password must have at least {MIN_PASSWORD_CHARS} characters")
    verdict = zxcvbn(password[:100])  # zxcvbn is slow on very long input; 100 characters decide it
    if verdict["score"] < MIN_PASSWORD_SCORE:
        hint = verdict["feedback"]["warning"] or "add more words or characters that are hard to guess"
        raise SpineStudyError(f"the admin password is too easy to guess: {hint.rstrip('.').lower()}")


def hash_password(password: str) -> str:
    check_strength(password)
    return generate_password_hash(password)


def password_matches(stored_hash: str | None, password: str) -> bool:
    return stored_hash is not None and check_password_hash(stored_hash, password)
