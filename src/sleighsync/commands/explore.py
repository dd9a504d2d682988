"""``sleighsync explore``: serve the live explorer (a local web page) until Ctrl-C."""

from __future__ import annotations

import argparse
import errno
import logging
import socket
import sys

from ._common import add_system_options, system_from_args

DEFAULT_PORT = 5006  # Bokeh's and Panel's
LOOPBACK = ("127.0.0.1", "localhost", "::1")


def _port(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 0 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"must be in 0..65535 (0: any free port), got {v}")
    return v


def register(sub) -> None:
    """Add the ``explore`` subcommand (the live explorer) and its options to ``sub``, the subparsers
    of :func:`~sleighsync.cli.build_parser`; its ``func`` is :func:`run`."""
    p = sub.add_parser(
        "explore", help="a live explorer in the browser: drag dphi, watch the sleighs lock",
        description="Serve a web page (Panel/Bokeh) that simulates the system as you change "
                    "it: the animated scene, u(t), theta(t), the limit cycles, the platform, "
                    "the certified numbers, Floquet multipliers on demand and Fig. 5 for the "
                    "current parameters. Binds 127.0.0.1 unless --host is given and serves "
                    "only the printed address (it carries a token made for this launch); "
                    "stop it with Ctrl-C. The system options set the starting values. "
                    "Example: sleighsync explore --dphi pi --theta0 0.5 2.5",
    )
    # the explorer runs at the engine's default tolerances; options it would ignore are refused
    add_system_options(p, omit=("rtol", "atol", "method", "average_periods"))
    g = p.add_argument_group("server")
    g.add_argument("--port", type=_port, default=DEFAULT_PORT,
                   help=f"port to listen on (default {DEFAULT_PORT}; 0: any free port)")
    g.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1: this machine only; anything "
                        "else lets other machines in: whoever has the printed address, with "
                        "its token)")
    g.add_argument("--no-browser", action="store_true",
                   help="do not open a browser tab; print the address only")
    g.add_argument("--verbose", action="store_true",
                   help="log every update with its latency (change to page) on stderr")
    p.set_defaults(func=run)


def _check_port(host: str, port: int) -> int:
    """The port to listen on (a free one for 0); a port that cannot be listened on is refused
    with one line (before Panel is imported, which takes seconds)."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror:
        raise ValueError(f"--host {host!r}: not an address of this machine") from None
    family, _, _, _, addr = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(addr)
        except OSError as exc:
            why = "already in use" if exc.errno == errno.EADDRINUSE else (exc.strerror or exc)
            raise ValueError(f"--port {port}: cannot listen on {host}:{port} ({why})") from None
        return int(s.getsockname()[1])


def origins(host: str, port: int) -> list[str]:
    """The pages whose websocket the server accepts: this machine's loopback names, and for
    another --host also the names and addresses visitors from elsewhere reach it by."""
    hosts = {host, "localhost", "127.0.0.1"}
    if host not in LOOPBACK:
        hosts |= {socket.gethostname(), socket.getfqdn(), "*.*.*.*"}
    return sorted(f"{h}:{port}" for h in hosts)


def build_server(make_page, host: str, port: int, loop=None, token: str | None = None):
    """The Bokeh server of ``make_page()`` (one page per browser session) on ``host:port``,
    not started, on ``loop`` (default: the current IOLoop). Every request is checked first
    (:mod:`sleighsync.explore.guard`): a foreign Host, Origin or site, or without the launch
    ``token`` (if given), gets 403 and no session; the websocket also checks its Origin
    (Bokeh's ``websocket_origin``). A tab closed while its page is updated ends in no
    traceback (:func:`.guard.quiet_closed_tabs`)."""
    import panel as pn

    from ..explore import guard

    allowed = origins(host, port)
    server = pn.serve({"/": make_page}, port=port, address=host, show=False, start=False,
                      title="sleighsync explore", websocket_origin=allowed, verbose=False,
                      loop=loop)
    guard.install(server, allowed, token)
    guard.quiet_closed_tabs(server.io_loop.asyncio_loop)
    return server


def serve(make_page, host: str, port: int, show: bool) -> int:
    """Serve ``make_page()`` (one page per browser session) until Ctrl-C; the port used.

    The address printed (and opened) carries a launch token made for this launch, as
    Jupyter's does: a request without it, or without the cookie its first use sets, is
    refused, so neither another site's page nor another user of this machine can use the
    explorer without the address."""
    import secrets

    token = secrets.token_urlsafe(24)
    server = build_server(make_page, host, port, token=token)
    name = "localhost" if host in ("127.0.0.1", "::1") else host
    url = f"http://{name}:{server.port}/?token={token}"
    print(f"sleighsync explore: serving {url} (Ctrl-C stops)", flush=True)
    if show:
        from bokeh.util.browser import view

        server.io_loop.add_callback(view, url, new="tab")
    server.start()
    try:
        server.io_loop.start()  # Panel's SIGINT handler stops the loop
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    print("sleighsync explore: stopped", flush=True)
    return server.port


def run(args: argparse.Namespace) -> int:
    """Check the system and the address, then serve the explorer on ``--host``/``--port`` until
    Ctrl-C (warning on stderr for a host other than this machine's loopback); returns 0."""
    from ..explore.state import inputs_from_system  # no Panel: fast, and checks everything

    system = system_from_args(args)
    inputs = inputs_from_system(system, args.t_end)
    port = _check_port(args.host, args.port)  # a host that is no address is refused first
    if args.host not in LOOPBACK:
        print(f"sleighsync: warning: --host {args.host} lets other machines reach the explorer "
              "(anyone who has the printed address, its token, can make this machine "
              "compute; the connection is not encrypted)", file=sys.stderr, flush=True)
        # Bokeh logs its own warning for the wildcard origin this needs: ours said it once
        logging.getLogger("bokeh.server.util").setLevel(logging.ERROR)
    if args.verbose:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(asctime)s %(name)s: %(message)s"))
        logger = logging.getLogger("sleighsync.explore")
        logger.addHandler(handler)
        logger.setLevel(logging.INFO)

    def make_page():
        from ..explore.app import Explorer

        return Explorer(inputs)

    serve(make_page, args.host, port, show=not args.no_browser)
    return 0
