"""``sleighsync animate``: simulate one system and render a clip (.mp4, .gif or .html)."""

from __future__ import annotations

import argparse
import time

from .._io import check_writable
from ..defaults import DEFAULT_FPS, DEFAULT_SIZE, DEFAULT_T_END, DEFAULT_TRAIL, DEFAULT_WINDOW
from ..progress import Progress
from ._common import add_system_options, number, require_positive, system_from_args


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, got {text!r}") from None
    return w, h


def register(sub) -> None:
    """Add the ``animate`` subcommand (render a clip) and its options to ``sub``, the subparsers of
    :func:`~sleighsync.cli.build_parser`; its ``func`` is :func:`run`."""
    p = sub.add_parser(
        "animate", help="render the sleighs on the platform to .mp4, .gif or .html",
        description="Simulate from t = 0 and render a window of the run: the platform on its "
                    "four springs, each sleigh (outline, centre of mass, knife edge P, heading "
                    "arrow, fading trail) and the (u, omega) limit cycles with moving markers. "
                    "The format follows --out: .mp4 (needs ffmpeg), .gif (Pillow) or .html (a "
                    "self-contained player: play, pause, scrub). "
                    "Example: sleighsync animate --dphi pi --theta0 0.5 2.5 --out pi.gif",
    )
    add_system_options(p, t_end=DEFAULT_T_END)
    g = p.add_argument_group("clip")
    g.add_argument("--out", required=True, metavar="FILE",
                   help="output file: .mp4, .gif or .html (written atomically)")
    g.add_argument("--fps", type=number, default=DEFAULT_FPS,
                   help=f"frames per second (default {DEFAULT_FPS:g}; at most 50 for .gif)")
    g.add_argument("--speed", type=number, default=1.0,
                   help="simulated seconds per second of clip (default 1: real time)")
    g.add_argument("--window", type=number, nargs=2, metavar=("T0", "T1"),
                   help=f"simulated time span to show [s] (default: the last "
                        f"{DEFAULT_WINDOW:g} s of the run; the default run of "
                        f"{DEFAULT_T_END:g} s lets the paper's sleighs settle on their limit "
                        "cycles while sleighs that drift apart still fit one view)")
    g.add_argument("--trail", type=number, default=DEFAULT_TRAIL, metavar="S",
                   help=f"fading trail of each centre of mass, in simulated seconds (default "
                        f"{DEFAULT_TRAIL:g}; 0: none)")
    g.add_argument("--fixed-view", action="store_true",
                   help="show the whole platform, springs and walls (default: the view follows "
                        "the sleighs' centroid, averaged over one forcing period)")
    g.add_argument("--view-size", type=number, default=None, metavar="M",
                   help="half-width of the following view [m] (default: fit every sleigh)")
    g.add_argument("--platform-gain", type=number, default=1.0, metavar="G",
                   help="draw the platform displacement G times larger, carrying the sleighs "
                        "with it (its true amplitude is millimetres to centimetres; default 1)")
    g.add_argument("--size", type=_size, default=DEFAULT_SIZE, metavar="WxH",
                   help=f"frame size in pixels (default {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]})")
    g.add_argument("--quiet", action="store_true", help="no progress, no summary line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Simulate the system and render the clip ``args.out``; returns 0 (a bad option raises
    ``ValueError``)."""
    from ..animate import check_window, render_clip

    system = system_from_args(args)
    check_writable(args.out, "--out")
    require_positive(args, "t_end", "fps", "speed")
    if args.trail < 0:
        raise ValueError(f"--trail must be >= 0, got {args.trail:g}")
    require_positive(args, "platform_gain", "view_size")
    t0, t1 = args.window if args.window else (max(0.0, args.t_end - DEFAULT_WINDOW), args.t_end)
    check_window(t0, t1, args.t_end)
    start = time.perf_counter()
    with Progress(f"rendering {args.out}", unit="frames", quiet=args.quiet,
                  interval=5.0) as progress:
        info = render_clip(system, args.out, t0, t1, args.fps, t_end=args.t_end,
                           speed=args.speed, trail=args.trail, fixed_view=args.fixed_view,
                           view_size=args.view_size, platform_gain=args.platform_gain,
                           size=args.size, rtol=args.rtol, atol=args.atol, method=args.method,
                           progress=progress)
    if not args.quiet:
        print(f"wrote {info.path}: {info.n_frames} frames, {info.width}x{info.height}, "
              f"{info.fps:g} fps, t = {info.t0:g} to {info.t1:g} s; simulate "
              f"{info.seconds_simulate:.2f} s, render {info.seconds_render:.2f} s, total "
              f"{time.perf_counter() - start:.2f} s")
    return 0
