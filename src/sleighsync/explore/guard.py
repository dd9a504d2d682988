"""The explorer serves only its own page: a check of every HTTP request before any handler runs.

A browser tells the server who asks. ``Host`` is the name the request was sent to (another
name than the explorer's own is DNS rebinding: a foreign site's name that resolves to this
machine), ``Origin`` the page that sent a script's request or a websocket, and the Fetch
Metadata headers (``Sec-Fetch-Site``, ``-Mode``, ``-Dest``, ``-User``) whether the request
comes from the explorer's own page, from the address bar, or from another site (an ``<img>``,
a ``fetch``, an ``<iframe>``, a script that navigates its window). :func:`refusal` accepts

* a ``Host`` among the explorer's own names (:func:`sleighsync.commands.explore.origins`);
* no ``Origin``, or one whose scheme is ``http``/``https`` and whose host is such a name;
* no ``Sec-Fetch-Site`` (older browsers, command-line clients), ``same-origin``, ``none``
  (the address bar, a bookmark, the tab the command opens), or a top-level navigation the user
  started (``Sec-Fetch-Mode: navigate``, ``Sec-Fetch-Dest: document``, ``Sec-Fetch-User: ?1``:
  a link the user clicks).

* with a launch token (the command makes one per launch, as Jupyter does), the token: in the
  query of the printed address (``?token=...``), or in the cookie that address sets.

Anything else gets ``403`` with one line and no session, so nothing is built or computed.
Responses also say ``Content-Security-Policy: frame-ancestors 'none'`` and
``X-Frame-Options: DENY`` (no foreign page may frame the explorer, where its own websocket
would pass the ``Origin`` check) and ``Cross-Origin-Resource-Policy: same-origin``.

This is the one module that reaches into the server's internals: Bokeh's ``Server`` keeps its
Tornado application in ``_tornado``; the rest is Tornado's public routing API.
"""

from __future__ import annotations

import hmac
import logging
from collections.abc import Mapping, Sequence
from http.cookies import CookieError, SimpleCookie
from urllib.parse import urlsplit

log = logging.getLogger("sleighsync.explore")

SECURITY_HEADERS = {
    "Content-Security-Policy": "frame-ancestors 'none'",
    "X-Frame-Options": "DENY",
    "Cross-Origin-Resource-Policy": "same-origin",
    "Referrer-Policy": "no-referrer",
}
"""Headers every response carries (refused or not)."""


def _allowed(netloc: str, allowed: Sequence[str]) -> bool:
    from bokeh.server.util import check_allowlist

    return bool(netloc) and check_allowlist(netloc.lower(), list(allowed))


def cookie_name(port: int) -> str:
    """The cookie that carries the launch token of the explorer on ``port`` (cookies are per
    host, not per port: each explorer has its own)."""
    return f"sleighsync-explore-{port}"


def _same(a: str | None, b: str) -> bool:
    return a is not None and hmac.compare_digest(a.encode(), b.encode())


def _cookie(headers, name: str) -> str | None:
    try:
        jar = SimpleCookie(headers.get("Cookie", ""))
    except CookieError:
        return None
    return jar[name].value if name in jar else None


def token_given(headers, arguments: Mapping[str, list[bytes]], token: str, name: str) -> str:
    """How a request shows the launch ``token``: ``"query"`` (``?token=...``), ``"cookie"``
    (cookie ``name``) or ``""`` (it does not)."""
    for value in arguments.get("token", []):
        if _same(value.decode("utf-8", "replace"), token):
            return "query"
    return "cookie" if _same(_cookie(headers, name), token) else ""


def refusal(headers, allowed: Sequence[str], *, token: str | None = None,
            arguments: Mapping[str, list[bytes]] | None = None,
            cookie: str = "sleighsync-explore") -> str | None:
    """Why a request with ``headers`` is refused, in one line, or None if it is accepted.

    Parameters
    ----------
    headers
        The request's headers (a mapping; names are matched without regard to case when it is
        Tornado's ``HTTPHeaders``).
    allowed
        ``host:port`` patterns of the explorer's own names (Bokeh's allowlist syntax, ``*``
        matching one label).
    token
        The launch token, if the server has one: the request must then carry it, as the query
        argument ``token`` (the printed address) or in cookie ``cookie`` (set by the first).
    arguments
        The request's query arguments (Tornado's ``query_arguments``).
    cookie
        The name of the cookie that carries the token.
    """
    host = headers.get("Host", "")
    if not _allowed(host, allowed):
        return f"Host {host!r} is not one of this explorer's names ({', '.join(allowed)})"
    origin = headers.get("Origin")
    if origin is not None:
        parts = urlsplit(origin)
        if parts.scheme not in ("http", "https") or not _allowed(parts.netloc, allowed):
            return f"Origin {origin!r} is another site's page"
    site = headers.get("Sec-Fetch-Site")
    if site is not None and site not in ("same-origin", "none"):
        user_navigation = (headers.get("Sec-Fetch-Mode") == "navigate"
                           and headers.get("Sec-Fetch-Dest") == "document"
                           and headers.get("Sec-Fetch-User") == "?1")
        if not user_navigation:
            dest = headers.get("Sec-Fetch-Dest", "?")
            return (f"a {site} request (Sec-Fetch-Dest {dest}) that the user did not start "
                    "from this explorer's page")
    if token is not None and not token_given(headers, arguments or {}, token, cookie):
        return ("no launch token: open the address `sleighsync explore` printed, with its "
                "?token=...")
    return None


