"""The session secret and the admin password: never a built-in default.

Both are read from the environment when set, else from the database's
`setting` table, so every gunicorn worker (and every restart) agrees on them.
"""

from __future__ import annotations

import os
import secrets

from sqlalchemy.orm import Session
from werkzeug.security import check_password_hash, generate_password_hash

from spinestudy.errors import SpineStudyError
from survey_app import store

SECRET_KEY_ENV = "SPINESTUDY_SECRET_KEY"
ADMIN_HASH_ENV = "SPINESTUDY_ADMIN_PASSWORD_HASH"
MIN_PASSWORD_CHARS = 10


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


def set_admin_password(session: Session, password: str) -> None:
    if len(password) < MIN_PASSWORD_CHARS:
        raise SpineStudyError(f"the admin password must have at least {MIN_PASSWORD_CHARS} characters")
    store.put_setting(session, "admin_password_hash", hash_password(password))
    session.commit()


def hash_password(password: str) -> str:
    return generate_password_hash(password)


def password_matches(stored_hash: str | None, password: str) -> bool:
    return stored_hash is not None and check_password_hash(stored_hash, password)
