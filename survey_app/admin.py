"""`/admin`: password login (throttled), the live dashboard and the exports.

Logins are throttled per client address and over all addresses, with
exponential backoff, counted atomically in the database (throttle.reserve_login).
A browser that logged in before carries a device cookie and has a budget of
its own, so an attacker's failures cannot lock the real admin out; the
`spinestudy survey unlock-admin` command clears every lock. A login is a
server-side `admin_session` row: logout, a new password or a rotated secret
key delete it, whatever copies of the cookie exist.
"""

from __future__ import annotations

import hashlib
import io
import math
import secrets
from collections.abc import Callable
from datetime import timedelta
from functools import wraps
from typing import Any

from flask import (
    Blueprint,
    flash,
    g,
    get_flashed_messages,
    jsonify,
    make_response,
    redirect,
    render_template,
    request,
    send_file,
    session,
    url_for,
)
from sqlalchemy import delete

from contracts.responses import csv_safe
from spinestudy.errors import SpineStudyError
from survey_app import credentials, participant_review, store, throttle
from survey_app.context import db, preview_token, study, study_id
from survey_app.dashboard import summarise
from survey_app.export import responses_frame
from survey_app.inputs import (
    ExportPath,
    FormInput,
    LoginForm,
    ParticipantsQuery,
    Rejected,
    TablePath,
    WithdrawForm,
    accepts,
)
from survey_app.models import AdminDevice, AdminSession, utcnow

bp = Blueprint("admin", __name__, url_prefix="/admin")

SESSION_LIFETIME = timedelta(hours=8)
DEVICE_COOKIE = "spinestudy_admin_device"
DEVICE_LIFETIME = timedelta(days=365)
FORGET = timedelta(hours=1)
ADDRESS_BACKOFF = throttle.Backoff(free=5, base_s=2.0, cap_s=900.0, forget_after=FORGET)
GLOBAL_BACKOFF = throttle.Backoff(free=50, base_s=2.0, cap_s=900.0, forget_after=FORGET)
DEVICE_BACKOFF = throttle.Backoff(free=5, base_s=2.0, cap_s=900.0, forget_after=FORGET)
GLOBAL_SCOPE = "login-global"


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def admin_required(view: Callable[..., Any]) -> Callable[..., Any]:
    """Only with a live server-side admin session; a revoked or expired one goes back to the login."""

    @wraps(view)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        token = session.get("admin")
        row = db().get(AdminSession, token_hash(token)) if isinstance(token, str) else None
        if row is None or row.expires_at <= utcnow():
            session.pop("admin", None)
            return redirect(url_for(".login"))
        return view(*args, **kwargs)

    return wrapped


def _device_hash() -> str | None:
    """The hash of this browser's device cookie, if it names a browser that logged in before."""
    token = request.cookies.get(DEVICE_COOKIE, "")
    if not 20 <= len(token) <= 100:
        return None
    digest = token_hash(token)
    return digest if db().get(AdminDevice, digest) is not None else None


def _login_page(status: int, error: str, retry_after_s: float | None = None) -> Any:
    response = make_response(render_template("admin/login.html", error=error), status)
    if retry_after_s is not None:
        response.headers["Retry-After"] = str(max(1, math.ceil(retry_after_s)))
    return response


@bp.route("/login", methods=["GET", "POST"])
@accepts(form=LoginForm)
def login() -> Any:
    stored = credentials.admin_password_hash(db())
    if stored is None:
        return _login_page(503, "No admin password is set. Run `spinestudy survey set-password`.")
    if request.method != "POST":
        return _login_page(200, "")
    addr = request.remote_addr or "unknown"
    device = _device_hash()
    scopes = (
        {f"login-device:{device}": DEVICE_BACKOFF}
        if device
        else {f"login-address:{addr}": ADDRESS_BACKOFF, GLOBAL_SCOPE: GLOBAL_BACKOFF}
    )
    locked_until, attempt = throttle.reserve_login(db(), scopes, addr)
    db().commit()
    if locked_until is not None:
        wait_s = (locked_until - utcnow()).total_seconds()
        return _login_page(429, f"Too many failed attempts; try again in {max(1, math.ceil(wait_s))} s.", wait_s)
    assert attempt is not None
    form: LoginForm = g.form
    if not credentials.password_matches(stored, form.password):
        return _login_page(401, "Wrong password.")
    throttle.login_succeeded(db(), list(scopes), [scope for scope in scopes if scope != GLOBAL_SCOPE], attempt)
    token, device_token = secrets.token_urlsafe(32), request.cookies.get(DEVICE_COOKIE, "")
    db().add(AdminSession(token_hash=token_hash(token), expires_at=utcnow() + SESSION_LIFETIME))
    if device is None:
        device_token = secrets.token_urlsafe(32)
        db().add(AdminDevice(token_hash=token_hash(device_token)))
    db().commit()
    session.clear()
    session["admin"] = token
    response = redirect(url_for(".dashboard"))
    response.set_cookie(
        DEVICE_COOKIE,
        device_token,
        max_age=int(DEVICE_LIFETIME.total_seconds()),
        httponly=True,
        samesite="Strict",
        secure=request.is_secure,
        path=url_for(".login"),
    )
    return response


