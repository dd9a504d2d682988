"""The explorer's page without a browser (its controls, views and callbacks, in-process) and
the `sleighsync explore` command line."""

from __future__ import annotations

import logging
import math
import os
import signal
import socket
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from test_explore_state import BAD

from sleighsync.cli import main
from sleighsync.explore import state as S

log = logging.getLogger(__name__)
ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_app_controls_refuse_bad_values_and_keep_the_last_result():
    pn = pytest.importorskip("panel")
    from sleighsync.explore.app import Explorer

    base = S.with_field(S.Inputs(), "t_end", "300")  # every change also recomputes Fig. 5
    app = Explorer(base)
    assert app.wait(120)
    good = app.view
    assert good.relation == "aligned" and "aligned" in app.readout.object
    widgets = {**app.fields}
    for name, text, msg in BAD:
        if name in ("beta", "Omega"):
            app.freq_kind.value = name  # itself a good change
            app.wait(60)
            good = app.view
            widget = app.fields["freq"]
        elif name in ("n_sleighs", "model"):
            continue  # bounded widgets: an IntSlider (1..6) and a Select; checked below
        else:
            widget = widgets[name]
        widget.value = text
        app.wait(60)
        shown = [m for m in app.errors.values() if msg in m]
        assert len(shown) == 1, (name, text, app.errors)
        assert "\n" not in shown[0] and "Traceback" not in app.error.object
        assert app.view is good  # the last good result stays
        widget.value = "1" if name in ("beta", "Omega") else base.text(name)
        app.freq_kind.value = "beta"  # K = 0 is fine with Omega given: back to beta
        app.wait(60)
        assert not app.errors, app.errors
        good = app.view
    # the bounded widgets (an IntSlider 1..6, a Select): what a crafted message could send
    for name, bad, ok, msg in (("n_sleighs", 7, 2, "`n_sleighs` must be an integer from 1 to"),
                               ("model", "nope", "consistent", "`model` must be one of")):
        widget = getattr(app, name)
        try:
            widget.value = bad
        except ValueError:  # the widget itself refuses it
            continue
        app.wait(60)
        assert [m for m in app.errors.values() if msg in m] and app.view is good
        widget.value = ok
        app.wait(60)
        assert not app.errors
        good = app.view
    # a good change: dphi 0 -> pi takes the headings from opposed to aligned
    for text, relation in (("0", "opposed"), ("pi", "aligned")):
        app.fields["dphi"].value = text
        assert app.wait(60)
        assert app.view.relation == relation
        assert f'data-relation="{relation}"' in app.readout.object
    log.info("update latency (server, change to page), dphi changes: %s ms",
             ", ".join(f"{1e3 * t:.0f}" for t in app.latency["run"][-2:]))
    log.info("Fig. 5 panel refresh latencies: %s s",
             ", ".join(f"{t:.2f}" for t in app.latency["fig5"]))
    app.close()
    assert isinstance(pn.panel(app).get_root(), object)  # renders to a Bokeh model


def test_app_accepts_a_refused_field_once_it_fits():
    pytest.importorskip("panel")
    from sleighsync.explore.app import Explorer

    app = Explorer(S.with_field(S.Inputs(), "t_end", "100"))
    assert app.wait(120)
    app.fields["B"].value = "1, 0.8, 1.2"  # three values for two sleighs
    assert app.wait(60) and "`B` takes one value or one per sleigh (2)" in app.error.object
    app.n_sleighs.value = 3  # now they fit: accepted without retyping
    assert app.wait(60) and not app.errors and app.error.object == ""
    assert app.view.system.sleigh_values("B") == (1.0, 0.8, 1.2)
    app.close()


@pytest.mark.slow  # an orbit and a Fig. 5 panel: full suite only
def test_app_orbit_on_demand_and_fig5_tap():
    pytest.importorskip("panel")
    from sleighsync.explore.app import Explorer

    app = Explorer(S.with_field(S.Inputs(), "t_end", "300"))
    assert app.wait(120)
    app._on_orbit(None)
    assert app.orbit_busy.value  # busy while it shoots
    assert app.wait(120)
    assert not app.orbit_busy.value and app.orbit_view.converged
    assert 0 < app.orbit_view.max_modulus < 1 and "stable" in app.orbit_readout.object
    app._on_tap("indices", [], [0])  # the first point of Fig. 5: dphi = 0
    assert app.wait(60)
    assert app.inputs.dphi == 0.0 and app.view.relation in ("opposed", "other", "aligned")
    assert app.orbit_view is None  # the orbit belonged to the old parameters
    app.close()


def test_explorer_front_door_for_notebooks():
    pytest.importorskip("panel")
    import sleighsync

    app = sleighsync.explorer(dphi="pi/2", K=2, t_end=200)
    assert app.inputs.dphi == pytest.approx(math.pi / 2) and app.inputs.K == 2.0
    assert app.wait(120) and app.view.system.platform.K == 2.0
    assert app.__panel__() is app._layout
    app.close()


