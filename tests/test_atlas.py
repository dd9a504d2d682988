"""The stability atlas: boundaries over (dphi, a second parameter), the boundary curves, the
brute-force overlay, and their checks against independent computations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sleighsync import build_system, run_ensemble
from sleighsync.engine.variational import reduced_index
from sleighsync.stability.atlas import (
    CLASSES,
    atlas,
    class_code,
    classify_run,
    grid_values,
    parse_range,
)
from sleighsync.stability.floquet import find_orbit


def test_parse_range_and_its_refusals():
    name, v = parse_range("beta=0.5:3:26")
    assert name == "beta" and len(v) == 26 and v[0] == 0.5 and v[-1] == 3.0
    assert np.allclose(np.diff(v), 0.1)
    for bad, words in (("beta", "NAME=START:STOP:NUM"), ("beta=1:2", "START:STOP:NUM"),
                       ("beta=a:2:3", "numbers"), ("beta=1:2:x", "integer"),
                       ("beta=2:1:3", "empty"), ("beta=1:2:0", ">= 2"),
                       ("beta=1:2:1", ">= 2"), ("beta=1:1:3", "empty"),
                       ("beta=1:inf:3", "numbers")):
        with pytest.raises(ValueError, match=words):
            parse_range(bad)
    assert list(grid_values(1.0, 1.0, 1)) == [1.0]


def test_class_codes():
    assert CLASSES[class_code(set())] == "none"
    assert CLASSES[class_code({"drifting", "opposed"})] == "opposed+drifting"
    assert len({class_code(s) for s in ({"opposed"}, {"aligned"}, {"drifting"},
                                        {"opposed", "aligned"})}) == 4


def test_atlas_refuses_before_running():
    s = build_system()
    with pytest.raises(ValueError, match="other than dphi"):
        atlas(s, "dphi", [1.0])
    with pytest.raises(ValueError, match="unknown|allowed"):
        atlas(s, "nope", [1.0])
    with pytest.raises(ValueError, match="empty"):
        atlas(s, "beta", [])
    with pytest.raises(ValueError, match="overlay_draws"):
        atlas(s, "beta", [1.0], overlay_draws=-1)
    with pytest.raises(ValueError, match="do not interact"):
        atlas(build_system(model="fixed", n_sleighs=2), "B", [1.0])
    with pytest.raises(ValueError, match="workers"):
        atlas(s, "beta", [1.0], workers=0)


# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def two_betas():
    """The consistent set's atlas at beta = 0.8 and 1.5, with its curves and a small overlay."""
    return atlas(build_system(), "beta", [0.8, 1.5], overlay_draws=6, overlay_n_dphi=36,
                 workers=2)


def _opposed_state(beta: float, dphi: float) -> np.ndarray:
    o = find_orbit(build_system(beta=beta, dphi=dphi, theta0=[0.5, 0.5 + math.pi]),
                   guess_time=3000.0)
    assert o.converged and o.stable and o.regime == "opposed"
    full = np.zeros(4 + 5 * 2)
    full[reduced_index(2)] = o.state
    return full


def _long_run_class(beta: float, dphi: float, full: np.ndarray) -> str:
    """Where a long run from (near) the opposed orbit ends: run until steady."""
    kw = {"beta": beta, "dphi": dphi, "theta0": [full[6], full[11] + 1e-3],
          "u0": [full[4], full[9]], "omega0": [full[5], full[10]], "X0": full[0],
          "Y0": full[1], "Xdot0": full[2], "Ydot0": full[3]}
    res = run_ensemble([build_system(**kw)], steady=True, t_max=200_000.0, errors="ignore")
    return classify_run(res.row(0))


