"""The explorer's inputs and computations without any user interface: validation of every
field, the bounds on work, the views' numbers, the equivalent command and sweep spec, and the
background work's generation counter."""

from __future__ import annotations

import json
import math
import threading

import numpy as np
import pytest

from sleighsync.cli import main
from sleighsync.explore import state as S
from sleighsync.explore.worker import Latest

BAD = [  # (field, text, what the one line must say)
    ("dphi", "pie", "`dphi` must be a finite number, got 'pie'"),
    ("dphi", "__import__('os')", "`dphi` must be a finite number"),  # parsed, not evaluated
    ("dphi", "inf", "`dphi` must be a finite number"),
    ("B", "1, 2, 3", "`B` takes one value or one per sleigh (2), got 3 values"),
    ("B", "nan", "`B` must be a finite number"),
    ("m", "0", "`m` must be a finite number > 0, got 0"),
    ("m", "1, -1", "`m[2]` must be a finite number > 0, got -1"),
    ("c", "-1", "`c` must be a finite number >= 0, got -1"),
    ("c_r", "x", "`c_r` must be a finite number >= 0, got 'x'"),
    ("beta", "0", "`beta` must be a finite number > 0, got 0"),
    ("Omega", "-2", "`Omega` must be a finite number > 0, got -2"),
    ("K", "-1", "`K` must be a finite number >= 0, got -1"),
    ("K", "0", "`Omega` must be given when K = 0"),  # with beta: a bad combination
    ("M", "0", "`M` must be a finite number > 0, got 0"),
    ("n_sleighs", "7", "`n_sleighs` must be an integer from 1 to 6, got '7'"),
    ("n_sleighs", "0", "`n_sleighs` must be an integer from 1 to 6"),
    ("theta0", "1, 2, 3", "`theta0` takes one value or one per sleigh (2), got 3 values"),
    ("theta0", "1, pie", "`theta0[2]` must be a finite number, got 'pie'"),
    ("model", "nope", "`model` must be one of consistent, as-printed"),
    ("t_end", "0", "`t_end` must be a finite number > 0, got 0"),
    ("t_end", "1e5", "`t_end` must be at most 5000 s in the explorer"),
    ("t_end", "3", "`t_end` must be at least one forcing period (6.283 s), got 3"),
]


@pytest.mark.parametrize("name,text,msg", BAD)
def test_every_field_refuses_bad_input_in_one_line(name, text, msg):
    with pytest.raises(ValueError) as exc:
        S.with_field(S.Inputs(), name, text)
    line = str(exc.value)
    assert msg in line and "\n" not in line


def test_fields_accept_pi_expressions_and_lists():
    i = S.with_field(S.Inputs(), "dphi", "3pi/4")
    assert i.dphi == pytest.approx(3 * math.pi / 4) and i.text("dphi") == "3pi/4"
    i = S.with_field(i, "B", "1, 0.8")
    assert i.B == (1.0, 0.8) and i.system().sleigh_values("B") == (1.0, 0.8)
    i = S.with_field(i, "n_sleighs", "3")  # the list no longer fits: its first value stays
    assert i.B == (1.0,) and i.theta0 == (0.5, 2.5, 4.5)
    i = S.with_field(i, "Omega", "2")
    assert i.freq_name == "Omega" and i.system().Omega == 2.0


def test_limits_of_the_fig5_panel():
    S.check_fig5(S.Inputs(), *S.FIG5_FINE)  # the defaults fit
    longest = S.MAX_FIG5_STEPS / (960 * S.estimate_steps(S.Inputs().system(), 1.0)[0])
    S.check_fig5(S.with_field(S.Inputs(), "t_end", f"{0.999 * longest}"), *S.FIG5_FINE)
    with pytest.raises(ValueError,
                       match=r"bound of 6,000,000 \(.*\); allowed: `t_end` <= 1.26e\+03 s"):
        S.check_fig5(S.with_field(S.Inputs(), "t_end", f"{1.001 * longest}"), *S.FIG5_FINE)
    with pytest.raises(ValueError, match="more than 1000; allowed: fewer"):
        S.check_fig5(S.Inputs(), 360, 20)
    with pytest.raises(ValueError, match="needs at least 2 sleighs"):
        S.check_fig5(S.with_field(S.Inputs(), "n_sleighs", "1"), *S.FIG5_COARSE)


