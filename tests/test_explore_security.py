"""The explorer serves only its own page (issue #29, defects 7 and 13).

The server runs in-process on a thread of this test (127.0.0.1, a free port), so that the
jobs the page starts can be counted: every computation of the page goes through
:meth:`sleighsync.explore.worker.Latest.submit`, which the fixture wraps with a counter.
"""

from __future__ import annotations

import asyncio
import http.client
import logging
import socket
import threading

import pytest

pytest.importorskip("panel")

from sleighsync.commands import explore as cmd  # noqa: E402
from sleighsync.explore import guard  # noqa: E402
from sleighsync.explore import state as S  # noqa: E402
from sleighsync.explore.worker import Latest  # noqa: E402

START_TIMEOUT = 60.0


class Served:
    """A running explorer server and the jobs its pages submitted."""

    def __init__(self, server, port: int, jobs: list[str], apps: list):
        self.server, self.port, self.jobs, self.apps = server, port, jobs, apps

    def get(self, path: str = "/", **headers: str) -> tuple[int, dict, str]:
        """GET ``path`` with ``headers`` (``Host`` defaults to the explorer's own name)."""
        headers = {k.replace("_", "-"): v for k, v in headers.items()}
        headers.setdefault("Host", f"localhost:{self.port}")
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=30)
        try:
            conn.putrequest("GET", path, skip_host=True)
            for name, value in headers.items():
                conn.putheader(name, value)
            conn.endheaders()
            r = conn.getresponse()
            return r.status, dict(r.getheaders()), r.read().decode("utf-8", "replace")
        finally:
            conn.close()

    def sessions(self) -> list:
        return self.call(lambda: list(self.server.get_sessions("/")))

    def call(self, fn):
        """``fn()`` on the server's event loop (awaited if it is a coroutine); its value."""
        done, box = threading.Event(), {}

        async def run():
            try:
                value = fn()
                box["value"] = (await value) if asyncio.iscoroutine(value) else value
            except BaseException as exc:  # noqa: BLE001 - handed to the test's thread
                box["error"] = exc
            done.set()

        self.server.io_loop.add_callback(run)
        assert done.wait(30), "the server's event loop did not answer"
        if "error" in box:
            raise box["error"]
        return box.get("value")


@pytest.fixture
def served(monkeypatch):
    """The explorer's server without a launch token (what Host, Origin and site checks do)."""
    yield from _serve(monkeypatch)


TOKEN = "a-launch-token-for-this-test"


@pytest.fixture
def served_with_token(monkeypatch):
    """The explorer's server as the command starts it: with a launch token."""
    yield from _serve(monkeypatch, TOKEN)


def _serve(monkeypatch, token=None):
    jobs: list[str] = []
    submit = Latest.submit

    def counted(self, *a, **k):
        jobs.append(self.name)
        return submit(self, *a, **k)

    monkeypatch.setattr(Latest, "submit", counted)
    inputs = S.with_field(S.Inputs(), "t_end", "100")
    port = cmd._check_port("127.0.0.1", 0)

    apps: list = []

    def make_page():
        from sleighsync.explore.app import Explorer

        apps.append(Explorer(inputs))
        return apps[-1]

    box: dict = {}
    ready = threading.Event()

    def run():
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        from tornado.ioloop import IOLoop

        try:
            server = cmd.build_server(make_page, "127.0.0.1", port, loop=IOLoop.current(),
                                      token=token)
            box["server"] = server
            server.start()
        except BaseException as exc:  # noqa: BLE001 - handed to the test's thread
            box["error"] = exc
            ready.set()
            return
        ready.set()
        server.io_loop.start()
        server.stop()
        loop.close()

    thread = threading.Thread(target=run, name="explorer-server", daemon=True)
    thread.start()
    assert ready.wait(START_TIMEOUT), "the server did not start"
    if "error" in box:
        raise box["error"]
    server = box["server"]
    yield Served(server, port, jobs, apps)
    for app in apps:
        app.close()
    server.io_loop.add_callback(server.io_loop.stop)
    thread.join(30)


