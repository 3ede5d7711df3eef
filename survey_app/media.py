"""Sending a clip file of an assignment, and crediting only the bytes that were sent.

The server believes an `ended` only for a clip delivered whole, so what it
credits must be what left it, not what a request asked for:

- the app sends the file (`app`): the body is wrapped, and on close the bytes
  the WSGI server wrote to the socket are credited from the response's first
  byte; a 304, a 416, a HEAD or a connection closed before the body credits
  nothing;
- a proxy sends it (`x-accel-redirect`, `x-sendfile`): the range it was told
  to send is credited when it is one satisfiable byte range of a request that
  cannot be answered without a body (`byteranges.proxy_range`).

Each response is one `media_delivery` row, opened before the body and closed
with what was delivered; the union of those ranges is the participant's credit.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from flask import request, send_file
from sqlalchemy.orm import Session, sessionmaker
from werkzeug.wrappers import Response

from contracts.manifest import MIME_TYPES
from survey_app import store
from survey_app.byteranges import proxy_range
from survey_app.context import DatabaseClock, begin_write, clock, config, db, fast_sessions, now
from survey_app.models import Assignment

log = logging.getLogger(__name__)


class CountedBody:
    """A response body that counts the bytes the WSGI server wrote, and reports them once, on close.

    A WSGI server asks for the next chunk only after it wrote the previous one
    to the socket, so a chunk counts once the server comes back for more (or
    the body ends); a write that failed (the client went away) never does.
    """

    def __init__(self, body: Iterable[bytes], on_close: Callable[[int], None]) -> None:
        self.body = body
        self.on_close = on_close
        self.sent = 0

    def __iter__(self) -> Iterator[bytes]:
        for chunk in self.body:
            yield chunk
            self.sent += len(chunk)

    def close(self) -> None:
        try:
            close = getattr(self.body, "close", None)
            if close is not None:
                close()
        finally:
            self.on_close(self.sent)


def _credit(sessions: sessionmaker[Session], reading: DatabaseClock, delivery_id: int) -> Callable[[int], None]:
    """Close a delivery after the request's own session is gone (the body is sent after the view returned)."""

    def close(sent: int) -> None:
        try:
            with sessions() as session:
                store.close_delivery(session, delivery_id, sent, reading.read(session))
                session.commit()
        except Exception:  # an outage: the bytes stay uncredited, and the page is asked to load the clip again
            log.warning("could not credit %d clip bytes of delivery %d", sent, delivery_id, exc_info=True)

    return close


def _open(assignment: Assignment, fmt: str, size: int, first_byte: int) -> int | None:
    """A delivery row for this response, unless the file is wholly credited already (a replay from the start)."""
    if store.whole_file_delivered(db(), assignment.id, fmt, size):
        return None
    begin_write()
    delivery_id = store.open_delivery(db(), assignment.id, fmt, size, first_byte, config().media_sender, now())
    return delivery_id


def send_clip(assignment: Assignment, fmt: str, path: Path, relative: str) -> Response:
    """The response for one request of an assignment's clip file, its delivery recorded as described above."""
    size = path.stat().st_size
    sender = config().media_sender
    if sender == "app":
        response = send_file(path, mimetype=MIME_TYPES[fmt], conditional=True, max_age=3600)
        if request.method == "GET" and response.status_code in (200, 206):
            first = response.content_range.start if response.status_code == 206 else 0
            delivery_id = _open(assignment, fmt, size, first or 0)
            if delivery_id is not None:
                db().commit()
                credit = _credit(fast_sessions(), clock(), delivery_id)
                response.response = CountedBody(response.response, credit)  # type: ignore[arg-type]
        return response
    wanted = proxy_range(dict(request.headers), size) if request.method == "GET" else None
    if wanted is not None:
        delivery_id = _open(assignment, fmt, size, wanted[0])
        if delivery_id is not None:
            store.close_delivery(db(), delivery_id, wanted[1] - wanted[0], now())
            db().commit()
    return send_uncounted(fmt, path, relative)


def send_uncounted(fmt: str, path: Path, relative: str) -> Response:
    """A clip file's response that credits nothing: the proxy's hand-off, or the app's own for a public sample."""
    if config().media_sender == "x-accel-redirect":
        handed = Response(status=200, mimetype=MIME_TYPES[fmt])
        handed.headers["X-Accel-Redirect"] = config().media_prefix + relative
        return handed
    return send_file(path, mimetype=MIME_TYPES[fmt], conditional=True, max_age=3600)
