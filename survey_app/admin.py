"""`/admin`: password login (rate-limited), the live dashboard and the exports."""

from __future__ import annotations

import io
from datetime import timedelta
from functools import wraps
from typing import Any, Callable

from flask import Blueprint, redirect, render_template, request, send_file, session, url_for

from survey_app import credentials, store
from survey_app.context import db, study, study_id
from survey_app.dashboard import summarise
from survey_app.export import responses_frame

bp = Blueprint("admin", __name__, url_prefix="/admin")

LOGIN_WINDOW = timedelta(minutes=15)
LOGIN_MAX_FAILURES = 5


def admin_required(view: Callable[..., Any]) -> Callable[..., Any]:
    @wraps(view)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        if not session.get("admin"):
            return redirect(url_for(".login"))
        return view(*args, **kwargs)

    return wrapped


@bp.route("/login", methods=["GET", "POST"])
def login() -> Any:
    stored = credentials.admin_password_hash(db())
    if stored is None:
        return render_template("admin/login.html", error="No admin password is set. Run `spinestudy survey set-password`."), 503
    if request.method == "GET":
        return render_template("admin/login.html", error="")
    addr = request.remote_addr or "unknown"
    if store.recent_login_failures(db(), addr, LOGIN_WINDOW) >= LOGIN_MAX_FAILURES:
        return render_template("admin/login.html", error="Too many failed attempts; wait 15 minutes."), 429
    ok = credentials.password_matches(stored, request.form.get("password", ""))
    store.record_login(db(), addr, ok)
    db().commit()
    if not ok:
        return render_template("admin/login.html", error="Wrong password."), 401
    session.clear()
    session["admin"] = True
    return redirect(url_for(".dashboard"))


@bp.post("/logout")
def logout() -> Any:
    session.pop("admin", None)
    return redirect(url_for(".login"))


@bp.get("")
@admin_required
def dashboard() -> Any:
    summary = summarise(db(), study_id(), study().variants, study().exclusion)
    return render_template("admin/dashboard.html", summary=summary, study=study())


@bp.get("/export.<fmt>")
@admin_required
def export(fmt: str) -> Any:
    if fmt not in ("csv", "parquet"):
        return redirect(url_for(".dashboard"))
    frame = responses_frame(db(), study().name, study().exclusion)
    buffer = io.BytesIO()
    if fmt == "csv":
        buffer.write(frame.to_csv(index=False).encode("utf-8"))
        mimetype = "text/csv"
    else:
        frame.to_parquet(buffer, index=False)
        mimetype = "application/vnd.apache.parquet"
    buffer.seek(0)
    return send_file(buffer, mimetype=mimetype, as_attachment=True, download_name=f"responses.{fmt}")
