"""Error pages: a participant sees a plain message, never a stack trace.

A refusal (`Rejected`) is a 4xx with its message; a database outage (locked,
disk full, PostgreSQL unreachable) is a 503 that the page retries; anything
else is logged and answered 500. Every one rolls the request's session back,
so a refused request changes nothing.
"""

from __future__ import annotations

import logging
from typing import Any

from flask import Flask, g, jsonify, make_response, render_template, request
from flask_wtf.csrf import CSRFError
from werkzeug.exceptions import HTTPException, InternalServerError

from survey_app.db import is_outage
from survey_app.inputs import STATUS, Rejected

log = logging.getLogger(__name__)

RETRY_AFTER_S = 5
MESSAGES = {
    400: "The request was not understood.",
    403: "You cannot open this page.",
    404: "This page does not exist.",
    405: "This page cannot be used that way.",
    413: "The request is too large.",
    429: "Too many attempts; please wait a few minutes and try again.",
    500: "Something went wrong on our side. Your earlier answers are saved; please reload the page.",
    503: "The study server is busy for a moment. This page tries again by itself; your answers so far are saved.",
}


def _rollback() -> None:
    session = g.get("db")
    if session is not None:
        session.rollback()


def _respond(status: int, message: str, kind: str = "error", **extra: Any) -> Any:
    if request.path.startswith("/api/"):
        return jsonify({"error": message, "kind": kind, **extra}), status
    title = "Please wait" if status == 503 else f"Error {status}"
    if request.endpoint == "participant.entry" and status == 400:
        title, message = (
            "Invalid study link",
            f"This study link is not valid ({message}). Please use the link from the study page.",
        )
    return render_template("message.html", title=title, message=message, code="", retry=status == 503), status


def register(app: Flask) -> None:
    @app.errorhandler(Rejected)
    def rejected(err: Rejected) -> Any:
        _rollback()
        return _respond(STATUS[err.kind], err.message, err.kind, **err.extra)

    @app.errorhandler(CSRFError)
    def csrf_error(err: CSRFError) -> Any:
        return _respond(400, f"The security token is missing or expired ({err.description}); please reload the page.")

    @app.errorhandler(HTTPException)
    def http_error(err: HTTPException) -> Any:
        status = err.code or 500
        return _respond(status, MESSAGES.get(status, err.description or "Error."))

    @app.errorhandler(Exception)
    def unexpected(err: Exception) -> Any:
        _rollback()
        if is_outage(err):
            log.warning("database unavailable on %s: %s", request.path, str(err).splitlines()[0])
            response = make_response(_respond(503, MESSAGES[503], "unavailable"))
            response.headers["Retry-After"] = str(RETRY_AFTER_S)
            return response
        log.exception("unhandled error on %s", request.path)
        return _respond(500, MESSAGES[InternalServerError.code])
