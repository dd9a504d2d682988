"""The explorer's page: controls, views and the callbacks between them (Panel on Bokeh).

:class:`Explorer` is one page (one browser session, or one notebook cell). A change of a
control is checked at once (:func:`.state.with_field`; a bad value shows one line and leaves
the last good result in place), then the run, and for parameters other than Δφ and the
headings the Fig. 5 panel, are computed in background threads (:class:`.worker.Latest`: newer
changes supersede older ones) and applied to the page on the server's event loop. A periodic
callback animates the scene over the last :data:`.state.SCENE_WINDOW` seconds of the run.
"""

from __future__ import annotations

import asyncio
import html
import logging
import math
import sys
import time
from functools import partial
from typing import Any

import numpy as np
import panel as pn
from panel.io.state import set_curdoc

from ..engine.ensemble import APERIODIC
from ..params import MODELS
from ..style import sleigh_color
from . import widgets as cw
from .plots import CyclePlot, Fig5Plot, TimePlots
from .scene import Scene
from .state import (
    FIG5_COARSE,
    FIG5_FINE,
    FRAME_DT,
    LABELS,
    MAX_FIG5_STEPS,
    MAX_SLEIGHS,
    PER_SLEIGH,
    PLATFORM_REST,
    Fig5View,
    Inputs,
    OrbitView,
    RunView,
    angle_text,
    cli_command,
    collective_of,
    compute_fig5,
    compute_orbit,
    compute_run,
    fig5_spec,
    with_field,
)
from .worker import Latest

log = logging.getLogger("sleighsync.explore")

FRAME_MS = int(round(1e3 * FRAME_DT))  # the scene plays in real time
FIELDS = ("theta0", "B", "m", "c", "c_r", "dOmega", "K", "M", "t_end")
HELP = {"B": "torque amplitude B [N m]: one value, or one per sleigh (1, 0.8)",
        "m": "sleigh mass m [kg]", "c": "damping of u, c [N s/m]",
        "c_r": "damping of ω, c_r [N m s/rad]",
        "dOmega": "detuning dΩ [rad/s]: one value, or one per sleigh",
        "K": "spring stiffness K [N/m]",
        "M": "platform mass M [kg]", "theta0": "initial headings θ(0) [rad], one per sleigh",
        "t_end": "run length t_end [s]"}


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _served_doc():
    """The document of the session this runs in, when it runs on a server's event loop; else
    None. Bokeh's current document outlives a server that ran in this process (a test, a
    script that served first): an explorer made later, outside any session, must not send its
    updates to that server's stopped loop."""
    doc = pn.state.curdoc
    if doc is None or doc.session_context is None:
        return doc
    try:
        asyncio.get_running_loop()
    except RuntimeError:  # no event loop runs here: not inside a served session
        return None
    return doc


