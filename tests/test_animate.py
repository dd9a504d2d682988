"""Animations: valid files of the requested frame count and size in every format, frames that
match the renderer's, a frame that puts every sleigh where its state says, bad options."""

from __future__ import annotations

import base64
import io
import math
import re
import shutil
import subprocess

import numpy as np
import pytest
import xarray as xr
from matplotlib.colors import to_rgb
from PIL import Image

from sleighsync import build_system, simulate
from sleighsync.animate import (
    ARROW_LENGTH,
    FrameRenderer,
    frame_times,
    render_clip,
    render_trajectory,
    sample_interval_for,
)
from sleighsync.cli import main
from sleighsync.style import SLEIGH_COLORS, sleigh_color

SIZE = (480, 270)
FPS = 6.0
WINDOW = (10.0, 11.0)  # 6 frames
HAVE_FFMPEG = shutil.which("ffmpeg") is not None and shutil.which("ffprobe") is not None


@pytest.fixture(scope="module")
def run():
    system = build_system(dphi=math.pi, theta0=[0.5, 2.5])
    res = simulate(system, 12.0, average_periods=1, sample_interval=sample_interval_for(FPS, 1))
    return system, res.trajectory


def reference_frames(system, ds, **kw):
    r = FrameRenderer(system, ds, frame_times(*WINDOW, FPS), size=SIZE, **kw)
    return [r.render(k) for k in range(len(r))]


# ------------------------------------------------------------------------------- formats
def test_gif_has_the_frames_the_size_and_the_pictures(run, tmp_path):
    system, ds = run
    out = tmp_path / "clip.gif"
    info = render_trajectory(system, ds, str(out), *WINDOW, FPS, size=SIZE)
    assert info.n_frames == 6 and (info.width, info.height) == SIZE
    ref = reference_frames(system, ds)
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 6 and im.size == SIZE
        delays = []
        for k in range(im.n_frames):
            im.seek(k)
            delays.append(im.info["duration"])
            got = np.asarray(im.convert("RGB"), dtype=float)
            # frames after the first are stored as changed rectangles: the composite must be
            # the rendered frame, up to the 256-colour palette
            err = np.abs(got - ref[k]).mean()
            assert err < 3.0, (k, err)
    # whole-centisecond delays alternate so that the clip lasts n / fps seconds
    assert sum(delays) == pytest.approx(1000 * 6 / FPS, abs=10)


def test_html_holds_every_frame_and_a_player(run, tmp_path):
    system, ds = run
    out = tmp_path / "clip.html"
    render_trajectory(system, ds, str(out), *WINDOW, FPS, size=SIZE, fixed_view=True)
    text = out.read_text()
    frames = re.findall(r'^"([A-Za-z0-9+/=]+)",$', text, flags=re.MULTILINE)
    assert len(frames) == 6
    for tag in ('id="play"', 'id="scrub"', 'type="range"', "setInterval"):
        assert tag in text
    assert "http" not in text.lower().replace("http-equiv", "")  # nothing fetched: no server
    ref = reference_frames(system, ds, fixed_view=True)
    for k in (0, 5):
        im = Image.open(io.BytesIO(base64.b64decode(frames[k])))
        assert im.size == SIZE
        assert np.abs(np.asarray(im.convert("RGB"), dtype=float) - ref[k]).mean() < 3.0


def test_a_clip_shows_inline_in_a_notebook(run, tmp_path):
    """_repr_html_ embeds the file itself: the gif decoded from the data URL is the file."""
    import html

    system, ds = run
    gif = render_trajectory(system, ds, str(tmp_path / "c.gif"), *WINDOW, FPS, size=SIZE)
    m = re.fullmatch(r'<img src="data:image/gif;base64,([A-Za-z0-9+/=]+)" width="480">',
                     gif._repr_html_())
    assert m and base64.b64decode(m.group(1)) == (tmp_path / "c.gif").read_bytes()
    page = render_trajectory(system, ds, str(tmp_path / "c.html"), *WINDOW, FPS, size=SIZE)
    m = re.fullmatch(r'<iframe srcdoc="(.*)" width="\d+" height="\d+" style="border: none">'
                     r'</iframe>', page.to_html(), flags=re.DOTALL)
    assert m and html.unescape(m.group(1)) == (tmp_path / "c.html").read_text()
    assert "too large to embed" in gif.to_html(max_bytes=10)
    assert "6 frames 480x270" in repr(gif)


