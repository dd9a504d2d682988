"""From a spec to tasks: one :class:`~sleighsync.System` per trajectory, in a fixed order.

Task ``k`` of a ``product`` sweep takes axis indices ``numpy.unravel_index(k, lengths)`` (the
first axis varies slowest); of a ``zip`` sweep, index ``k`` on every axis. Chunk ``c`` holds tasks
``c * chunk_size`` up to the next chunk. Everything here is a pure function of the spec, so any
process (a Dask worker included) rebuilds the same systems and the same input columns.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from ..engine.ensemble import average_window_start
from ..engine.layout import GLOBAL_FIELDS, INT_FIELDS, SLEIGH_FIELDS
from ..params import SLEIGH_PARAMS, System, build_system, default_theta0
from .spec import GridAxis, RandomAxis, SweepSpec
from .values import SpecError, sleigh_axis

DRAW_BLOCK = 4096  # random draws are made (and kept) this many rows at a time
REPRESENTATIVE_ALL = 1000  # validation builds every value of an axis this long or shorter
PERIOD_PARAMS = ("beta", "Omega", "K", "M")  # the forcing period depends on these alone


class Tasks:
    """The tasks of a sweep: systems, input columns and the result schema.

    Nothing is materialised for the whole sweep: a grid value is computed from its index, and
    random draws are made a block of rows at a time (the block in use is kept), so a task of a
    large sweep costs the same as one of a small sweep.
    """

    def __init__(self, spec: SweepSpec) -> None:
        self.spec = spec
        self.n_max: int = spec.n_max  # type: ignore[attr-defined]
        self.shape = tuple(len(a) for a in spec.axes)
        self._blocks: dict[int, tuple[int, np.ndarray]] = {}  # axis position -> (first, rows)

    def _value(self, pos: int, i: int) -> Any:
        """Value ``i`` of axis ``pos``: a grid value, or a row (per-sleigh) or value of draws."""
        axis = self.spec.axes[pos]
        if isinstance(axis, GridAxis):
            return axis.value(i)
        first, rows = self._blocks.get(pos, (0, None))
        if rows is None or not first <= i < first + len(rows):
            first = i - i % DRAW_BLOCK
            rows = axis.draw_rows(first, min(first + DRAW_BLOCK, axis.samples), self.n_max)
            self._blocks[pos] = (first, rows)
        return rows[i - first]

    def __len__(self) -> int:
        return self.spec.n_tasks

    @property
    def n_chunks(self) -> int:
        """The number of chunks of the sweep."""
        return self.spec.n_chunks

    def chunk_range(self, chunk: int) -> range:
        """The task indices of ``chunk``.

        Raises
        ------
        ValueError
            If ``chunk`` is not in ``[0, n_chunks)``.
        """
        if not 0 <= chunk < self.n_chunks:
            raise ValueError(f"`chunk` must be in [0, {self.n_chunks}), got {chunk}")
        cs = self.spec.chunk_size
        return range(chunk * cs, min((chunk + 1) * cs, len(self)))

    def axis_indices(self, k: int) -> tuple[int, ...]:
        """The index on every axis of task ``k`` (``numpy.unravel_index`` order, any size)."""
        if not self.spec.axes:
            return ()
        if self.spec.combine == "zip":
            return (k,) * len(self.spec.axes)
        out = []
        for m in reversed(self.shape):
            k, i = divmod(k, m)
            out.append(i)
        return tuple(reversed(out))

    # -- one task ------------------------------------------------------------------------
    def _assignment(self, k: int, override: dict[int, Any] | None = None
                    ) -> tuple[int, str, dict[str, Any], dict[str, Any]]:
        """``(n, model, build_system kwargs, input columns)`` of task ``k`` (``override``: axis
        position -> value to use instead of the task's)."""
        sysspec = self.spec.system
        n, model = sysspec.n_sleighs, sysspec.model
        kwargs: dict[str, Any] = {k_: list(v) if isinstance(v, tuple) else v
                                  for k_, v in sysspec.params.items()}
        picked: list[tuple[Any, Any, int]] = []
        for pos, (axis, i) in enumerate(zip(self.spec.axes, self.axis_indices(k), strict=True)):
            v = override[pos] if override and pos in override else self._value(pos, i)
            if axis.name == "n_sleighs":
                n = int(v)
            elif axis.name == "model":
                model = v
            else:
                picked.append((axis, v, i))
        cols: dict[str, Any] = {}
        for axis, v, i in picked:
            name = axis.name
            sa = sleigh_axis(name)
            if sa is not None:  # one sleigh's value: the others keep the base system's
                base_name, j = sa
                if j > n:
                    raise ValueError(f"`axes.{name}` addresses sleigh {j}, but the task has "
                                     f"{n} sleighs")
                base = kwargs.get(base_name)
                if base is None:
                    base = default_theta0(n) if base_name == "theta0" else \
                        SLEIGH_PARAMS[base_name].default
                per = list(base) if isinstance(base, list) else [base] * n
                per[j - 1] = float(v)
                kwargs[base_name] = per
                cols[name] = float(v)
                if isinstance(axis, RandomAxis):
                    cols[f"{name}_draw"] = i
                continue
            if isinstance(axis, RandomAxis) and axis.per_sleigh:
                value: Any = [float(x) for x in v[:n]]
            elif isinstance(axis, RandomAxis):
                value = float(v)
            else:
                value = list(v) if isinstance(v, tuple) else v
            kwargs[name] = value
            if name in SLEIGH_PARAMS:
                per = value if isinstance(value, list) else [value] * n
                for j in range(self.n_max):
                    cols[f"{name}_{j + 1}"] = float(per[j]) if j < len(per) else math.nan
            else:
                cols[name] = float(value)
            if isinstance(axis, RandomAxis):
                cols[f"{name}_draw"] = i
        return n, model, kwargs, cols

    def system(self, k: int) -> System:
        """The :class:`~sleighsync.params.System` of task ``k``: the spec's system with the task's
        axis values (validated by :func:`~sleighsync.params.build_system`)."""
        n, model, kwargs, _ = self._assignment(k)
        dphi = kwargs.pop("dphi", None)
        return build_system(n_sleighs=n, model=model, dphi=dphi, **kwargs)

    # -- one chunk -----------------------------------------------------------------------
    def systems(self, chunk: int) -> list[System]:
        """The systems of every task of ``chunk``, in task order."""
        return [self.system(k) for k in self.chunk_range(chunk)]

    def inputs(self, chunk: int) -> pd.DataFrame:
        """``task`` and the swept input columns of every task in ``chunk``."""
        rows = [{"task": k, **self._assignment(k)[3]} for k in self.chunk_range(chunk)]
        return pd.DataFrame(rows)

    def frame(self, chunk: int, summary: pd.DataFrame) -> pd.DataFrame:
        """Join the inputs of ``chunk`` and its ensemble summary table into the stored schema."""
        inputs = self.inputs(chunk)
        if len(summary) != len(inputs):
            raise ValueError(f"chunk {chunk}: {len(summary)} summary rows for {len(inputs)} tasks")
        summary = summary.drop(columns=[c for c in summary.columns if c in inputs.columns])
        df = pd.concat([inputs, summary.reset_index(drop=True)], axis=1)
        schema = self.schema()
        df = df.reindex(columns=schema.names)
        for f in schema:
            if pa.types.is_integer(f.type):
                df[f.name] = df[f.name].astype("int64")
            elif pa.types.is_boolean(f.type):
                df[f.name] = df[f.name].astype(bool)
            elif pa.types.is_floating(f.type):
                df[f.name] = df[f.name].astype("float64")
            else:
                df[f.name] = df[f.name].astype(object)
        return df

    def schema(self) -> pa.Schema:
        """Columns of the result table: task, swept inputs, then every summary field."""
        fields: list[pa.Field] = [pa.field("task", pa.int64())]
        for axis in self.spec.axes:
            if axis.name in ("n_sleighs", "model"):
                continue  # the summary carries them
            if axis.name in SLEIGH_PARAMS:
                fields += [pa.field(f"{axis.name}_{j + 1}", pa.float64())
                           for j in range(self.n_max)]
            else:
                fields.append(pa.field(axis.name, pa.float64()))
            if isinstance(axis, RandomAxis):
                fields.append(pa.field(f"{axis.name}_draw", pa.int64()))
        fields += [pa.field("n_sleighs", pa.int64()), pa.field("model", pa.string()),
                   pa.field("status", pa.string())]
        for j in range(self.n_max):
            fields += [pa.field(f"{name}_{j + 1}", pa.float64()) for name in SLEIGH_FIELDS]
        fields += [pa.field(name, pa.int64() if name in INT_FIELDS else pa.float64())
                   for name in GLOBAL_FIELDS]
        if self.n_max >= 2:
            fields.append(pa.field("heading_difference", pa.float64()))
        fields += [pa.field("steady_state", pa.string()), pa.field("converged", pa.bool_()),
                   pa.field("quality", pa.string()), pa.field("average_periods", pa.int64())]
        return pa.schema(fields)

    # -- validation ----------------------------------------------------------------------
    def _representative_indices(self, pos: int) -> list[int]:
        """Indices of axis ``pos`` whose systems validation builds: all of a small axis or of
        explicit values; of a long range its ends (values are monotonic in the index); of many
        draws the first and last (their bounds are checked analytically by the spec)."""
        axis = self.spec.axes[pos]
        m = self.shape[pos]
        if m <= REPRESENTATIVE_ALL or (isinstance(axis, GridAxis) and not axis.ranged):
            return list(range(m))
        return sorted({0, m - 2, m - 1})

    def representative(self) -> list[int]:
        """Tasks that together use every value of every axis (at most the ends of a long one),
        plus the first and last task."""
        ks = {0, len(self) - 1}
        if not self.shape:
            return [0]
        if self.spec.combine == "zip":
            for pos in range(len(self.shape)):
                ks.update(self._representative_indices(pos))
            return sorted(ks)
        base = [0] * len(self.shape)
        for pos in range(len(self.shape)):
            for i in self._representative_indices(pos):
                idx = list(base)
                idx[pos] = i
                k = 0
                for j, m in zip(idx, self.shape, strict=True):
                    k = k * m + j
                ks.add(k)
        return sorted(ks)

    def validate(self) -> None:
        """Build the representative systems; a value that cannot make a system is a spec error.

        Raises :class:`SpecError` naming the task and the reason (e.g. a per-sleigh list of the
        wrong length for an ``n_sleighs`` value, or an averaging window that does not fit).
        """
        sysspec = self.spec.system
        prefix = f"{self.spec.source}: " if self.spec.source else ""
        checks: list[tuple[int, dict[int, Any] | None, str | None]] = [
            (k, None, None) for k in self.representative()]
        # many draws of a parameter that sets the forcing period: the averaging window must fit
        # for the extreme periods, which the ends of the range give (the period is monotonic)
        for pos, axis in enumerate(self.spec.axes):
            if isinstance(axis, RandomAxis) and axis.samples > REPRESENTATIVE_ALL \
                    and axis.name in PERIOD_PARAMS:
                for end, v in zip(("low", "high"), axis.uniform, strict=True):
                    checks.append((0, {pos: v}, f"axes.{axis.name}.uniform {end} end"))
        for k, override, label in checks:
            try:
                n, model, kwargs, _ = self._assignment(k, override)
                dphi = kwargs.pop("dphi", None)
                s = build_system(n_sleighs=n, model=model, dphi=dphi, **kwargs)
                average_window_start(s, sysspec.run_length, sysspec.average_periods)
                if sysspec.steady:
                    s.require_periodic_forcing("`system.steady` = true")
            except ValueError as exc:
                where = label or ", ".join(f"{a.name}[{i}]" for a, i in
                                           zip(self.spec.axes, self.axis_indices(k), strict=True))
                raise SpecError(f"{prefix}task {k}" + (f" ({where})" if where else "")
                                + f": {exc}") from None


__all__ = ["GridAxis", "RandomAxis", "Tasks"]