@pytest.mark.slow
@pytest.mark.parametrize("beta", [0.8, 1.5])
def test_opposed_boundary_agrees_with_bisection_on_long_runs(two_betas, beta):
    """The first opposed boundary of each row against a bisection in dphi with no
    continuation at all: long runs from the opposed orbit stay opposed on one side and leave
    it on the other; the bisected point lies within 0.02 rad of the atlas's boundary."""
    b = two_betas.boundaries
    row = b[(b["value"] == beta) & (b["regime"] == "opposed")].sort_values("dphi").iloc[0]
    d0 = float(row["dphi"])
    sgn = -1.0 if row["stable_side"] == "below" else 1.0  # towards the stable side
    full = _opposed_state(beta, d0 + sgn * 0.15)
    lo, hi = d0 + sgn * 0.1, d0 - sgn * 0.1  # lo stable, hi not
    assert _long_run_class(beta, lo, full) == "opposed"
    assert _long_run_class(beta, hi, full) != "opposed"
    while abs(hi - lo) > 0.007:
        mid = 0.5 * (lo + hi)
        if _long_run_class(beta, mid, full) == "opposed":
            lo = mid
        else:
            hi = mid
    assert abs(0.5 * (lo + hi) - d0) < 0.02, (0.5 * (lo + hi), d0)


@pytest.mark.slow
def test_boundary_curves_pass_through_every_rows_boundaries(two_betas):
    """Each pitchfork curve, traced through |mu| - 1 = 0 from a seed in one row, lands on the
    other row at one of that row's located boundaries (to 1e-6 rad), and every located
    pitchfork of a stability change lies on a curve."""
    c = two_betas.curves
    assert c is not None and len(c)
    on = c[c["on_grid"] & (c["value"] != c.groupby("curve")["value"].transform("first"))]
    on = on[np.isin(on["value"], two_betas.values)]
    assert len(on) and np.nanmax(on["grid_error"]) < 1e-6
    assert on["grid_error"].notna().all()
    b = two_betas.boundaries
    pf = b[b["kind"].str.startswith("pitchfork")]
    for r in pf.itertuples():
        near = c[(c["regime"] == r.regime) & np.isclose(c["value"], r.value)]
        assert len(near) and np.min(np.abs(near["dphi"] - r.dphi)) < 1e-6, r


@pytest.mark.slow
def test_every_boundary_agrees_with_the_brute_force_overlay(two_betas):
    """Random initial headings, run until steady: no judged cell reaches a state the
    continuation calls unstable there, every state is lost within one overlay grid step of
    its boundary, and every boundary away from another stable state is also seen appearing
    within one step."""
    ag = two_betas.agreement()
    assert ag["cells_judged"] > 30 and ag["cells_disagreeing"] == 0, ag["disagreements"]
    t = ag["boundaries"]
    assert len(t) == len(two_betas.boundaries)
    assert (t["loss_steps"] <= 1).all(), t
    assert t[~t["bistable"]]["agrees"].all(), t


@pytest.mark.slow
def test_the_atlas_figure_draws_what_was_computed(two_betas, tmp_path):
    """plot_atlas draws on the given axes and leaves the backend alone; every cell of the map
    is the colour of the regimes stable there; at beta = 0.8, dphi = 0.2 opposed and aligned
    coexist (bistable), at beta = 1.5, dphi = pi only the aligned state is stable; every traced
    curve and the overlay are drawn."""
    import matplotlib
    import matplotlib.pyplot as plt

    from sleighsync.stability.plots import GROUPS, group_of, plot_atlas

    backend = matplotlib.get_backend()
    fig, ax = plt.subplots()
    try:
        assert plot_atlas(two_betas, ax=ax, n_dphi=360) is fig
        mesh = ax.collections[0]
        arr = np.asarray(mesh.get_array()).reshape(2, 360)
        d = (np.arange(360) + 0.5) * (2 * math.pi / 360)
        for i, v in enumerate(two_betas.values):
            assert [GROUPS[int(g)] for g in arr[i]] == \
                [group_of(two_betas.stable_at(v, x)) for x in d]
        assert two_betas.stable_at(0.8, 0.2) == {"opposed", "aligned"}
        assert GROUPS[int(arr[0, int(0.2 / (2 * math.pi / 360))])] == "bistable"
        assert GROUPS[int(arr[1, 180])] == "aligned only"
        assert len(ax.lines) >= 2 * two_betas.curves["curve"].nunique()
        # the map, the overlay markers, and one marker set per kind of non-periodic cell
        from sleighsync.stability.atlas import nonperiodic_cells

        kinds = len(set(nonperiodic_cells(two_betas).ravel().tolist()) - {-1})
        assert len(ax.collections) == 2 + kinds
    finally:
        plt.close(fig)
    own = plot_atlas(two_betas, tmp_path / "atlas.png")
    assert (tmp_path / "atlas.png").stat().st_size > 10_000 and own.axes
    assert matplotlib.get_backend() == backend


