"""Step-size control: one PI controller for every model (and, written out, for the C engine).

Hairer & Wanner's DOPRI5 choice (Solving ODEs I, section II.4; Gustafsson's PI control):
after an accepted step with error norm ``err`` the next length is
``h * 0.9 * err**-0.17 * err_old**0.04``, limited to a growth of 5 and to ``h_max``; after a
rejected one ``h * max(0.2, 0.9 * err**-0.2)``. The memory ``err_old`` (at least 1e-4) damps
the oscillation of a pure I controller on smooth stretches.

A step shortened to end exactly at an advance's end does not shrink the next one: the length
it would have taken is kept, so that a caller advancing 1 ms at a time (the simulated device)
takes the steps a long advance would. :func:`integrate_plain` is the driver loop of a system
without events (the fixed axle); the models with events have their own loops around the same
controller.
"""

from __future__ import annotations

from sim_backend.model.errors import ModelError

from .step import Deriv, StepFn, Tolerance, Vec

EPS = 2.220446049250313e-16
SAFETY = 0.9
GROW_MAX = 5.0
SHRINK_MIN = 0.2
ALPHA = 0.17  # 1/5 - 0.75*BETA
BETA = 0.04


class StepControl:
    """The length ``h`` of the next step to try, updated from each step's error norm."""

    __slots__ = ("err_old", "h", "h_max")

    def __init__(self, h: float, h_max: float) -> None:
        self.h = min(h, h_max)
        self.h_max = h_max
        self.err_old = 1e-4

    def accepted(self, h: float, err: float, h_wanted: float | None = None) -> float:
        """The next length after an accepted step of ``h`` (``h_wanted``: before it was cut
        short to end an advance); also stored in ``self.h``."""
        fac = GROW_MAX if err < 1e-12 else min(GROW_MAX, SAFETY * err**-ALPHA * self.err_old**BETA)
        self.err_old = err if err > 1e-4 else 1e-4
        h_next = min(self.h_max, h * fac)
        if h_wanted is not None and h_next < h_wanted:
            h_next = h_wanted
        self.h = h_next
        return h_next

    def rejected(self, h: float, err: float, t: float) -> float:
        """The next length after a rejected step (``err > 1`` or NaN); ModelError on underflow."""
        fac = SHRINK_MIN if err != err else max(SHRINK_MIN, SAFETY * err**-0.2)
        self.h = h * fac
        if self.h < 64.0 * EPS * max(1.0, abs(t)):
            raise ModelError(underflow_message(t))
        return self.h


def underflow_message(t: float) -> str:
    """The ModelError text of a step size that fell below rounding at t."""
    return f"step size underflow at t = {t:.6f} s: the equations are stiff or singular here"


def integrate_plain(
    step_fn: StepFn,
    f: Deriv,
    t: float,
    y: Vec,
    t_end: float,
    tol: Tolerance,
    control: StepControl,
    k1: Vec | None = None,
) -> tuple[Vec, Vec]:
    """Step a system without events from t to ``t_end`` exactly: ``(y(t_end), f there)``.

    ``k1`` is ``f(t, y)`` if known (the previous call's second value, while f is unchanged).
    """
    k = f(t, y) if k1 is None else k1
    while t < t_end:
        rem = t_end - t
        h_want = control.h
        truncated = h_want >= rem
        h = rem if truncated else h_want
        st = step_fn(f, t, y, h, k, tol, None)
        if not st.err <= 1.0:
            control.rejected(h, st.err, t)
            continue
        control.accepted(h, st.err, h_want if truncated else None)
        t = t_end if truncated else t + h
        y, k = st.y, st.k7
    return y, k