FOREIGN = [  # (headers a foreign page's request carries, what the 403 says)
    ({"Host": "evil.example:{port}"}, "Host 'evil.example:{port}'"),  # DNS rebinding
    ({"Origin": "http://evil.example"}, "Origin 'http://evil.example'"),  # fetch, XHR
    ({"Origin": "null"}, "Origin 'null'"),  # a sandboxed frame, a file:// page
    ({"Sec-Fetch-Site": "cross-site", "Sec-Fetch-Mode": "no-cors",  # <img src=...>
      "Sec-Fetch-Dest": "image"}, "a cross-site request (Sec-Fetch-Dest image)"),
    ({"Sec-Fetch-Site": "cross-site", "Sec-Fetch-Mode": "navigate",  # <iframe src=...>
      "Sec-Fetch-Dest": "iframe"}, "Sec-Fetch-Dest iframe"),
    ({"Sec-Fetch-Site": "same-site", "Sec-Fetch-Mode": "navigate",  # script: location = ...
      "Sec-Fetch-Dest": "document"}, "a same-site request"),  # (another port of localhost)
]


def test_a_foreign_page_gets_403_and_starts_nothing(served, caplog):
    """Defect 7: a GET of the page from another site built a session that ran a simulation
    and a 144-run Fig. 5 panel. Now it is refused before any session exists."""
    caplog.set_level(logging.WARNING, logger="sleighsync.explore")
    for headers, msg in FOREIGN:
        headers = {k: v.format(port=served.port) for k, v in headers.items()}
        for path in ("/", "/static/js/bokeh.min.js", "/ws"):
            status, got, body = served.get(path, **headers)
            assert status == 403, (path, headers, status)
            assert msg.format(port=served.port) in body and body.count("\n") == 1
            assert got.get("X-Frame-Options") == "DENY"
    assert served.sessions() == [] and served.jobs == []
    # one warning line per reason, not one per request
    assert len([r for r in caplog.records if "refused" in r.getMessage()]) == len(FOREIGN)


def test_the_own_page_is_served_and_computes_only_once_loaded(served):
    """A GET with the explorer's own name works (200, the page, framing forbidden) and builds
    the session without computing; the work starts when the browser reports the page
    rendered over the websocket (Bokeh's ``document_ready``, sent by BokehJS)."""
    from bokeh.events import DocumentReady

    for host in (f"localhost:{served.port}", f"127.0.0.1:{served.port}"):
        status, headers, page = served.get("/", Host=host)
        assert status == 200 and "bokeh" in page.lower()
        assert headers["Content-Security-Policy"] == "frame-ancestors 'none'"
    # the address bar, the page's own requests, a link the user clicked elsewhere
    for extra in ({"Sec-Fetch-Site": "none", "Sec-Fetch-Mode": "navigate",
                   "Sec-Fetch-Dest": "document", "Sec-Fetch-User": "?1"},
                  {"Sec-Fetch-Site": "same-origin", "Origin": f"http://localhost:{served.port}"},
                  {"Sec-Fetch-Site": "cross-site", "Sec-Fetch-Mode": "navigate",
                   "Sec-Fetch-Dest": "document", "Sec-Fetch-User": "?1"}):
        assert served.get("/", **extra)[0] == 200
    sessions = served.sessions()
    assert len(sessions) == 5 and served.jobs == []  # five pages built, nothing computed
    # as the websocket delivers it: under the session's document lock
    session = sessions[0]
    served.call(lambda: session.with_document_locked(session.document.callbacks.trigger_event,
                                                     DocumentReady()))
    assert sorted(served.jobs) == ["fig5", "run"]  # that page, and only that one, computes


def test_the_server_listens_on_loopback_only(served):
    """Bound to 127.0.0.1, not to every address: 127.0.0.2 (loopback too on Linux, but
    another address) is refused, which a server bound to 0.0.0.0 would accept."""
    with socket.create_connection(("127.0.0.1", served.port), timeout=10):
        pass
    with pytest.raises(OSError), socket.create_connection(("127.0.0.2", served.port),
                                                          timeout=10):
        pass


