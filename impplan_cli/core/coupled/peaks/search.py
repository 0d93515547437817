"""The global worst-case search of a modal form in pieces of bounded cost.

:class:`GridSearch` holds one modal form's grid (rows of ``Phi``, ``Phi'``, ``Phi''`` at
``t = h j``, :mod:`.worst_case`'s step ``h``) and runs the search of :mod:`.worst_case` with
the compiled pieces of :mod:`.search_kernels`, for one or more boxes on the same grid (the
exact worst case, and the position and velocity parts of the box, share every row).
:meth:`GridSearch.steps` is a generator that yields after each piece: ``chunk`` grid points,
or one axis; a caller that advances it once per control step spends a bounded time per step
(the online planner, :mod:`..online`), and :func:`run` drives it to the end at once
(:func:`~.worst_case.modal_worst_case`). The grid grows with the horizon as the Python search
does (the tail's energy bound), computing only the new points.
"""

from __future__ import annotations

import math
from collections.abc import Generator
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from impplan_cli.core.coupled import modal_kernels
from impplan_cli.core.coupled.matrices import N_AXES, ModalForm
from impplan_cli.core.coupled.peaks import search_kernels

FloatArray = NDArray[np.float64]
T = TypeVar("T")
Steps = Generator[None, None, T]

CELL = 0.05
"""Grid step times the largest eigenvalue modulus."""
HORIZON = 10.0
"""First horizon, in slowest time constants."""
GROW = 1.5
MAX_POINTS = 400_000
"""Grid points at most (see :data:`~.worst_case.MAX_POINTS`)."""
CHUNK = 32
"""Grid points per piece of rows (about 15-20 us compiled on the benchmark machine)."""


def run(steps: Steps[T]) -> T:
    """Drive a generator of pieces to its end; its result."""
    while True:
        try:
            next(steps)
        except StopIteration as done:
            return done.value  # type: ignore[no-any-return]


def time_scales(form: ModalForm) -> tuple[float, float]:
    """``(fast, slow)``: the largest eigenvalue modulus and the slowest decay rate, 1/s."""
    w, z = form.w, form.zeta
    if not w.min() > 0.0:
        raise ValueError("the stiffness is not positive definite")
    if z < 1.0:
        return float(w.max()), float(z * w.min())
    r = math.sqrt(z * z - 1.0)
    return float((z + r) * w.max()), float((z - r) * w.min())


class TooManyPoints(ValueError):
    """The horizon would need more than :data:`MAX_POINTS` grid points."""

    def __init__(self, fast: float, slow: float, n: int) -> None:
        super().__init__(fast, slow, n)
        self.fast, self.slow, self.n = fast, slow, n


class Workspace:
    """Grid arrays kept from one search to the next (one search at a time uses them).

    A caller that runs many searches (the online planner) keeps one, so that a search's
    pieces neither allocate nor touch fresh memory (tens of microseconds per megabyte in
    page faults) nor free it at the end.
    """

    def __init__(self) -> None:
        self.pos = self.vel = self.acc = np.empty((0, N_AXES, 2 * N_AXES))