@pytest.mark.slow
def test_explorer_renders_in_a_jupyter_kernel(tmp_path):
    """The notebook front door in a real kernel: the cell's output is the page (HTML with
    Bokeh's document), the run's result arrives, and close() stops the background work."""
    pytest.importorskip("panel")
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell('import sleighsync\n'
                                          'app = sleighsync.explorer(dphi="pi", t_end=200)\n'
                                          'app'),
                nbformat.v4.new_code_cell("assert app.wait(120)\n"
                                          "print(app.view.row['heading_difference'])\n"
                                          "app.close()")]
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    shown = nb.cells[0].outputs
    assert not [o for o in shown if o.output_type == "error"]
    mimes = {m for o in shown for m in o.get("data", {})}
    assert mimes & {"text/html", "application/vnd.holoviews_exec.v0+json"}, mimes
    printed = "".join(o.get("text", "") for o in nb.cells[1].outputs)
    assert abs(float(printed)) < 1e-6  # at dphi = pi the headings align


def test_import_sleighsync_does_not_import_panel():
    code = "import sys, sleighsync; print('panel' in sys.modules, 'bokeh' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=dict(os.environ, PYTHONPATH=str(ROOT / "src")), check=True)
    assert out.stdout.split() == ["False", "False"]


# ---------------------------------------------------------------------------------------------
def test_explore_help(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["explore", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for flag in ("--port", "--host", "--no-browser", "--dphi", "--model", "--t-end"):
        assert flag in out


@pytest.mark.parametrize("args,msg", [
    (["--port", "70000"], "--port: must be in 0..65535"),
    (["--port", "abc"], "--port: not an integer: 'abc'"),
    (["--n-sleighs", "7"], "--n-sleighs must be at most 6 in the explorer, got 7"),
    (["--param", "K=-1"], "`K` must be a finite number >= 0"),
    (["--t-end", "1e5"], "--t-end must be at most 5000 s"),  # named as typed
    (["--t-end", "5000", "--param", "beta=1e5"],  # each within bounds; together 3e8 steps
     "a run (--t-end 5000 s) needs about 3.2e+08 integrator steps, more than the explorer's "
     "bound of 1,000,000"),
    (["--n-sleighs", "3", "--param", "phi=0,1,3"], "the explorer sets phi = (0, dphi, 2 dphi"),
    (["--rtol", "1e-9"], "unrecognized arguments: --rtol"),
])
def test_explore_refuses_bad_options(args, msg, capsys, monkeypatch):
    from sleighsync.commands import explore

    def serve(*a, **k):
        raise AssertionError(f"{args} should have been refused, not served")

    monkeypatch.setattr(explore, "serve", serve)
    assert main(["explore", "--no-browser", *args]) == 2
    err = capsys.readouterr().err
    assert msg in err and err.count("\n") == 1 and "Traceback" not in err


def test_explore_refuses_a_port_in_use(capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["explore", "--no-browser", "--port", str(port)]) == 2
    err = capsys.readouterr().err
    assert f"--port {port}: cannot listen on 127.0.0.1:{port} (already in use)" in err
    assert err.count("\n") == 1


def test_explore_host_warns(monkeypatch, capsys):
    """Any --host but this machine's loopback prints a warning (not served here: the test
    replaces the server, so nothing listens beyond 127.0.0.1)."""
    from sleighsync.commands import explore

    calls = []
    monkeypatch.setattr(explore, "_check_port", lambda host, port: port)
    monkeypatch.setattr(explore, "serve", lambda *a, **k: calls.append((a, k)))
    assert main(["explore", "--host", "0.0.0.0", "--port", "5999", "--no-browser"]) == 0
    err = capsys.readouterr().err
    assert "warning: --host 0.0.0.0 lets other machines reach the explorer" in err
    assert calls[0][0][1:] == ("0.0.0.0", 5999) and calls[0][1] == {"show": False}
    assert main(["explore", "--port", "5999", "--no-browser"]) == 0
    assert "warning" not in capsys.readouterr().err
    assert calls[1][0][1:] == ("127.0.0.1", 5999)


def test_websocket_origins():
    from sleighsync.commands.explore import origins

    assert origins("127.0.0.1", 5006) == ["127.0.0.1:5006", "localhost:5006"]
    remote = origins("0.0.0.0", 5006)
    assert "*.*.*.*:5006" in remote and f"{socket.gethostname()}:5006" in remote


@pytest.mark.slow
def test_explore_serves_and_stops_on_ctrl_c():
    pytest.importorskip("panel")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "sleighsync", "explore", "--no-browser",
                             "--port", str(port)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONPATH=str(ROOT / "src")))
    try:
        line = proc.stdout.readline()
        assert f"serving http://localhost:{port}/?token=" in line
        token = line.split("?token=")[1].split()[0]
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/?token={token}", timeout=60) as r:
            page = r.read().decode()
        assert r.status == 200 and "bokeh" in page
        with pytest.raises(urllib.error.HTTPError) as refused:  # the address without its token
            urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=60)
        assert refused.value.code == 403
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0 and "stopped" in out and "Traceback" not in err