class Explorer(pn.viewable.Viewer):
    """The live explorer of one system: ``Explorer(inputs)`` or ``sleighsync.explorer(...)``.

    Parameters
    ----------
    inputs
        The starting values of the controls (default: the paper's pair at Δφ = π).
    """

    def __init__(self, inputs: Inputs | None = None, **params: Any) -> None:
        super().__init__(**params)
        self.inputs = inputs or Inputs()
        self.errors: dict[str, str] = {}
        self.view: RunView | None = None
        self.fig5_view: Fig5View | None = None
        self.orbit_view: OrbitView | None = None
        self.latency: dict[str, list[float]] = {"run": [], "fig5": [], "orbit": []}
        self._frame = 0
        self._shown = {"run": 0, "fig5": 0}  # results applied, for the page's data attributes
        self._syncing = False
        self._started: dict[str, float] = {}
        self._callback = None
        self._doc = _served_doc()
        self._runs = Latest("run", self._dispatch)
        self._fig5 = Latest("fig5", self._dispatch)
        self._orbits = Latest("orbit", self._dispatch)
        self._make_widgets()
        self._make_views()
        self._layout = self._make_layout()
        self._show_texts()
        # Served, a GET of the page builds this object; nothing is computed until the browser
        # has rendered the page and its websocket (Origin-checked) is open: a request from
        # another site, or a client that never connects, costs no simulation. Unserved
        # (notebook, script), Panel calls it at once.
        pn.state.onload(self._start)

    def _start(self) -> None:
        """The first run and Fig. 5 panel (when the page is loaded in a browser)."""
        self._doc = _served_doc() or self._doc
        self._submit_run(time.perf_counter())
        self._submit_fig5(FIG5_COARSE, time.perf_counter())

    # ------------------------------------------------------------------ widgets and layout
    def _make_widgets(self) -> None:
        w, i = pn.widgets, self.inputs
        self.dphi_slider = cw.FloatSlider(label="Δφ = φ₂ − φ₁ [rad]", start=0.0,
                                         end=2 * math.pi, step=math.pi / 180,
                                         value=float(np.remainder(i.dphi, 2 * math.pi)),
                                         format="0.000", width=280)
        self._watch(self.dphi_slider, self._on_slider)
        self.fields: dict[str, Any] = {
            "dphi": cw.TextInput(label="Δφ (a number or pi expression: pi/2, 3pi/4)",
                                value=i.text("dphi"), width=280, css_classes=["ss-dphi"])}
        self.n_sleighs = cw.IntSlider(label="number of sleighs", start=1, end=MAX_SLEIGHS,
                                     value=i.n_sleighs, width=280)
        self._watch(self.n_sleighs, lambda e: self._on_field("n_sleighs", e.new))
        for name in FIELDS:
            self.fields[name] = cw.TextInput(label=HELP[name], value=i.text(name), width=280,
                                            css_classes=[f"ss-{name}"])
        self.freq_kind = cw.RadioButtonGroup(options={"β (Ω over √(K/M))": "beta",
                                                     "Ω [rad/s]": "Omega"},
                                            value=i.freq_name, width=280)
        self.fields["freq"] = cw.TextInput(label="forcing frequency", value=i.text(i.freq_name),
                                          width=280, css_classes=["ss-freq"])
        self._watch(self.freq_kind, lambda e: self._on_field(e.new, self.fields["freq"].value))
        for name, widget in self.fields.items():
            self._watch(widget, partial(self._on_text, name))
        self.model = cw.Select(label="equation set", options=list(MODELS), value=i.model,
                              width=280)
        self._watch(self.model, lambda e: self._on_field("model", e.new))
        self.randomise = w.Button(label="randomise initial headings", width=280)
        self.randomise.on_click(self._on_randomise)
        self._rng = np.random.default_rng()
        # display options: they change the drawing, not the run
        self.gain = cw.Select(label="platform X, Y drawn ×", options=[1, 3, 10, 30, 100],
                             value=10, width=135)
        self.recentre = cw.Checkbox(label="sleighs start the shown window at the platform "
                                        "centre", value=True, width=280)
        for widget in (self.gain, self.recentre):
            self._watch(widget, lambda e: self._submit_run(time.perf_counter()))
        self.play = cw.Toggle(label="pause", value=True, width=135, css_classes=["ss-play"])
        self._watch(self.play, lambda e: setattr(self.play, "label", "pause" if e.new else "play"))
        self.span = cw.RadioButtonGroup(options=["averaging window", "whole run"],
                                       value="averaging window", width=280)
        self._watch(self.span, lambda e: self._show_curves())
        self.orbit_button = w.Button(label="Floquet multipliers of the orbit", width=230,
                                     color="primary")
        self.orbit_button.on_click(self._on_orbit)
        self.orbit_busy = pn.indicators.LoadingSpinner(value=False, size=24, width=30)
        self.fig5_refine = w.Button(label=f"refine Fig. 5 ({FIG5_FINE[0]} Δφ × {FIG5_FINE[1]} "
                                         "draws)", width=260)
        self.fig5_refine.on_click(lambda e: self._submit_fig5(FIG5_FINE, time.perf_counter()))
        self.fig5_busy = pn.indicators.LoadingSpinner(value=False, size=24, width=30)
        self.command = cw.TextAreaInput(label="the same run on the command line", height=70,
                                       width=860, css_classes=["ss-command"])
        self.toml = cw.TextAreaInput(label="the Fig. 5 panel as a sweep spec (sleighsync sweep "
                                         "SPEC.toml --out DIR)", height=160, width=860)
        self.copy_command = w.Button(label="copy command", width=140)
        self.copy_toml = w.Button(label="copy sweep spec", width=140)
        # the clipboard is the browser's: one line of JS, nothing the library offers
        for button, area in ((self.copy_command, self.command), (self.copy_toml, self.toml)):
            button.js_on_click(args={"area": area},
                               code="navigator.clipboard.writeText(area.value)")

    def _watch(self, widget, fn) -> None:
        """Call ``fn(event)`` when ``widget``'s value changes, and let it say in the error area
        when it refuses a value from the browser (:class:`.widgets.Checked`); not when a
        refused value is undone (the kept one is sent back with ``param.trigger``)."""
        key = f"browser:{id(widget)}"

        def changed(event) -> None:
            if event.type == "triggered":
                return
            if self.errors.pop(key, None) is not None:
                self._show_errors()
            fn(event)

        def refused(line: str) -> None:
            log.info("refused from the browser: %s", line)
            self.errors[key] = line
            self._show_errors()

        widget.refused = refused
        widget.param.watch(changed, "value")

    def _make_views(self) -> None:
        self.scene = Scene()
        self.curves = TimePlots()
        self.cycles = CyclePlot()
        self.fig5 = Fig5Plot()
        self.fig5.src.selected.on_change("indices", self._on_tap)
        self.error = pn.pane.HTML("", css_classes=["ss-errors"], width=880)
        self.status = pn.pane.HTML("", css_classes=["ss-status"], width=880)
        self.readout = pn.pane.HTML("computing ...", css_classes=["ss-readout"], width=420)
        self.orbit_readout = pn.pane.HTML("", css_classes=["ss-orbit"], width=420)
        self.fig5_status = pn.pane.HTML("", css_classes=["ss-fig5"], width=580)

    def _make_layout(self) -> pn.viewable.Viewable:
        B = partial(pn.pane.Bokeh, sizing_mode="fixed")
        controls = pn.Column(
            pn.pane.HTML("<b>sleighsync explore</b>: drag Δφ and watch the headings lock or "
                         "drift", width=280),
            self.dphi_slider, self.fields["dphi"], self.n_sleighs, self.fields["theta0"],
            self.randomise, self.fields["B"], self.fields["m"], self.fields["c"],
            self.fields["c_r"], self.fields["dOmega"], self.freq_kind, self.fields["freq"],
            self.fields["K"],
            self.fields["M"], self.model, self.fields["t_end"],
            pn.pane.HTML("<b>display</b>", width=280), pn.Row(self.play, self.gain),
            self.recentre, pn.pane.HTML("time plots over", width=280), self.span, width=300)
        main = pn.Column(
            self.error, self.status,
            pn.Row(B(self.scene.fig), pn.Column(self.readout, pn.Row(self.orbit_button,
                                                                      self.orbit_busy),
                                                self.orbit_readout)),
            pn.Row(B(self.curves.u), B(self.curves.theta)),
            pn.Row(B(self.cycles.fig), B(self.curves.platform)),
            pn.Row(self.fig5_refine, self.fig5_busy, self.fig5_status),
            pn.Row(B(self.fig5.theta), B(self.fig5.u)),
            pn.Row(self.copy_command, self.copy_toml), self.command, self.toml)
        return pn.Row(controls, main)

    def __panel__(self) -> pn.viewable.Viewable:
        if self._callback is None:
            self._doc = _served_doc() or self._doc
            self._callback = pn.state.add_periodic_callback(self._tick, period=FRAME_MS)
            if self._doc is not None and self._doc.session_context is not None:
                pn.state.on_session_destroyed(lambda ctx: self.close())
        return self._layout

    def close(self) -> None:
        """Stop the animation and the background threads."""
        if self._callback is not None:
            self._callback.stop()
        for worker in (self._runs, self._fig5, self._orbits):
            worker.shutdown()

    def wait(self, timeout: float = 60.0) -> bool:
        """Block until every pending computation has been applied (scripts and tests)."""
        return all(w.wait(timeout) for w in (self._runs, self._fig5, self._orbits))

    # ------------------------------------------------------------------ threads -> page
    def _dispatch(self, fn) -> None:
        """Run ``fn`` where the page may be changed: on the session's event loop when served
        (``add_next_tick_callback`` is the thread-safe way in), else here and now."""
        doc = self._doc
        if doc is not None and doc.session_context is not None:
            with set_curdoc(doc):
                pn.state.execute(fn, schedule=True)
        else:
            fn()

    # ------------------------------------------------------------------ control changes
    def _on_text(self, name: str, event) -> None:
        if self._syncing:
            return
        self._on_field(self.inputs.freq_name if name == "freq" else name, event.new)

    def _on_slider(self, event) -> None:
        if not self._syncing:
            self._on_field("dphi", angle_text(event.new))

    def _on_field(self, name: str, text: Any) -> None:
        """Check the change; show one line if bad (the last good result stays), else run."""
        started = time.perf_counter()
        self._doc = _served_doc() or self._doc
        key = "freq" if name in ("beta", "Omega") else name
        try:
            new = with_field(self.inputs, name, text)
        except ValueError as exc:
            shown = self.inputs.text("freq" if key == "freq" else name) \
                if key != "freq" else self.inputs.text(self.inputs.freq_name)
            self.errors[key] = (f"{_one_line(exc)} (still showing {LABELS.get(name, name)} = "
                                f"{shown})")
            self._show_errors()
            return
        self.errors.pop(key, None)
        old, self.inputs = self.inputs, new
        self._retry_errors()
        self._sync_widgets(name)
        self._submit_run(started)
        if name not in ("dphi", "theta0"):  # Fig. 5 sweeps dphi and the headings itself
            self._submit_fig5(FIG5_COARSE, started)
        if old != self.inputs:
            self._orbits.cancel()
            self.orbit_view = None
            self.orbit_busy.value = False
            self.orbit_readout.object = ""
        self._show_texts()

    def _retry_errors(self) -> None:
        """Fields refused before may fit now (a per-sleigh list after the sleigh count)."""
        for key in list(self.errors):
            widget = self.fields.get(key)
            if widget is None:
                self.errors.pop(key)
                continue
            name = self.inputs.freq_name if key == "freq" else key
            try:
                self.inputs = with_field(self.inputs, name, widget.value)
                self.errors.pop(key)
            except ValueError:
                pass
        self._show_errors()

    def _sync_widgets(self, name: str) -> None:
        """Show the accepted inputs in the widgets that depend on them."""
        i = self.inputs
        self._syncing = True
        try:
            if name == "dphi":
                shown = float(np.remainder(i.dphi, 2 * math.pi))
                if abs(self.dphi_slider.value - shown) > 1e-9:  # not under a dragging hand
                    self.dphi_slider.value = shown
                self.fields["dphi"].value = i.text("dphi")
                # a raw Bokeh model: changed on the event loop, where the document is locked
                self._dispatch(partial(self.fig5.mark, i.dphi))
            if name == "n_sleighs":
                for f in ("theta0", *PER_SLEIGH):
                    self.fields[f].value = i.text(f)
        finally:
            self._syncing = False

    def _on_randomise(self, event) -> None:
        th = self._rng.uniform(0.0, 2 * math.pi, self.inputs.n_sleighs)
        self.fields["theta0"].value = ", ".join(f"{x:.4f}" for x in th)

    def _on_tap(self, attr, old, new) -> None:
        """A tapped Fig. 5 point sets Δφ to its value (an index the panel does not have, which
        only a crafted message can send, is refused in the error area)."""
        if not new or self.fig5_view is None:
            return
        points = len(self.fig5.src.data["dphi"])
        i = new[0]
        if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < points:
            self.errors["tap"] = (f"Fig. 5: there is no point {str(i)[:20]} to tap (the panel "
                                  f"shows {points}); refused")
            self._show_errors()
            return
        if self.errors.pop("tap", None) is not None:
            self._show_errors()
        self.fields["dphi"].value = angle_text(float(self.fig5.src.data["dphi"][i]))

    def _show_errors(self) -> None:
        self.error.object = "".join(
            f'<div class="ss-error" style="color:#b00020">{html.escape(m)}</div>'
            for m in self.errors.values())

    def _show_texts(self) -> None:
        self.command.value = cli_command(self.inputs)
        n = self.fig5_view.n_dphi if self.fig5_view else FIG5_COARSE[0]
        d = self.fig5_view.n_draws if self.fig5_view else FIG5_COARSE[1]
        self.toml.value = fig5_spec(self.inputs, n, d).to_toml()

    # ------------------------------------------------------------------ computations
    def _submit_run(self, started: float) -> None:
        inputs, gain, recentre = self.inputs, float(self.gain.value), self.recentre.value
        self._started["run"] = started
        self._runs.submit(lambda: compute_run(inputs, gain=gain, recentre=recentre),
                          self._apply_run, partial(self._apply_error, "run"), started)

    def _submit_fig5(self, grid: tuple[int, int], started: float) -> None:
        inputs = self.inputs
        if inputs.n_sleighs < 2:
            self._fig5.cancel()
            self.fig5_busy.value = False
            self.fig5_status.object = "Fig. 5 needs at least 2 sleighs"
            return
        self._started["fig5"] = started
        self.fig5_busy.value = True
        self.fig5_status.object = f"computing Fig. 5: {grid[0]} Δφ × {grid[1]} draws ..."
        self._fig5.submit(lambda stale: compute_fig5(inputs, *grid, stale=stale),
                          self._apply_fig5, partial(self._apply_error, "fig5"), started,
                          stoppable=True)

    def _on_orbit(self, event) -> None:
        inputs = self.inputs
        self._doc = _served_doc() or self._doc
        self.orbit_busy.value = True
        self.orbit_readout.object = "shooting for the orbit ..."
        self._started["orbit"] = time.perf_counter()
        self._orbits.submit(lambda: compute_orbit(inputs), self._apply_orbit,
                            partial(self._apply_error, "orbit"), self._started["orbit"])

    def _elapsed(self, kind: str) -> float:
        dt = time.perf_counter() - self._started.get(kind, time.perf_counter())
        self.latency[kind].append(dt)
        return dt

    def _apply_run(self, view: RunView) -> None:
        self.view = view
        self._frame = 0
        dt = self._elapsed("run")
        self._shown["run"] += 1
        with pn.io.hold():  # plots, readout and status: one document update
            self.scene.show(view.scene, view.system.model, float(self.gain.value))
            self._show_curves()
            self.readout.object = readout_html(view)
            self.errors.pop("run", None)
            self._show_errors()
            self.status.object = (
                f'<span class="ss-updated" data-dphi="{view.system.dphi:.12g}" '
                f'data-relation="{view.relation}" data-shown="{self._shown["run"]}">'
                f"updated {1e3 * dt:.0f} ms after the change (run of {view.inputs.t_end:g} s "
                f"computed in {1e3 * view.seconds:.0f} ms)</span>")

    def _show_curves(self) -> None:
        if self.view is not None:
            span = "window" if self.span.value == "averaging window" else "run"
            self.curves.show(self.view, span)
            self.cycles.show(self.view)

    def _apply_fig5(self, view: Fig5View) -> None:
        with pn.io.hold():  # the points and their status line: one document update
            self._show_fig5(view)

    def _show_fig5(self, view: Fig5View) -> None:
        self.fig5_view = view
        self.fig5.show(view)
        self.fig5.mark(self.inputs.dphi)
        self.fig5_busy.value = False
        dt = self._elapsed("fig5")
        self._shown["fig5"] += 1
        n = int(view.ok.sum())
        aperiodic = int((view.ok & view.aperiodic).sum())
        unsettled = n - aperiodic - int((view.ok & view.converged).sum())
        kinds = [f"{unsettled} not settled (red crosses)"] if unsettled or not aperiodic else []
        if aperiodic:
            kinds.append(f"{aperiodic} aperiodic (grey triangles: the sleighs are detuned, "
                         "no certificate applies)")
        if view.capped is not None and view.capped.any():
            kinds.append(f"{int(view.capped.sum())} stopped at their share of the bound of "
                         f"{MAX_FIG5_STEPS:,} integrator steps (not shown)")
        self.fig5_status.object = (
            f'<span class="ss-fig5-done" data-rows="{len(view.dphi)}" '
            f'data-aperiodic="{aperiodic}" data-unsettled="{unsettled}" '
            f'data-shown="{self._shown["fig5"]}">Fig. 5: {view.n_dphi} Δφ × {view.n_draws} '
            f"draws, {n} runs, {', '.join(kinds)}; computed in {view.seconds:.2f} s, shown "
            f"{dt:.2f} s after the change. Tap a point to set Δφ.</span>")
        self._show_texts()

    def _apply_orbit(self, view: OrbitView) -> None:
        self.orbit_view = view
        self.orbit_busy.value = False
        self._elapsed("orbit")
        verdict = "stable" if view.stable else ("unstable" if view.converged else
                                                "Newton did not converge")
        headings = (f"; headings 1, 2 {view.headings}"
                    if self.inputs.n_sleighs == 2 else "")
        cycles = {"neither": "neither in-phase nor anti-phase"}.get(view.sync_state,
                                                                    view.sync_state)
        self.orbit_readout.object = (
            f'<div class="ss-orbit-result">largest Floquet multiplier (the rotation symmetry\'s '
            f"1 left out): |μ| = {view.max_modulus:.6f}, <b>{verdict}</b>; limit cycles (u, ω) "
            f"{cycles}{headings}; {1e3 * view.seconds:.0f} ms</div>")

    def _apply_error(self, kind: str, exc: Exception) -> None:
        if not isinstance(exc, ValueError):  # a defect, not bad input: keep the traceback
            log.error("%s failed", kind, exc_info=exc)
        if kind == "fig5":
            self.fig5_busy.value = False
            self.fig5_status.object = html.escape(f"Fig. 5: {_one_line(exc)}")
        elif kind == "orbit":
            self.orbit_busy.value = False
            self.orbit_readout.object = html.escape(f"orbit: {_one_line(exc)}")
        else:
            self.errors["run"] = f"run: {_one_line(exc)}"
            self._show_errors()

    # ------------------------------------------------------------------ animation
    def _tick(self) -> None:
        if not self.play.value or self.view is None:
            return
        self._frame += 1
        with pn.io.hold():
            sh = self.scene.frame(self._frame)
            if sh is not None:
                self.cycles.markers(sh.u, sh.omega)