class MalformedMessage(logging.Filter):
    """Bokeh's protocol handler logs a traceback for a websocket message it cannot apply (a
    model id the document does not have, an unknown event, a value of the wrong type): make
    that one warning line, with the error, when the exception arose in Bokeh's own decoding
    and applying of the message. An exception raised in a callback of the page (a defect)
    keeps its traceback."""

    def filter(self, record: logging.LogRecord) -> bool:
        """False for a record this filter turns into its one warning line, else True."""
        exc = record.exc_info[1] if record.exc_info else None
        if exc is None or not record.getMessage().startswith("error handling message"):
            return True
        tb = exc.__traceback__
        while tb is not None and tb.tb_next is not None:
            tb = tb.tb_next
        where = tb.tb_frame.f_code.co_filename if tb is not None else ""
        if "/bokeh/" not in where.replace("\\", "/"):
            return True
        record.msg, record.args = ("sleighsync explore: refused a websocket message Bokeh "
                                   "cannot apply: %s", (str(exc)[:200],))
        record.exc_info = record.exc_text = None
        record.levelno, record.levelname = logging.WARNING, "WARNING"
        return True


def install(server, allowed: Sequence[str], token: str | None = None) -> None:
    """Check every request of Bokeh ``server`` (not started yet) with :func:`refusal`; refused
    ones get 403 before any handler (page, websocket, static file) sees them. With a launch
    ``token``, a request that carries it in its query gets it back as an ``HttpOnly``,
    ``SameSite=Strict`` cookie, which the page's own requests then carry (a browser sends such
    a cookie with no request another site makes). Malformed websocket messages are logged in
    one line (:class:`MalformedMessage`)."""
    from tornado.routing import Matcher, Rule
    from tornado.web import OutputTransform, RequestHandler

    allowed = tuple(allowed)
    warned: set[str] = set()
    cookie = cookie_name(server.port)

    class Foreign(Matcher):
        """Matches the requests :func:`refusal` refuses."""

        def match(self, request):
            why = refusal(request.headers, allowed, token=token,
                          arguments=request.query_arguments, cookie=cookie)
            if why is None:
                return None
            # once per reason as a warning (a page can send thousands), then quietly
            (log.warning if why not in warned else log.debug)(
                "sleighsync explore: refused %s %s: %s", request.method, request.path, why)
            warned.add(why)
            return {"path_kwargs": {"why": why}}

    class Forbidden(RequestHandler):
        def prepare(self):
            self.set_status(403)
            self.set_header("Content-Type", "text/plain; charset=utf-8")
            self.finish(f"403: sleighsync explore serves only its own page: "
                        f"{self.path_kwargs.get('why', 'refused')}\n")

    class Headers(OutputTransform):
        def __init__(self, request):
            self.request = request

        def transform_first_chunk(self, status_code, headers, chunk, finishing):
            for name, value in SECURITY_HEADERS.items():
                headers.setdefault(name, value)
            if token is not None and status_code < 400 and token_given(
                    self.request.headers, self.request.query_arguments, token, cookie) \
                    == "query":
                headers.add("Set-Cookie", f"{cookie}={token}; Path=/; HttpOnly; "
                                          "SameSite=Strict")
            return status_code, headers, chunk

    handler_log = logging.getLogger("bokeh.server.protocol_handler")
    if not any(isinstance(f, MalformedMessage) for f in handler_log.filters):
        handler_log.addFilter(MalformedMessage())

    app = server._tornado  # Bokeh's Tornado application (no public accessor)
    router = app.default_router
    router.rules.insert(0, router.process_rule(Rule(Foreign(), Forbidden)))
    app.add_transform(Headers)


class _ClosedConnection(logging.Filter):
    """Bokeh's warning for a message to a tab that just closed is the normal end of a page,
    not a warning: shown at debug level."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.getMessage().startswith("Failed sending message as connection was closed"):
            record.levelno, record.levelname = logging.DEBUG, "DEBUG"
            return log.isEnabledFor(logging.DEBUG)
        return True


def quiet_closed_tabs(loop) -> None:
    """A closed browser tab ends in no traceback on the server's terminal (issue #28).

    Panel writes a page's updates in asyncio tasks (``panel.io.document._dispatch_msgs``); when
    the tab closes between two writes the task ends in ``WebSocketClosedError`` that nobody
    retrieves, and asyncio prints it with two tracebacks. The send is Panel's, so the
    exception is caught where asyncio reports it: ``loop``'s exception handler drops exactly
    that case (a closed websocket or stream) and hands every other one to the handler it had.
    """
    from tornado.iostream import StreamClosedError
    from tornado.websocket import WebSocketClosedError

    previous = loop.get_exception_handler()

    def handler(loop, context) -> None:
        if isinstance(context.get("exception"), (WebSocketClosedError, StreamClosedError)):
            log.debug("a browser tab closed while its page was being updated")
            return
        if previous is not None:
            previous(loop, context)
        else:
            loop.default_exception_handler(context)

    loop.set_exception_handler(handler)
    ws_log = logging.getLogger("bokeh.server.views.ws")
    if not any(isinstance(f, _ClosedConnection) for f in ws_log.filters):
        ws_log.addFilter(_ClosedConnection())