@pytest.mark.parametrize("headers,why", [
    ({"Host": "localhost:5006"}, None),
    ({"Host": "LOCALHOST:5006"}, None),
    ({"Host": "localhost:5007"}, "Host 'localhost:5007'"),
    ({"Host": "localhost"}, "Host 'localhost'"),
    ({}, "Host ''"),
    ({"Host": "localhost:5006", "Origin": "https://localhost:5006"}, None),
    ({"Host": "localhost:5006", "Origin": "file://"}, "Origin 'file://'"),
    ({"Host": "localhost:5006", "Origin": "http://localhost:5006.evil.example"}, "Origin"),
    ({"Host": "localhost:5006", "Sec-Fetch-Site": "cross-site", "Sec-Fetch-Mode": "cors",
      "Sec-Fetch-Dest": "empty"}, "a cross-site request (Sec-Fetch-Dest empty)"),
])
def test_refusal_rules(headers, why):
    got = guard.refusal(headers, cmd.origins("127.0.0.1", 5006))
    assert (got is None) if why is None else (why in got)


def _wait_for(predicate, timeout: float, what: str, poll=None):
    """Poll ``predicate`` until it is truthy (``poll()`` between tries), within ``timeout``."""
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        if poll is not None:
            poll()
        time.sleep(0.05)
    pytest.fail(f"timed out after {timeout:g} s waiting for {what}")


def test_crafted_widget_values_are_answered_in_the_page(served, caplog):
    """Defect 13 (explorer part): a websocket client that sends what no control can
    (``Select.value = "evil"``, a Fig. 5 selection index of 10**9, a slider beyond its ends, a
    radio index past its buttons) made the server log tracebacks. Now each is refused in one
    line in the page's error area, the browser's widget gets the kept value back, and the
    server logs no error."""
    from bokeh.client import pull_session
    from bokeh.events import DocumentReady
    from bokeh.models import RadioButtonGroup, Select, Slider

    caplog.set_level(logging.INFO)
    client = pull_session(url=f"http://localhost:{served.port}/")  # a websocket, no Origin
    try:
        (session,) = served.sessions()
        served.call(lambda: session.with_document_locked(
            session.document.callbacks.trigger_event, DocumentReady()))
        (app,) = served.apps
        _wait_for(lambda: app.fig5_view is not None and app.view is not None, 120,
                  "the page's first results")
        models = list(client.document.models)
        select = next(m for m in models if isinstance(m, Select) and m.value == "consistent")
        source = client.document.get_model_by_id(app.fig5.src.id)  # the Fig. 5 points
        dphi = next(m for m in models if isinstance(m, Slider) and m.end > 6.2)
        count = next(m for m in models if isinstance(m, Slider) and m.end == 6)
        radios = [m for m in models if isinstance(m, RadioButtonGroup)]
        good, submitted = app.view, len(served.jobs)
        crafted = [
            (lambda: setattr(select, "value", "evil"),
             "equation set: 'evil' is not one of its choices (consistent, as-printed"),
            (lambda: setattr(source.selected, "indices", [10**9]),
             "Fig. 5: there is no point 1000000000 to tap (the panel shows 144); refused"),
            (lambda: setattr(source.selected, "indices", [-1]), "there is no point -1 to tap"),
            (lambda: setattr(dphi, "value", -5.0), "is not a number from 0 to 6.28319"),
            (lambda: setattr(count, "value", 10**9),
             "number of sleighs: 1000000000 is not an integer from 1 to 6; refused"),
            (lambda: setattr(radios[0], "active", 7), "refused"),
        ]
        for send, msg in crafted:
            send()
            client.force_roundtrip()
            line = _wait_for(lambda msg=msg: next((m for m in app.errors.values() if msg in m),
                                                  None), 10, msg)
            assert "\n" not in line
        assert app.view is good and app.inputs.model == "consistent"
        assert app.inputs.n_sleighs == 2 and len(served.jobs) == submitted  # nothing ran
        # the kept value went back to the browser: the server's model of the widget has it
        # (the browser's copy follows the server's model with the next patch)
        kept = session.document.get_model_by_id(select.id)
        assert kept.value == "consistent" and app.model.value == "consistent"
        # an accepted value clears that control's line and is applied
        select.value = "as-printed"
        client.force_roundtrip()
        _wait_for(lambda: app.inputs.model == "as-printed", 10, "the accepted change")
        assert not any("equation set" in m for m in app.errors.values())
        # messages Bokeh itself cannot apply (no page sends them): one line each on the server
        from bokeh.protocol.messages.patch_doc import patch_doc

        conn = client._connection  # bokeh.client offers no way to send a malformed patch
        for events in ([{"kind": "ModelChanged", "model": {"id": "nope"}, "attr": "value",
                         "new": "x"}], [{"kind": "Bogus"}]):
            conn._loop.add_callback(conn.send_message,
                                    patch_doc(patch_doc.create_header(), {}, {"events": events}))
            client.force_roundtrip()
        lines = [r.getMessage() for r in caplog.records
                 if "refused a websocket message Bokeh cannot apply" in r.getMessage()]
        assert len(lines) == 2 and all("\n" not in m for m in lines), lines
        assert "can't resolve reference 'nope'" in lines[0]
    finally:
        client.close()
    errors = [r for r in caplog.records if r.levelno >= logging.ERROR or r.exc_info]
    assert not errors, [r.getMessage() for r in errors]


