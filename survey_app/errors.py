"""Error pages: a participant sees a plain message, never a stack trace."""

from __future__ import annotations

import logging
from typing import Any

from flask import Flask, g, jsonify, render_template, request
from flask_wtf.csrf import CSRFError
from werkzeug.exceptions import HTTPException, InternalServerError

log = logging.getLogger(__name__)

MESSAGES = {
    400: "The request was not understood.",
    403: "You cannot open this page.",
    404: "This page does not exist.",
    405: "This page cannot be used that way.",
    413: "The request is too large.",
    429: "Too many attempts; please wait a few minutes and try again.",
    500: "Something went wrong on our side. Your earlier answers are saved; please reload the page.",
}


def _respond(status: int, message: str) -> Any:
    if request.path.startswith("/api/"):
        return jsonify({"error": message, "kind": "error"}), status
    return render_template("message.html", title=f"Error {status}", message=message, code=""), status


def register(app: Flask) -> None:
    @app.errorhandler(CSRFError)
    def csrf_error(err: CSRFError) -> Any:
        return _respond(400, f"The security token is missing or expired ({err.description}); please reload the page.")

    @app.errorhandler(HTTPException)
    def http_error(err: HTTPException) -> Any:
        status = err.code or 500
        return _respond(status, MESSAGES.get(status, err.description or "Error."))

    @app.errorhandler(Exception)
    def unexpected(err: Exception) -> Any:
        log.exception("unhandled error on %s", request.path)
        for name in ("db", "write_db"):
            session = g.get(name)
            if session is not None:
                session.rollback()
        return _respond(500, MESSAGES[InternalServerError.code])