@pytest.mark.skipif(not HAVE_FFMPEG, reason="ffmpeg/ffprobe not installed (apt-get install "
                                            "ffmpeg); .mp4 needs it")
def test_mp4_has_the_frames_and_the_size(run, tmp_path):
    system, ds = run
    out = tmp_path / "clip.mp4"
    render_trajectory(system, ds, str(out), *WINDOW, FPS, size=SIZE)
    probe = subprocess.run(
        ["ffprobe", "-v", "error", "-select_streams", "v:0", "-count_frames", "-show_entries",
         "stream=nb_read_frames,width,height,codec_name", "-of", "csv=p=0", str(out)],
        capture_output=True, text=True, check=True).stdout.strip().split(",")
    assert probe[0] == "h264"
    assert (int(probe[1]), int(probe[2])) == SIZE and int(probe[3]) == 6
    # decoded frames resemble the rendered ones (H.264 is lossy: a mean error bound)
    raw = subprocess.run(["ffmpeg", "-v", "error", "-i", str(out), "-f", "rawvideo", "-pix_fmt",
                          "rgb24", "-"], capture_output=True, check=True).stdout
    dec = np.frombuffer(raw, np.uint8).reshape(6, SIZE[1], SIZE[0], 3).astype(float)
    ref = reference_frames(system, ds)
    assert np.abs(dec[3] - ref[3]).mean() < 6.0


def test_cli_animate_writes_a_gif_and_reports_progress(tmp_path, capsys):
    out = tmp_path / "c.gif"
    rc = main(["animate", "--t-end", "6", "--window", "5", "6", "--fps", "4", "--size",
               "320x200", "--dphi", "pi", "--out", str(out)])
    captured = capsys.readouterr()
    assert rc == 0
    assert "4/4 frames" in captured.err  # plain progress lines when not on a terminal
    assert "wrote" in captured.out
    with Image.open(out) as im:
        assert im.n_frames == 4 and im.size == (320, 200)
    assert not list(tmp_path.glob(".tmp-*"))  # atomic write left nothing behind
    rc = main(["animate", "--t-end", "6", "--window", "5", "6", "--fps", "4", "--size",
               "320x200", "--quiet", "--out", str(tmp_path / "q.html")])
    captured = capsys.readouterr()
    assert rc == 0 and captured.out == "" and captured.err == ""


# ------------------------------------------------------------------------------- geometry
def constant_state(system, X, Y, x, y, theta):
    """A two-sample trajectory that sits still in a known state."""
    t = np.array([0.0, 1.0])
    n = system.n

    def per(v):
        return (("time", "sleigh"), np.tile(np.asarray(v, float), (2, 1)))

    return xr.Dataset(
        {"X": ("time", [X, X]), "Y": ("time", [Y, Y]), "Xdot": ("time", [0.0, 0.0]),
         "Ydot": ("time", [0.0, 0.0]), "x": per(x), "y": per(y), "theta": per(theta),
         "u": per([0.1] * n), "omega": per([0.2 * (i + 1) for i in range(n)])},
        coords={"time": t, "sleigh": np.arange(1, n + 1)},
    )


def colour_at(img, col_row, colour, r=1):
    """Largest channel deviation from ``colour`` (0..255) in a (2r+1)^2 patch."""
    c, w = round(col_row[0]), round(col_row[1])
    patch = img[w - r:w + r + 1, c - r:c + r + 1].astype(float)
    return np.abs(patch - 255 * np.array(to_rgb(colour))).max()