class GridSearch:
    """The grid of one modal form, computed as far as the searches so far needed it.

    Args:
        form: The modal form (``w``, ``C``, ``zeta``, ``lam``, ``K``).
        chunk: Grid points per piece of :meth:`steps`.
        workspace: Arrays to reuse (:class:`Workspace`), or None for new ones.
    """

    def __init__(
        self, form: ModalForm, chunk: int = CHUNK, workspace: Workspace | None = None
    ) -> None:
        self.form = form
        self.chunk = int(chunk)
        self.fast, self.slow = time_scales(form)
        self.h = CELL / self.fast
        self.n0 = math.ceil(HORIZON / (self.slow * self.h)) + 2
        self.done = 0
        self.t = np.empty(0)
        self.pos = self.vel = self.acc = np.empty((0, N_AXES, 2 * N_AXES))
        self._ws = workspace
        # the arrays are allocated in the first piece of rows

    def _alloc(self, cap: int) -> None:
        """Room for ``cap`` grid points, the rows so far kept."""
        ws = self._ws
        if ws is not None and len(ws.pos) >= cap:
            pos, vel, acc = ws.pos[:cap], ws.vel[:cap], ws.acc[:cap]
        else:
            shape = (cap, N_AXES, 2 * N_AXES)
            pos, vel, acc = np.empty(shape), np.empty(shape), np.empty(shape)
            if ws is not None:
                ws.pos, ws.vel, ws.acc = pos, vel, acc
        done = self.done
        if done and not np.may_share_memory(pos, self.pos):
            pos[:done], vel[:done], acc[:done] = self.pos[:done], self.vel[:done], self.acc[:done]
        self.pos, self.vel, self.acc = pos, vel, acc
        self.t = np.asarray(self.h * np.arange(cap), np.float64)

    def _rows(self, n: int) -> Steps[None]:
        """The rows up to ``n`` points, ``chunk`` points per piece."""
        if n > MAX_POINTS:
            raise TooManyPoints(self.fast, self.slow, n)
        if not len(self.t):
            self._alloc(math.ceil(self.n0 * GROW * GROW) + 1)
            yield
        if n > len(self.t):
            self._alloc(math.ceil(n * GROW))
            yield
        form = self.form
        while self.done < n:
            hi = min(self.done + self.chunk, n)
            lo = self.done
            modal_kernels.modal_rows_into(
                self.t[lo:hi], form.w, form.C, form.zeta,
                self.pos[lo:hi], self.vel[lo:hi], self.acc[lo:hi],
            )  # fmt: skip
            self.done = hi
            yield

    def _tail(self, n: int, beta: FloatArray) -> FloatArray:
        """(6,) the energy bound of ``|x_i|`` after ``t[n - 1]`` (:mod:`.worst_case`)."""
        out = np.empty(N_AXES)
        form = self.form
        search_kernels.tail_into(
            self.pos[n - 1], self.vel[n - 1], form.K, form.lam, form.P, form.w, beta, out
        )
        return out

    def steps(self, beta: FloatArray) -> Steps[tuple[FloatArray, FloatArray, float]]:
        """The search for the box ``beta`` (12,), one piece per ``next``.

        Returns (as the generator's value) ``(values, corners, horizon)``: ``values`` (6, 4)
        ``peak, t_peak, local, t_local`` per axis, ``corners`` (6, 2, 12) ``corner`` and
        ``local_corner``, and the time searched, s.
        """
        form, h = self.form, self.h
        n = self.n0
        values = np.empty((N_AXES, 4))
        corners = np.empty((N_AXES, 2, 2 * N_AXES))
        sums_done = 0
        f = v = a = np.empty((0, N_AXES))
        while True:
            yield from self._rows(n)
            if len(f) < n:
                cap = len(self.t)
                f_new, v_new, a_new = (np.empty((cap, N_AXES)) for _ in range(3))
                f_new[:sums_done], v_new[:sums_done] = f[:sums_done], v[:sums_done]
                a_new[:sums_done] = a[:sums_done]
                f, v, a = f_new, v_new, a_new
            while sums_done < n:  # about a quarter of a row's cost per point: twice the points
                hi = min(sums_done + 2 * self.chunk, n)
                search_kernels.sums_into(self.pos, self.vel, self.acc, beta, sums_done, hi, f, v, a)
                sums_done = hi
                yield
            for i in range(N_AXES):
                search_kernels.axis_into(
                    self.t, self.pos, self.vel, f, v, a, n, h, i, beta,
                    form.w, form.C, form.zeta, values[i], corners[i],
                )  # fmt: skip
                yield
            done = bool(np.all(self._tail(n, beta) <= values[:, 0]))
            yield
            if done:
                return values, corners, float(self.t[n - 1])
            n = math.ceil(n * GROW)