# --- the command --------------------------------------------------------------------------
@pytest.mark.parametrize("argv,words", [
    (["--vary", "nope=0.5:3:3"], "unknown parameter"),
    (["--vary", "theta0=0:1:3"], "initial value"),
    (["--vary", "dOmega=0:0.1:3"], "periodic forcing"),
    (["--vary", "dphi=0:1:3"], "first axis"),
    (["--vary", "beta=3:0.5:3"], "empty"),
    (["--vary", "beta=1:1:3"], "empty"),
    (["--vary", "beta=0.5:3:1"], ">= 2"),
    (["--vary", "beta=0.5:3:0"], ">= 2"),
    (["--vary", "beta=0.5:3"], "START:STOP:NUM"),
    (["--vary", "beta"], "NAME=START:STOP:NUM"),
    (["--vary", "beta=x:3:4"], "numbers"),
    (["--vary", "beta=-1:3:4"], "beta"),
    (["--vary", "B[3]=0.5:1:2"], "B_3"),  # the one spelling, B[3] read the same
    (["--vary", "beta=0.5:3:4", "--output", "a.txt"], "--output"),
    (["--vary", "beta=0.5:3:4", "--plot", "a.txt"], "--plot"),
    (["--vary", "beta=0.5:3:4", "--step", "0"], "--step"),
    (["--vary", "beta=0.5:3:4", "--workers", "0"], "--workers"),
    (["--vary", "beta=0.5:3:4", "--overlay-draws", "-1"], "--overlay-draws"),
    (["--vary", "beta=0.5:3:4", "--lyapunov-t-end", "-1"], "--lyapunov-t-end"),
    (["--vary", "beta=0.5:3:4", "--lyapunov-t-end", "10"], "forcing periods"),
    (["--vary", "beta=0.5:3:4", "--lyapunov-t-end", "1e12"], "--lyapunov-t-end"),
    (["--vary", "phi[2]=0:0.5:2"], "phases"),
    (["--vary", "beta=0.5:3:4", "--output", ""], "empty path"),
    (["--vary", "beta=0.5:3:4", "--plot", " "], "empty path"),
    (["--vary", "beta=0.5:3:4", "--n-sleighs", "1"], "two sleighs"),
    (["--vary", "B=0.8:1:2", "--model", "fixed", "--n-sleighs", "2"], "--model fixed"),
    (["--vary", "beta=0.8:1:2", "--param", "dOmega=0,0.1"], "periodic forcing"),
    (["--vary", "beta=0.5:3:4", "--dphi", "1"], "unrecognized arguments"),
    (["--vary", "beta=0.5:3:100000", "--max-tasks", "1000"], "1,000"),
    ([], "--vary"),
])
def test_atlas_cli_refuses(argv, words, capsys):
    from sleighsync.cli import main

    assert main(["atlas", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err, err


@pytest.mark.slow
def test_atlas_json_at_beta_1_equals_continue(capsys, tmp_path):
    """`atlas --json` gives every boundary with its value, dphi, kind and heading relation
    (and the fields of `continue --json`); the row at beta = 1 holds the same boundaries as
    `sleighsync continue` at beta = 1, each to 1e-4 rad. The netCDF file holds the same
    boundaries and a map whose cells at beta = 1 are stable where the intervals say."""
    import json

    import xarray as xr

    from sleighsync.cli import main

    nc = tmp_path / "atlas.nc"
    assert main(["atlas", "--vary", "beta=1:1.2:2", "--json", "--overlay-draws", "0",
                 "--no-curves", "--workers", "2", "--output", str(nc)]) == 0
    out = json.loads(capsys.readouterr().out)
    with xr.open_dataset(nc) as ds:
        assert np.allclose(np.sort(ds["boundary_dphi"].values),
                           np.sort([r["dphi"] for r in out["boundaries"]]))
        row = ds["stable_opposed"].sel(beta=1.0).values
        d = ds["dphi"].values
        assert row[d < 0.88].all() and not row[(d > 0.89) & (d < 5.39)].any()
    assert out["parameter"] == "beta" and out["values"] == [1.0, 1.2]
    b = out["boundaries"]
    assert main(["continue", "--json"]) == 0
    cont = json.loads(capsys.readouterr().out)["boundaries"]
    assert len(cont) >= 4
    for key in set(cont[0]) | {"value", "dphi", "kind", "heading_relation"}:
        assert all(key in r for r in b), key
    at1 = [r for r in b if r["value"] == 1.0]
    assert len(at1) == len(cont)
    for c in cont:
        same = [r for r in at1 if r["regime"] == c["regime"] and r["kind"] == c["kind"]]
        assert min(abs(r["dphi"] - c["dphi"]) for r in same) < 1e-4, c
    assert {r["regime"] for r in out["intervals"]} == {"opposed", "aligned", "drifting"}


@pytest.mark.slow
def test_atlas_csv_is_the_boundary_table(tmp_path, capsys):
    import pandas as pd

    from sleighsync.cli import main

    out = tmp_path / "atlas.csv"
    assert main(["atlas", "--vary", "beta=1.5:2:2", "--overlay-draws", "0", "--no-curves",
                 "--output", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    t = pd.read_csv(out)
    assert {"value", "dphi", "kind", "heading_relation", "regime"} <= set(t.columns)
    assert sorted(t["value"].unique()) == [1.5, 2.0]
    # the opposed boundary at beta = 1.5 (the table in docs/stability.md) and its printout
    opp = t[(t["value"] == 1.5) & (t["regime"] == "opposed")]["dphi"]
    assert np.min(np.abs(opp - 1.600174)) < 1e-5
    assert "1.60017" in printed


# --- what is not periodic -----------------------------------------------------------------
@pytest.fixture(scope="module")
def printed_beta2():
    """The as-printed set at beta = 1.9 and 2, where most of the circle has no stable periodic
    orbit (docs/stability.md): a small overlay, 3000 s runs, Lyapunov exponents of the rest."""
    return atlas(build_system(model="as-printed"), "beta", [1.9, 2.0], overlay_draws=2,
                 overlay_n_dphi=8, overlay_t_max=3000.0)


@pytest.mark.slow
def test_the_atlas_marks_quasi_periodic_motion_where_no_orbit_is_stable(printed_beta2):
    """Exactly the overlay runs that ended without a certificate are examined. Their runs are
    quasi-periodic (reduced exponent 0 within its error, a rotation number) in every cell where
    the continuation has no stable periodic orbit, and never in a cell inside a stable band;
    examined runs beside a stable orbit are 'periodic' (a slow decay). Independently of the
    exponent: a quasi-periodic run continued 3000 s more with the ensemble engine still has no
    certificate, and its window-mean speed keeps moving."""
    from sleighsync.stability.atlas import LYAPUNOV_CLASSES, nonperiodic_cells

    at = printed_beta2
    ov = at.overlay
    lc = ov["lyapunov_class"].values
    conv = ov["converged"].values.astype(bool)
    assert ((lc >= 0) == ~conv).all()  # no run failed here; every unconverged one examined
    assert np.isnan(ov["lyapunov_reduced"].values[conv]).all()
    cells = nonperiodic_cells(at)
    dphi = ov["dphi"].values
    qp = LYAPUNOV_CLASSES.index("quasi-periodic")
    for i, v in enumerate(at.values):
        for j, d in enumerate(dphi):
            stable = at.stable_at(v, d)
            if not stable:
                assert cells[i, j] == 1, (v, d)  # quasi-periodic
                assert (lc[i, j] == qp).any()
            else:
                assert cells[i, j] == -1, (v, d, stable)
                assert set(lc[i, j][lc[i, j] >= 0].tolist()) <= \
                    {LYAPUNOV_CLASSES.index("periodic")}
    q = lc == qp
    # a second criterion than the exponent: no quasi-periodic run's rotation-invariant state
    # comes back within 12 forcing periods, while every converged-looking periodic one does
    assert (ov["period_multiple"].values[q] == 0).all()
    per = lc == LYAPUNOV_CLASSES.index("periodic")
    assert (ov["period_multiple"].values[per] >= 1).all()
    assert np.isfinite(ov["rotation_number"].values[q]).all()
    s = at.agreement()
    assert s["nonperiodic_cells"]["quasi-periodic"] == \
        s["nonperiodic_cells_without_stable_orbit"]["quasi-periodic"] > 0
    assert s["nonperiodic_cells_beside_stable_orbit"] == 0
    assert s["nonperiodic_runs"]["chaotic"] == 0
    assert s["unconverged_runs"] == s["examined_runs"] == int((~conv).sum())
    # the second way: longer runs of the engine from the same headings still do not settle
    i, j, k = (int(x[0]) for x in np.nonzero(q))
    base = build_system(model="as-printed", beta=float(at.values[i]), dphi=float(dphi[j]),
                        theta0=[float(ov["theta0_1"][k]), float(ov["theta0_2"][k])])
    r1 = run_ensemble([base], 3000.0).row(0)
    r2 = run_ensemble([base], 6000.0).row(0)
    assert not r1["converged"] and not r2["converged"]
    assert abs(r2["ubar_1"] - r1["ubar_1"]) > 1e-6


def _missing(v):
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else v


@pytest.mark.slow
def test_an_atlas_file_reads_back_whole(printed_beta2, tmp_path):
    """Atlas.save / load_atlas: the tables, the map, the overlay with its exponents, the system
    and the checks come back equal; a file that is not an atlas is refused by name."""
    import xarray as xr

    from sleighsync.stability.atlas import load_atlas
    from sleighsync.stability.plots import plot_atlas

    at = printed_beta2
    # awkward cells: a flag column with a missing value, a list column, text with None and an
    # empty string; an empty table
    at.boundaries = at.boundaries.assign(
        flag=[True, None] + [False] * (len(at.boundaries) - 2),
        pair=[[1, 2]] * len(at.boundaries),
        note=[None, ""] + ["x"] * (len(at.boundaries) - 2))
    at.curves = at.curves.iloc[:0]
    back = load_atlas(at.save(str(tmp_path / "a.nc")))
    assert list(back.boundaries["flag"][:3]) == [True, None, False]
    assert list(back.boundaries["pair"][:1]) == [[1, 2]]
    assert list(back.boundaries["note"][:3]) == [None, "", "x"]
    assert back.system == at.system and back.parameter == "beta"
    assert np.array_equal(back.values, at.values)
    for name in ("boundaries", "intervals", "curves", "branches"):
        x, y = getattr(at, name), getattr(back, name)
        assert list(x.columns) == list(y.columns) and len(x) == len(y)
        for c in x.columns:
            if x[c].dtype.kind in "fcib":
                assert np.array_equal(x[c].to_numpy(float), y[c].to_numpy(float),
                                      equal_nan=True), (name, c)
            else:  # a missing value may be None or NaN in a pandas object column
                assert [_missing(v) for v in x[c]] == [_missing(v) for v in y[c]], (name, c)
    d = np.linspace(0, 2 * math.pi, 97)
    assert np.array_equal(back.class_map(d), at.class_map(d))
    assert back.overlay.equals(at.overlay)
    a, b = at.agreement(), back.agreement()
    assert {k: v for k, v in a.items() if k != "boundaries"} == \
        {k: v for k, v in b.items() if k != "boundaries"}
    fig = plot_atlas(back)
    assert fig.axes
    other = tmp_path / "other.nc"
    xr.Dataset({"x": ("t", [1.0])}).to_netcdf(other, engine="h5netcdf")
    with pytest.raises(ValueError, match="not a sleighsync atlas"):
        load_atlas(str(other))
    (tmp_path / "junk.nc").write_bytes(b"not netcdf")
    with pytest.raises(ValueError, match="junk.nc"):
        load_atlas(str(tmp_path / "junk.nc"))
    with pytest.raises(ValueError, match="no such file"):
        load_atlas(str(tmp_path / "missing.nc"))
    # a file edited after it was written, or with flipped bytes, is refused, never returned
    good = tmp_path / "a.nc"
    with xr.open_dataset(good, engine="h5netcdf") as f:
        ds = f.load()
    for edit in (lambda d: d.drop_vars("interval_regime"),
                 lambda d: d.assign_attrs(system_M=2.0),
                 lambda d: d.assign(boundary_dphi=d["boundary_dphi"] + 1e-12)):
        edited = tmp_path / "edited.nc"
        edit(ds).to_netcdf(edited, engine="h5netcdf")
        with pytest.raises(ValueError, match="checksum"):
            load_atlas(str(edited))
    raw = bytearray(good.read_bytes())
    rng = np.random.default_rng(7)
    refused = 0
    for _ in range(12):
        bad = bytearray(raw)
        at_ = int(rng.integers(len(bad) // 4, len(bad) - 8))
        for k in range(8):
            bad[at_ + k] ^= 0xA5
        (tmp_path / "flipped.nc").write_bytes(bytes(bad))
        try:
            load_atlas(str(tmp_path / "flipped.nc"))
        except ValueError as exc:
            assert "flipped.nc" in str(exc)
            refused += 1
        # a load that succeeds read bytes no variable uses (padding): the data is intact
    assert refused >= 6


def test_lyapunov_of_rows_in_two_processes_equals_one():
    """The rows' exponents do not depend on how many processes compute them (to the bit)."""
    from sleighsync.stability.lyapunov import lyapunov_of_rows

    systems = [build_system(model="as-printed", beta=2.0, dphi=d) for d in (0.5, 2.5, 3.0)]
    res = run_ensemble(systems, 600.0)
    rows = [0, 1, 2]
    one = lyapunov_of_rows(res, rows, t_end=400.0)
    two = lyapunov_of_rows(res, rows, t_end=400.0, workers=2)
    assert one.equals(two)
    with pytest.raises(ValueError, match="workers"):
        lyapunov_of_rows(res, rows, workers=0)
    with pytest.raises(ValueError, match="row indices"):
        lyapunov_of_rows(res, [-1])
    for rows_ in ([0.5], [True], "12", 1):
        with pytest.raises(TypeError, match="rows"):
            lyapunov_of_rows(res, rows_)
    with pytest.raises(TypeError, match="progress"):
        lyapunov_of_rows(res, [0], progress=5)


@pytest.mark.slow
def test_a_period_3_orbit_is_found_as_a_subharmonic():
    """As printed, beta = 2.2, dphi = 2.27: the continuation has no stable T-periodic orbit
    there, and the runs settle (reduced exponent < 0) on an orbit that repeats only every third
    forcing period. lyapunov_of_rows after a 20,000 s run says period 3; the engine's own
    stroboscopic samples (a sampled run, no variational field) repeat after 3 periods to 1e-7
    and not after 1 or 2."""
    from sleighsync import simulate
    from sleighsync.stability.lyapunov import lyapunov_of_rows

    s = build_system(model="as-printed", beta=2.2, dphi=2.2689280275926285,
                     theta0=[5.28, 4.09])
    res = run_ensemble([s], steady=True, t_max=20_000.0)
    row = lyapunov_of_rows(res, [0]).iloc[0]
    assert row["classification"] == "periodic" and row["period_multiple"] == 3
    r = simulate(s, t_end=20_000.0, sample_interval=s.period)
    u = r.trajectory["u"].values[-120:]
    gap = [float(np.max(np.abs(u[k:] - u[:-k]))) for k in (1, 2, 3)]
    assert gap[2] < 1e-7 and min(gap[:2]) > 1e-2, gap