@bp.post("/logout")
@accepts(form=FormInput)
def logout() -> Any:
    token = session.pop("admin", None)
    if isinstance(token, str):
        db().execute(delete(AdminSession).where(AdminSession.token_hash == token_hash(token)))
        db().commit()
    return redirect(url_for(".login"))


@bp.get("")
@accepts()
@admin_required
def dashboard() -> Any:
    summary = summarise(db(), study_id(), study().variants, study().exclusion)
    link = url_for("participant.entry", preview=preview_token(), _external=True)
    return render_template("admin/dashboard.html", summary=summary, study=study(), preview_link=link)


@bp.get("/participants")
@accepts(query=ParticipantsQuery)
@admin_required
def participants() -> Any:
    """Every participant with status, progress, time, exclusions, attention results and device; filterable."""
    people = participant_review.participants_frame(db(), study(), study_id())
    wanted: ParticipantsQuery = g.inputs
    shown = people
    if wanted.status:
        shown = shown[shown["status"] == wanted.status]
    if wanted.excluded:
        shown = shown[shown["excluded"] == (wanted.excluded == "yes")]
    counts = people["status"].value_counts().to_dict()
    return render_template(
        "admin/participants.html",
        people=participant_review.records(shown),
        statuses=participant_review.STATUSES,
        counts=counts,
        wanted=wanted,
        tables=list(participant_review.CODEBOOK),
        study=study(),
        withdrawn=store.withdrawals(db(), study_id()),
        done=get_flashed_messages(),
    )


@bp.post("/participants/withdraw")
@accepts(form=WithdrawForm)
@admin_required
def withdraw() -> Any:
    """Delete a participant who withdrew, as `spinestudy survey withdraw` does; the id is typed twice to confirm."""
    form: WithdrawForm = g.form
    if form.confirm != form.participant_id:
        raise Rejected("invalid", "type the participant id again to confirm; nothing was deleted")
    try:
        answers = store.withdraw(db(), study_id(), form.participant_id, "admin")
    except SpineStudyError as err:
        raise Rejected("unknown", str(err)) from None
    db().commit()
    flash(f"withdrew {form.participant_id}: {answers} answer(s) and their events deleted")
    return redirect(url_for(".participants"))


@bp.get("/export/<table>.<fmt>")
@accepts(path=TablePath)
@admin_required
def export_table(table: str, fmt: str) -> Any:
    """Any export as CSV (formula-safe) or JSON; the bonus CSV is Prolific's bulk format, `id,amount` without header."""
    responses = responses_frame(db(), study().name, study().exclusion) if table == "responses" else None
    frame = participant_review.table(db(), study(), study_id(), table, responses)
    if fmt == "json":
        response = jsonify(participant_review.records(frame))
        response.headers["Content-Disposition"] = f"attachment; filename={table}.json"
        return response
    text = csv_safe(frame).to_csv(index=False, header=table != "bonus")
    return send_file(
        io.BytesIO(text.encode("utf-8")), mimetype="text/csv", as_attachment=True, download_name=f"{table}.csv"
    )


@bp.get("/export.<fmt>")
@accepts(path=ExportPath)
@admin_required
def export(fmt: str) -> Any:
    frame = responses_frame(db(), study().name, study().exclusion)
    buffer = io.BytesIO()
    if fmt == "csv":
        buffer.write(csv_safe(frame).to_csv(index=False).encode("utf-8"))
        mimetype = "text/csv"
    else:
        frame.to_parquet(buffer, index=False)
        mimetype = "application/vnd.apache.parquet"
    buffer.seek(0)
    return send_file(buffer, mimetype=mimetype, as_attachment=True, download_name=f"responses.{fmt}")