def _fmt(v: Any, spec: str = ".6g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return format(v, spec)


HEADING_WORDS = {"drift+": "drifting (both turning, ω̄ > 0)",
                 "drift-": "drifting (both turning, ω̄ < 0)",
                 "other": "other (neither aligned, opposed nor drifting together)"}
"""How the readout writes the headings' states that are not already words of the docs
(aligned, opposed, drifting)."""


def platform_text(amplitude: float) -> str:
    """The platform amplitude [m] as the readout writes it: below :data:`.state.PLATFORM_REST`
    it is round-off, and the platform is at rest."""
    if math.isfinite(amplitude) and amplitude < PLATFORM_REST:
        return (f"<b>at rest</b>: max |(X, Y)| = {amplitude:.1e} m, below {PLATFORM_REST:g} m "
                "(round-off)")
    return f"max |(X, Y)| = {_fmt(1e3 * amplitude)} mm"


def collective_rows(view: RunView, relation: str) -> list[tuple[str, str]]:
    """The readout's lines on the collective state of more than two sleighs
    (:func:`sleighsync.swarm.collective.of_row`), ``relation`` a format string for the word."""
    c = collective_of(view.row, view.system.n)
    if c is None:
        return [("headings", relation.format("failed") + ": the run has no averages")]
    sizes = " + ".join(str(k) for k in c.cluster_sizes)
    drifting = (f"; drifting: sleigh{'s' * (len(c.drifting) > 1)} "
                f"{', '.join(str(i + 1) for i in c.drifting)}" if c.drifting else "")
    return [("headings", f"{relation.format(view.relation)}: {c.n_clusters} cluster"
             f"{'s' * (c.n_clusters > 1)} of {sizes} sleighs, R1 = {c.R1:.3f}, R2 = {c.R2:.3f}"
             f"{drifting}"),
            ("formation", f"speed {c.formation_speed:.4g} m/s, efficiency "
             f"{c.formation_efficiency:.3f} (1: all move one way, 0: going nowhere)")]


def readout_html(view: RunView) -> str:
    """The numbers of a run as a small table (one row per quantity)."""
    r, s = view.row, view.system
    rows = [("equation set", s.model), ("status", f"{r['status']}, {r['n_steps']} steps")]
    for i in range(s.n):
        name = (f'<span style="color:{sleigh_color(i + 1)};font-weight:bold">sleigh {i + 1}'
                "</span> ū, ω̄")
        rows.append((name, f"{_fmt(r[f'ubar_{i + 1}'], '.8f')} m/s, "
                     f"{_fmt(r[f'omegabar_{i + 1}'], '.3g')} rad/s"))
    relation = f'<b class="ss-relation" data-relation="{view.relation}">{{}}</b>'
    if s.n == 2:
        hd = r["heading_difference"]
        deg = f" ({math.degrees(hd):.3f}°)" if math.isfinite(hd) else ""
        word = HEADING_WORDS.get(view.relation, view.relation)
        rows.append(("headings 1, 2", f"{relation.format(word)}: θ̄₂ − θ̄₁ = {_fmt(hd)} "
                     f"rad{deg}"))
    elif s.n > 2:
        rows += collective_rows(view, relation)
    rows.append(("platform amplitude", platform_text(r["platform_amplitude"])))
    rows.append(("residuals", f"momentum {_fmt(r['res_momentum'], '.2g')}, power "
                 f"{_fmt(r['res_power'], '.2g')}, constraint {_fmt(r['res_constraint'], '.2g')}"
                 " m/s"))
    rows.append(("quality", r["quality"]))
    if r["steady_state"] == APERIODIC:
        rows.append(("steady state", "<b>aperiodic</b>: the sleighs are detuned (dΩ), the "
                     "forcing has no common period, and no certificate applies"))
    else:
        conv = "converged" if r["converged"] is True else "<b>not converged</b>"
        rows.append(("steady state", f"{conv}: ū within {_fmt(r['steady_residual'], '.2g')} "
                     f"m/s of its limit ({r['steady_state']}); drift "
                     f"{_fmt(r['drift_per_period'], '.2g')} rad/period"))
    w0, w1 = view.window
    rows.append(("averages over", f"[{w0:.5g}, {w1:.5g}] s ({view.average_periods} periods of "
                 f"{s.period:.4g} s)"))
    body = "".join(f'<tr><td style="padding-right:8px;color:#555">{k}</td><td>{v}</td></tr>'
                   for k, v in rows)
    return f'<table style="font-size:12px">{body}</table>'


def explorer(**params: Any) -> Explorer:
    """A live explorer of one system, for a notebook cell (or ``.servable()``, ``.show()``).

    Parameters
    ----------
    **params
        :func:`sleighsync.build_system` keywords (``dphi`` may be a ``pi`` expression, default
        pi; ``theta0`` default 0.5, 2.5, ...) and ``t_end`` [s] (default 1000).

    Returns
    -------
    Explorer
        The page: the last expression of a cell shows it (Panel's notebook extension is loaded
        when a kernel runs this).
    """
    from ..params import build_system
    from .state import _theta_default, inputs_from_system

    if "ipykernel" in sys.modules:
        pn.extension()  # the notebook needs Panel's and Bokeh's scripts once
    t_end = params.pop("t_end", 1000.0)
    params.setdefault("dphi", math.pi)
    n = params.get("n_sleighs") or 2
    params.setdefault("theta0", [_theta_default(i) for i in range(int(n))])
    return Explorer(inputs_from_system(build_system(**params), t_end))
