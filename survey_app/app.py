"""The Flask application factory.

`create_app()` with no argument reads the environment, which is how gunicorn
workers start it: `gunicorn -w 4 'survey_app.app:create_app()'`.
"""

from __future__ import annotations

from datetime import timedelta

from flask import Flask, g
from flask_wtf.csrf import CSRFProtect
from sqlalchemy.orm import Session

from spinestudy.errors import SpineStudyError
from spinestudy.study import load_study
from survey_app import credentials, store
from survey_app.config import SurveyConfig
from survey_app.db import make_engine, schema_lock, session_factory, upgrade
from survey_app.manifest import load_manifest

SESSION_LIFETIME = timedelta(days=30)  # a participant may come back after closing the browser


def create_app(config: SurveyConfig | None = None) -> Flask:
    config = config or SurveyConfig.from_env()
    study = load_study(config.study_file)
    manifest = load_manifest(config.stimuli_dir)
    if manifest.study != study.name:
        raise SpineStudyError(
            f"the stimuli in {config.stimuli_dir} are for study {manifest.study!r}, "
            f"but {config.study_file} describes {study.name!r}"
        )
    engine = make_engine(config.database_url)
    make_session = session_factory(engine)
    with schema_lock(engine):
        upgrade(engine)
        with make_session() as session:
            study_id = store.sync_stimuli(session, manifest, config.stimuli_dir.resolve()).id
            session.commit()
            key = credentials.secret_key(session)

    app = Flask(__name__)
    app.config.update(
        SECRET_KEY=key,
        MAX_CONTENT_LENGTH=config.max_request_bytes,
        SESSION_COOKIE_HTTPONLY=True,
        SESSION_COOKIE_SAMESITE="Lax",
        SESSION_COOKIE_SECURE=config.secure_cookies,
        PERMANENT_SESSION_LIFETIME=SESSION_LIFETIME,
        WTF_CSRF_TIME_LIMIT=None,  # a token lives as long as the session: trials may take long
        WTF_CSRF_SSL_STRICT=config.secure_cookies,
        PROPAGATE_EXCEPTIONS=False,
    )
    app.extensions["spinestudy"] = {
        "config": config,
        "study": study,
        "manifest": manifest,
        "study_id": study_id,
        "engine": engine,
        "sessions": make_session,
        "fast_sessions": session_factory(engine, "fast"),
        "read_sessions": session_factory(engine, "read"),
    }
    CSRFProtect(app)

    @app.teardown_appcontext
    def close_db(_exc: BaseException | None) -> None:
        for name in ("db", "write_db"):
            session: Session | None = g.pop(name, None)
            if session is not None:
                session.close()

    from survey_app import admin, api, errors, participant

    app.register_blueprint(participant.bp)
    app.register_blueprint(api.bp)
    app.register_blueprint(admin.bp)
    errors.register(app)
    return app
