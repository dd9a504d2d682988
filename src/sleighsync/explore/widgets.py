"""Panel widgets that check what the browser sends before Panel applies it.

A value the page's own controls cannot produce (a crafted websocket message: ``Select.value =
"evil"``, a slider beyond its ends, a radio index past its buttons) made Panel log a traceback
on the server and left the widget in the browser out of step with the server. A checked widget
refuses such a value instead: it calls its ``refused(message)`` hook (the page shows the one
line in its error area) and sends its current value back to the browser. What the checks
accept, every control can send; whether an accepted value makes sense for the system is for
:mod:`.state` to say, as for typed text.

Panel has no public hook for this: the mixin overrides ``_process_events``, Panel's entry for
the properties a browser changed (``panel.reactive.Syncable``). It is the only place here that
does.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from typing import Any

import panel as pn

BROWSER_PROPERTIES = frozenset({"value", "value_input", "value_throttled"})
"""The properties (as Panel names them) a browser may change on a checked widget."""


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


class Checked:
    """Mixin for a Panel widget: values from the browser are checked first (see the module).

    ``refused`` is called with one line when a value is refused (default: nothing is shown).
    """

    refused: Callable[[str], None] | None = None

    def _not_a_choice(self, value: Any) -> ValueError:
        options = self.options
        allowed = list(options.values()) if isinstance(options, dict) else list(options)
        shown = ", ".join(str(v) for v in allowed)
        return ValueError(f"{_short(value)} is not one of its choices ({shown})")

    def _check_value(self, value: Any) -> None:
        """Raise ``ValueError`` (one line) if the widget cannot take ``value``."""
        options = getattr(self, "options", None)
        if options is not None:
            allowed = list(options.values()) if isinstance(options, dict) else list(options)
            if not any(value == v and type(value) is type(v) for v in allowed):
                raise self._not_a_choice(value)
            return
        start, end = getattr(self, "start", None), getattr(self, "end", None)
        if start is not None and end is not None:
            integer = isinstance(self, pn.widgets.IntSlider)
            kind = numbers.Integral if integer else numbers.Real
            if isinstance(value, bool) or not isinstance(value, kind) \
                    or not math.isfinite(value) or not start <= value <= end:
                what = "an integer" if integer else "a number"
                raise ValueError(f"{_short(value)} is not {what} from {start:g} to {end:g}")
            return
        if isinstance(self, (pn.widgets.Checkbox, pn.widgets.Toggle)):
            if not isinstance(value, bool):
                raise ValueError(f"{_short(value)} is not true or false")
            return
        if not isinstance(value, str):
            raise ValueError(f"{_short(value)} is not text")

    def _process_events(self, events: dict[str, Any]) -> None:
        try:
            try:  # Panel maps what the browser sent (a label, an index) to the value
                params = self._process_property_change(dict(events))
            except (ValueError, TypeError, IndexError, KeyError):
                if getattr(self, "options", None) is None:
                    raise
                sent = events.get("value", events.get("active"))
                raise self._not_a_choice(sent) from None
            for name, value in params.items():
                if name not in BROWSER_PROPERTIES:
                    raise ValueError(f"the page does not change its {name!r}")
                self._check_value(value)
        except (ValueError, TypeError, IndexError, KeyError) as exc:
            text = str(exc).strip().splitlines()
            label = getattr(self, "label", None) or getattr(self, "name", "a control")
            line = f"{label}: {text[0] if text else type(exc).__name__}; refused"
            if self.refused is not None:
                self.refused(line)
            # the browser shows what it sent: send it the value the server kept
            self.param.trigger("value")
            return
        super()._process_events(events)


def checked(cls: type) -> type:
    """``cls`` (a Panel widget class) with :class:`Checked`'s checks."""
    return type(f"Checked{cls.__name__}", (Checked, cls), {"__module__": __name__})


FloatSlider = checked(pn.widgets.FloatSlider)
IntSlider = checked(pn.widgets.IntSlider)
TextInput = checked(pn.widgets.TextInput)
TextAreaInput = checked(pn.widgets.TextAreaInput)
Select = checked(pn.widgets.Select)
RadioButtonGroup = checked(pn.widgets.RadioButtonGroup)
Checkbox = checked(pn.widgets.Checkbox)
Toggle = checked(pn.widgets.Toggle)
