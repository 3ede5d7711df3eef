"""The Flask application factory.

`create_app()` with no argument reads the environment, which is how gunicorn
workers start it: `gunicorn -w 4 'survey_app.app:create_app()'`.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from datetime import timedelta

from flask import Flask, g, request
from flask import Response as FlaskResponse
from flask.sessions import SecureCookieSessionInterface, SessionMixin
from flask_wtf.csrf import CSRFProtect
from sqlalchemy.orm import Session
from werkzeug.middleware.proxy_fix import ProxyFix
from werkzeug.wrappers import Response

from contracts.manifest import load_manifest
from spinestudy.errors import SpineStudyError
from spinestudy.study import Study, load_study
from survey_app import attention, credentials, store, texts
from survey_app.config import MEDIA_SENDERS, SurveyConfig
from survey_app.context import EXTENSION, AppServices, DatabaseClock
from survey_app.db import make_engine, schema_lock, session_factory, upgrade
from survey_app.models import skew_app_clock
from survey_app.stimulus_sync import sync_stimuli

log = logging.getLogger(__name__)

# A participant may come back after closing the browser; after a lost cookie the platform link recovers them.
SESSION_LIFETIME = timedelta(days=7)


def content_security_policy(form_action: tuple[str, ...] = (), frame_ancestors: tuple[str, ...] = ()) -> str:
    """The pages' CSP: this origin only, plus where a page may post (MTurk's submit) or be framed (MTurk's site)."""
    return "; ".join(
        (
            "default-src 'self'",
            "script-src 'self'",
            "style-src 'self'",
            "img-src 'self' data:",
            "media-src 'self'",
            "object-src 'none'",
            "base-uri 'none'",
            " ".join(("form-action 'self'", *form_action)),
            " ".join(("frame-ancestors", *(frame_ancestors or ("'none'",)))),
        )
    )


CONTENT_SECURITY_POLICY = content_security_policy()
SECURITY_HEADERS = {
    "Content-Security-Policy": CONTENT_SECURITY_POLICY,
    "X-Frame-Options": "DENY",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "same-origin",  # CSRF checks the referrer under HTTPS, so same-origin requests keep it
    "Cross-Origin-Opener-Policy": "same-origin",
    "Permissions-Policy": "camera=(), microphone=(), geolocation=(), payment=()",
}


class ClipCacheableSessions(SecureCookieSessionInterface):
    """Cookie sessions that leave clip responses alone: no refreshed cookie, no `Vary: Cookie`.

    The session cookie is re-signed on every request, so `Vary: Cookie` would
    make the browser's cache miss every clip it preloaded for the next trial.
    A clip's URL is a per-assignment secret and its response is `private`.
    """

    def save_session(self, app: Flask, session: SessionMixin, response: FlaskResponse) -> None:
        if request.endpoint == "participant.media":
            return
        super().save_session(app, session, response)


def with_survey_settings(study: Study, overrides: Mapping[str, object]) -> Study:
    """The study with some [survey] settings replaced: a deployment's own values, set in code, never from a request."""
    unknown = sorted(set(overrides) - set(type(study.survey).model_fields))
    if unknown:
        raise SpineStudyError(f"no such [survey] setting to override: {', '.join(unknown)}")
    return study.model_copy(update={"survey": study.survey.model_copy(update=dict(overrides))})


def create_app(config: SurveyConfig | None = None) -> Flask:
    config = config or SurveyConfig.from_env()
    skew_app_clock(config.clock_skew_s)
    study = load_study(config.study_file)
    if config.media_sender not in MEDIA_SENDERS:
        raise SpineStudyError(f"media_sender must be one of {', '.join(MEDIA_SENDERS)}, not {config.media_sender!r}")
    if config.survey_overrides:
        study = with_survey_settings(study, config.survey_overrides)
    manifest = load_manifest(config.stimuli_dir)
    if manifest.study != study.name:
        raise SpineStudyError(
            f"the stimuli in {config.stimuli_dir} are for study {manifest.study!r}, "
            f"but {config.study_file} describes {study.name!r}"
        )
    gait = study.rated_gait()
    unfilmed = [s for s in (study.baseline, *study.strategies) if gait and manifest.solo_clip(gait, s) is None]
    if unfilmed:
        raise SpineStudyError(
            f"the study asks a questionnaire per strategy, but {config.stimuli_dir} has no single-robot {gait} clip "
            f"of {', '.join(unfilmed)}; run `spinestudy stimuli` again to film them"
        )
    checks = attention.resolve_kind(study.survey.attention, len(manifest.attention))
    if checks is not None:  # the configured places must fit every variant's sequence
        for variant in range(manifest.variants):
            attention.positions(len(manifest.clips_for_variant(variant)), study.survey.attention)
    engine = make_engine(config.database_url)
    make_session = session_factory(engine)
    try:
        with schema_lock(engine):
            upgrade(engine)
            with make_session() as session:
                where = engine.url.render_as_string(hide_password=True)
                instructed = study.survey.attention.count if checks == "instructed" else 0
                study_id = sync_stimuli(session, manifest, config.stimuli_dir.resolve(), where, instructed).id
                numbers = texts.design_numbers(study, manifest)
                consent = texts.consent_text(study, numbers)
                shown = store.ConsentShown(study.survey.consent_version, texts.text_sha256(consent))
                store.record_consent_text(session, study_id, shown.version, consent, shown.sha256)
                session.commit()
                key = credentials.secret_key(session)
    except BaseException:  # e.g. a changed manifest: refuse to start, leaving no connection open
        engine.dispose()
        raise

    app = Flask(__name__)
    app.session_interface = ClipCacheableSessions()
    if config.proxies:
        # X-Forwarded-For and -Proto only: nginx sets Host itself, so a client's X-Forwarded-Host is never trusted
        app.wsgi_app = ProxyFix(app.wsgi_app, x_for=config.proxies, x_proto=config.proxies)  # type: ignore[method-assign]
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
        USE_X_SENDFILE=config.media_sender == "x-sendfile",
    )
    app.extensions[EXTENSION] = AppServices(
        config=config,
        study=study,
        manifest=manifest,
        study_id=study_id,
        design=numbers,
        consent=(consent, shown),
        engine=engine,
        sessions=make_session,
        fast_sessions=session_factory(engine, "fast"),
        read_sessions=session_factory(engine, "read"),
        clock=DatabaseClock(),
    )
    CSRFProtect(app)

    @app.teardown_appcontext
    def close_db(_exc: BaseException | None) -> None:
        session: Session | None = g.pop("db", None)
        if session is not None:
            session.close()

    @app.after_request
    def security_headers(response: Response) -> Response:
        response.headers.update(SECURITY_HEADERS)
        form_action = (g.form_action,) if "form_action" in g else ()
        frame_ancestors: tuple[str, ...] = g.get("frame_ancestors", ())
        if form_action or frame_ancestors:
            response.headers["Content-Security-Policy"] = content_security_policy(form_action, frame_ancestors)
        if frame_ancestors:
            del response.headers["X-Frame-Options"]  # it cannot name a site; the CSP's frame-ancestors does
        if config.secure_cookies:
            response.headers["Strict-Transport-Security"] = "max-age=31536000"
        if request.endpoint not in ("static", "participant.media"):
            response.headers["Cache-Control"] = "no-store"
        return response

    if not config.proxies:
        warned: list[bool] = []

        @app.before_request
        def warn_unexpected_proxy() -> None:
            if not warned and "X-Forwarded-For" in request.headers:
                warned.append(True)
                log.warning(
                    "requests carry X-Forwarded-For but SPINESTUDY_PROXIES is 0: every participant seems to come "
                    "from the proxy's address, so the per-address limits count them together (spinestudy docs deploy)"
                )

    from survey_app import admin, api, errors, participant, questionnaire

    app.register_blueprint(participant.bp)
    app.register_blueprint(api.bp)
    app.register_blueprint(admin.bp)
    app.register_blueprint(questionnaire.bp)
    errors.register(app)
    undeclared = [
        name for name, view in app.view_functions.items() if name != "static" and not hasattr(view, "accepts")
    ]
    if undeclared:
        raise RuntimeError(f"views without declared inputs (survey_app.inputs.accepts): {undeclared}")
    return app