def test_frame_puts_centre_knife_edge_and_arrow_where_the_state_says():
    b = [1.0, 0.6]
    system = build_system(b=b, dphi=math.pi / 2)
    x, y, th = [0.4, -1.3], [0.9, -0.8], [0.7, 2.9]
    # the platform is displaced: the sleighs' absolute positions must not move with it
    ds = constant_state(system, 0.02, -0.01, x, y, th)
    r = FrameRenderer(system, ds, np.array([0.5]), view_size=3.0, size=(960, 540))
    img = r.render(0)
    assert img.shape == (540, 960, 3) and img.dtype == np.uint8
    far = 90.0  # a different colour differs by far more than this in some channel
    for i in range(2):
        col = sleigh_color(i + 1)
        c = np.array([x[i], y[i]])
        e1 = np.array([math.cos(th[i]), math.sin(th[i])])
        e2 = np.array([-e1[1], e1[0]])
        ell = b[i]
        tip = c + ARROW_LENGTH * ell * e1

        def px(p):
            return r.data_to_pixel(*p)

        assert colour_at(img, px(c), col) < 40, f"centre of mass of sleigh {i + 1}"
        assert colour_at(img, px(c - b[i] * e1), col) < 40, f"knife edge P of sleigh {i + 1}"
        assert colour_at(img, px(tip - 0.1 * ell * e1), col, r=0) < 40, f"arrow of {i + 1}"
        # nothing of the sleigh's colour beyond the tip, behind the mirrored tip, or beside P
        # across the blade (the blade lies along e1)
        for p in (tip + 0.25 * ell * e1, c - ARROW_LENGTH * ell * e1,
                  c - b[i] * e1 + 0.2 * ell * e2, c - b[i] * e1 - 0.2 * ell * e2):
            assert colour_at(img, px(p), col, r=0) > far, (i, p)
    # the following view is centred on the sleighs' centroid (constant in time here)
    bb = r.scene_ax.get_window_extent()
    centre = ((bb.x0 + bb.x1) / 2, 540 - (bb.y0 + bb.y1) / 2)
    assert np.allclose(r.data_to_pixel(np.mean(x), np.mean(y)), centre, atol=1.0)


def test_limit_cycle_marker_sits_at_u_omega():
    system = build_system(n_sleighs=1)
    ds = constant_state(system, 0.0, 0.0, [0.0], [0.0], [0.3])
    ds["u"][1, 0] = 0.3  # a cycle with extent, so the panel has a scale
    ds["omega"][1, 0] = -0.4
    r = FrameRenderer(system, ds, np.array([0.25]))
    img = r.render(0)
    u, w = 0.1 + 0.25 * 0.2, 0.2 + 0.25 * (-0.6)  # linear between the two samples
    dx, dy = r.cycle_ax.transData.transform((u, w))
    assert colour_at(img, (dx, 540 - dy), SLEIGH_COLORS[0]) < 40


def test_sleigh_colours():
    assert sleigh_color(1) == "#d62728" and sleigh_color(2) == "#1f77b4"
    assert len(set(SLEIGH_COLORS)) == 10
    assert sleigh_color(11) == sleigh_color(1)
    with pytest.raises(ValueError):
        sleigh_color(0)


# ------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("args, word", [
    (["--out", "x.avi"], "--out"),
    (["--out", "x.gif", "--fps", "0"], "--fps"),
    (["--out", "x.gif", "--fps", "-3"], "--fps"),
    (["--out", "x.gif", "--window", "8", "8"], "empty"),
    (["--out", "x.gif", "--window", "9", "3"], "empty"),
    (["--out", "x.gif", "--window", "5", "50"], "--window"),
    (["--out", "x.gif", "--speed", "0"], "--speed"),
    (["--out", "x.gif", "--trail", "-1"], "--trail"),
    (["--out", "x.gif", "--fps", "60"], "fps"),
    (["--out", "x.mp4", "--size", "321x200"], "even"),
    (["--out", "x.gif", "--size", "big"], "--size"),
    (["--out", "x.gif", "--fps", "nan"], "--fps"),
])
def test_bad_options_give_one_line_and_exit_2(args, word, tmp_path, capsys):
    args = [a if not a.startswith("x.") else str(tmp_path / a) for a in args]
    rc = main(["animate", "--t-end", "10", *args])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and word in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())


def test_mp4_without_ffmpeg_says_so(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("PATH", str(tmp_path))  # no ffmpeg on an empty PATH
    rc = main(["animate", "--t-end", "10", "--out", str(tmp_path / "x.mp4")])
    err = capsys.readouterr().err
    assert rc == 2 and "ffmpeg" in err and len(err.strip().splitlines()) == 1
    with pytest.raises(ValueError, match="ffmpeg"):
        render_clip(build_system(), str(tmp_path / "y.mp4"), 0, 1, 5)