def test_the_command_line_runs_the_same_system(capsys):
    """The page's `sleighsync simulate ...` gives the page's numbers, bit for bit."""
    i = S.Inputs()
    for name, text in (("dphi", "pi/2"), ("B", "1, 2/3"), ("K", "1.5"), ("t_end", "300"),
                       ("theta0", "pi/3, 2*pi/3")):  # values no short decimal writes exactly
        i = S.with_field(i, name, text)
    view = S.compute_run(i)
    cmd = S.cli_command(i)
    argv = [a.strip("'") for a in cmd.split()[2:]]
    assert main(["simulate", *argv, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["ubar"] == [view.row["ubar_1"], view.row["ubar_2"]]
    assert d["params"]["B"] == [1.0, 2 / 3] and d["params"]["K"] == 1.5
    assert d["theta0"] == [math.pi / 3, 2 * math.pi / 3]


def test_the_sweep_spec_is_the_fig5_panel():
    from sleighsync.sweep.spec import SweepSpec
    from sleighsync.sweep.tasks import Tasks

    i = S.with_field(S.Inputs(), "t_end", "200")
    f5 = S.compute_fig5(i, 6, 2)
    spec = SweepSpec.from_toml(f5.toml)
    assert spec.n_tasks == 12 and spec.system.t_end == 200.0
    tasks = Tasks(spec)
    assert [tasks.system(k).dphi for k in range(12)] == pytest.approx(list(f5.dphi))
    # the panel's points are those rows: ubar_1 - ubar_2 at dphi = 0 vanishes only for the
    # draws whose headings lock, and never exceeds the sleighs' speeds
    assert np.all(np.abs(f5.du[f5.ok]) < 0.2)
    assert np.all(np.abs(f5.dtheta[f5.ok]) <= math.pi)


def test_scene_draws_the_clip_geometry():
    from sleighsync.explore.scene import Scene

    view = S.compute_run(S.with_field(S.Inputs(), "t_end", "100"))
    scene = Scene()
    scene.show(view.scene, "consistent", 10.0)
    sh = scene.frame(7)
    ref = view.scene.shapes(7)
    assert sh.t == ref.t
    for i in range(2):
        assert scene.outlines.data["xs"][i] == pytest.approx(ref.sleighs[i].outline[:, 0])
        assert scene.parts.data["cx"][i] == pytest.approx(ref.sleighs[i].shaft[0, 0])
    assert scene.outlines.data["color"] == ["#d62728", "#1f77b4"]  # the clips' colours
    h = view.scene.view_half
    assert scene.x_range.end - scene.x_range.start == pytest.approx(2 * h)
    # the headings drawn are the trajectory's at the frame time
    th = float(np.interp(ref.t, view.t, view.theta[:, 0]))
    e1 = ref.sleighs[0].shaft[1] - ref.sleighs[0].shaft[0]
    assert math.atan2(e1[1], e1[0]) == pytest.approx(math.remainder(th, 2 * math.pi), abs=1e-3)


def test_recentring_keeps_the_motion_relative_to_the_platform():
    i = S.with_field(S.with_field(S.Inputs(), "dphi", "0"), "t_end", "200")
    a, b = (S.compute_run(i, recentre=r, gain=1.0) for r in (True, False))
    sa, sb = a.scene.shapes(50), b.scene.shapes(50)
    da = sa.sleighs[0].shaft[0] - sa.sleighs[1].shaft[0]
    db = sb.sleighs[0].shaft[0] - sb.sleighs[1].shaft[0]
    assert np.hypot(*da) < np.hypot(*db)  # drifting apart at dphi = 0, brought together
    # each sleigh's displacement over the window is the same either way
    for k in range(2):
        moved_a = a.scene.shapes(50).sleighs[k].shaft[0] - a.scene.shapes(0).sleighs[k].shaft[0]
        moved_b = b.scene.shapes(50).sleighs[k].shaft[0] - b.scene.shapes(0).sleighs[k].shaft[0]
        assert moved_a == pytest.approx(moved_b, abs=1e-9)


# ---------------------------------------------------------------------------------------------
def test_latest_drops_stale_results_and_skips_superseded_jobs():
    applied, ran = [], []
    gate, started = threading.Event(), threading.Event()
    w = Latest("test")

    def job(k, wait=False):
        def run():
            ran.append(k)
            if wait:
                started.set()
                gate.wait(5)
            return k
        return run

    w.submit(job(1, wait=True), applied.append, pytest.fail)  # running, will be stale
    assert started.wait(5)  # job 1 runs before the next two are submitted
    w.submit(job(2), applied.append, pytest.fail)  # waits behind 1, superseded by 3
    w.submit(job(3), applied.append, pytest.fail)
    gate.set()
    assert w.wait(5)
    assert applied == [3] and ran == [1, 3]
    errors = []
    w.submit(lambda: 1 / 0, applied.append, errors.append)
    assert w.wait(5) and isinstance(errors[0], ZeroDivisionError)
    w.shutdown()


def test_a_stoppable_job_stops_when_a_newer_one_comes():
    applied, seen = [], []
    started, go_on = threading.Event(), threading.Event()
    w = Latest("test")

    def slow(stale):
        started.set()
        go_on.wait(5)
        seen.append(stale())
        if stale():
            raise S.Superseded("stopped")
        return "old"

    w.submit(slow, applied.append, pytest.fail, stoppable=True)
    assert started.wait(5)
    w.submit(lambda stale: (seen.append(stale()), "new")[1], applied.append, pytest.fail,
             stoppable=True)
    go_on.set()
    assert w.wait(5)
    assert applied == ["new"] and seen == [True, False]  # the old job saw it was stale
    w.shutdown()


def test_the_fig5_panel_stops_after_the_chunk_it_is_in():
    calls = []

    def stale():  # stale from the second check on: after the first chunk
        calls.append(1)
        return len(calls) > 1

    i = S.with_field(S.Inputs(), "t_end", "200")
    with pytest.raises(S.Superseded, match=r"after (\d+) of 144 runs") as e:
        S.compute_fig5(i, *S.FIG5_COARSE, threads=1, stale=stale)
    done = int(e.value.args[0].split("after ")[1].split(" of")[0])
    assert 0 < done < 144  # what ran is one chunk, not the panel
    view = S.compute_fig5(i, *S.FIG5_COARSE, threads=1, stale=lambda: False)
    assert len(view.du) == 144