def test_a_closed_tab_is_no_traceback(served, caplog):
    """Issue #28: a tab closed while Panel wrote its page's updates printed asyncio's "Task
    exception was never retrieved" with two WebSocketClosedError tracebacks. The server's
    loop now drops exactly that report; any other exception still reaches the log."""
    from tornado.iostream import StreamClosedError
    from tornado.websocket import WebSocketClosedError

    caplog.set_level(logging.DEBUG)
    loop = served.server.io_loop.asyncio_loop

    def report(exc):
        served.call(lambda: loop.call_exception_handler(
            {"message": "Task exception was never retrieved", "exception": exc}))
        return [r for r in caplog.records if r.name == "asyncio"]

    assert report(WebSocketClosedError()) == [] and report(StreamClosedError()) == []
    (kept,) = report(ValueError("a defect"))
    assert kept.levelno == logging.ERROR and kept.exc_info[0] is ValueError


def test_the_launch_token_is_needed_and_kept_in_a_strict_cookie(served_with_token):
    """As the command serves it: the printed address carries a token made for the launch; a
    request without it (another user of this machine, a page that guessed the port) is
    refused, the first request with it sets an HttpOnly SameSite=Strict cookie, and the
    page's own requests (static files, the websocket) carry that cookie."""
    served = served_with_token
    cookie = f"sleighsync-explore-{served.port}"
    for path in ("/", "/?token=wrong", f"/?token={TOKEN[:-1]}", "/ws", "/static/x.js"):
        status, _, body = served.get(path)
        assert status == 403 and "no launch token: open the address" in body, path
    assert served.get("/", Cookie=f"{cookie}=wrong")[0] == 403
    assert served.get("/", Cookie=f"sleighsync-explore-1={TOKEN}")[0] == 403  # another port's
    assert served.sessions() == []
    status, headers, page = served.get(f"/?token={TOKEN}")
    assert status == 200 and "bokeh" in page.lower()
    assert headers["Set-Cookie"] == f"{cookie}={TOKEN}; Path=/; HttpOnly; SameSite=Strict"
    status, headers, _ = served.get("/", Cookie=f"{cookie}={TOKEN}")  # a reload
    assert status == 200 and "Set-Cookie" not in headers
    # the token does not open the door for another site's page
    status, _, body = served.get(f"/?token={TOKEN}", Sec_Fetch_Site="cross-site",
                                 Sec_Fetch_Mode="no-cors", Sec_Fetch_Dest="image")
    assert status == 403 and "Sec-Fetch-Dest image" in body
    assert len(served.sessions()) == 2 and served.jobs == []


def test_the_command_prints_an_address_with_a_fresh_token(monkeypatch, capsys):
    """``serve`` makes a token per launch and prints (and would open) the address with it."""
    made = []

    class Stub:
        port = 5999

        class io_loop:  # noqa: N801 - stands in for Tornado's IOLoop
            start = add_callback = staticmethod(lambda *a, **k: None)

        start = stop = staticmethod(lambda: None)

    def build(make_page, host, port, loop=None, token=None):
        made.append(token)
        return Stub

    monkeypatch.setattr(cmd, "build_server", build)
    for _ in range(2):
        cmd.serve(lambda: None, "127.0.0.1", 5999, show=False)
    out = capsys.readouterr().out
    assert len(set(made)) == 2 and all(len(t) >= 32 for t in made)  # 24 random bytes each
    for token in made:
        assert f"serving http://localhost:5999/?token={token} (Ctrl-C stops)" in out
