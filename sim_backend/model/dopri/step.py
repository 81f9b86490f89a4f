"""One Dormand-Prince 5(4) step over ``f(t, y)`` and its continuous extension.

The state is a list of plain floats, the derivative a function ``f(t, y) -> list``: for the
models' small states (2 to 10 components) lists are much faster than arrays. The step is
written out once per state size from :data:`_TEMPLATE` (:func:`stepper`), one line per stage
with a scalar per component, because a loop or comprehension per stage doubles the cost of a
step at these sizes. The stages are combined in the same order as in ``planar_native.c``, so
that the C step agrees with this one to a few ulps. A component whose derivative is exactly 0
in every stage stays bit for bit as it was (``u + h*0.0 == u``): that is how a case in stick
does not creep.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import cache

from . import tableau
from .tableau import dense_weights

Vec = list[float]
Deriv = Callable[[float, Vec], Vec]
"""The right-hand side ``f(t, y)``."""
Tolerance = Callable[[Vec, Vec], Sequence[float]]
"""``tol(y0, y1)``: per component ``atol + rtol*scale`` (the model chooses the scales)."""
Project = Callable[[Vec], None]
"""Puts a step's end (in place) back on a constraint before its last stage (a pivot's foot)."""


class Step:
    """One step of length ``h`` from ``(t, y0)``: the end ``y``, the error norm ``err``.

    ``err`` is the max over the components of the embedded error estimate divided by the
    tolerance (NaN if any is NaN); the step is acceptable when ``err <= 1``. ``k7`` is
    ``f(t + h, y)``, the next step's first stage (first same as last).
    """

    __slots__ = ("err", "h", "k1", "k3", "k4", "k5", "k6", "k7", "project", "t", "y", "y0")

    def __init__(
        self,
        t: float,
        h: float,
        y0: Vec,
        y: Vec,
        stages: tuple[Vec, Vec, Vec, Vec, Vec, Vec],
        err: float,
        project: Project | None,
    ) -> None:
        self.t, self.h, self.y0, self.y, self.err, self.project = t, h, y0, y, err, project
        self.k1, self.k3, self.k4, self.k5, self.k6, self.k7 = stages

    def at(self, tau: float) -> Vec:
        """The continuous extension (Shampine's quartic) at ``t + tau``, tau in [0, h]."""
        h = self.h
        w1, w3, w4, w5, w6, w7 = dense_weights(tau / h)
        out = [
            u + h * (w1 * a + w3 * c + w4 * d + w5 * e + w6 * g + w7 * o)
            for u, a, c, d, e, g, o in zip(
                self.y0, self.k1, self.k3, self.k4, self.k5, self.k6, self.k7, strict=True
            )
        ]
        if self.project is not None:
            self.project(out)
        return out

    def component_at(self, i: int, tau: float) -> float:
        """Component ``i`` of :meth:`at` (no projection)."""
        h = self.h
        w1, w3, w4, w5, w6, w7 = dense_weights(tau / h)
        return self.y0[i] + h * (
            w1 * self.k1[i]
            + w3 * self.k3[i]
            + w4 * self.k4[i]
            + w5 * self.k5[i]
            + w6 * self.k6[i]
            + w7 * self.k7[i]
        )


StepFn = Callable[[Deriv, float, Vec, float, Vec, Tolerance, "Project | None"], Step]
"""``step(f, t, y, h, k1, tol, project)``: see :func:`dopri_step`."""

# Stage i's argument is y + h*sum_j A_ij*k_j; the names k1..k7 of the paper's tableau are the
# letters a, b, c, d, e, g, o here (per component: a0, a1, ...), so the template reads as the
# formulas do.
_STAGES = (
    ("b", "C2", (("a", "A21"),)),
    ("c", "C3", (("a", "A31"), ("b", "A32"))),
    ("d", "C4", (("a", "A41"), ("b", "A42"), ("c", "A43"))),
    ("e", "C5", (("a", "A51"), ("b", "A52"), ("c", "A53"), ("d", "A54"))),
    ("g", "", (("a", "A61"), ("b", "A62"), ("c", "A63"), ("d", "A64"), ("e", "A65"))),
)
_SOLUTION = (("a", "B1"), ("c", "B3"), ("d", "B4"), ("e", "B5"), ("g", "B6"))
_ERROR = (("a", "E1"), ("c", "E3"), ("d", "E4"), ("e", "E5"), ("g", "E6"), ("o", "E7"))


def _source(n: int) -> str:
    """The step for states of n components, written out (what :func:`stepper` compiles)."""

    def names(letter: str) -> str:
        return "".join(f"{letter}{i}, " for i in range(n))

    def combo(i: int, terms: tuple[tuple[str, str], ...]) -> str:
        return f"y{i} + h * (" + " + ".join(f"{c} * {k}{i}" for k, c in terms) + ")"

    lines = [
        "def step(f, t, y, h, k1, tol, project):",
        f"    {names('y')}= y",
        f"    {names('a')}= k1",
    ]
    for letter, c, terms in _STAGES:
        args = ", ".join(combo(i, terms) for i in range(n))
        when = f"t + {c} * h" if c else "t + h"
        lines.append(f"    k{letter} = f({when}, [{args}])")
        lines.append(f"    {names(letter)}= k{letter}")
    lines.append("    y5 = [" + ", ".join(combo(i, _SOLUTION) for i in range(n)) + "]")
    lines.append("    if project is not None:")
    lines.append("        project(y5)")
    lines.append("    ko = f(t + h, y5)")
    lines.append(f"    {names('o')}= ko")
    lines.append("    s = tol(y, y5)")
    lines.append("    err = 0.0")
    for i in range(n):
        estimate = " + ".join(f"{c} * {k}{i}" for k, c in _ERROR)
        lines.append(f"    v = abs(h * ({estimate})) / s[{i}]")
        lines.append("    if v > err or v != v:")
        lines.append("        err = v")
    lines.append("    return Step(t, h, y, y5, (k1, kc, kd, ke, kg, ko), err, project)")
    return "\n".join(lines) + "\n"


@cache
def stepper(n: int) -> StepFn:
    """The Dormand-Prince step for states of ``n`` components (compiled once per size)."""
    if n < 1:
        raise ValueError("a state has at least one component")
    namespace: dict[str, object] = {k: v for k, v in vars(tableau).items() if k.isupper()}
    namespace["Step"] = Step
    exec(compile(_source(n), f"<dopri step, {n} components>", "exec"), namespace)
    fn = namespace["step"]
    assert callable(fn)
    return fn


def dopri_step(
    f: Deriv,
    t: float,
    y: Vec,
    h: float,
    k1: Vec,
    tol: Tolerance,
    project: Project | None = None,
) -> Step:
    """One Dormand-Prince 5(4) step of length ``h`` from ``(t, y)`` with ``k1 = f(t, y)``.

    ``tol(y, y_end)`` gives each component's ``atol + rtol*scale``; ``project`` (if given) puts
    the end back on a constraint before ``f`` is evaluated there. A hot loop takes
    ``stepper(len(y))`` once instead.
    """
    return stepper(len(y))(f, t, y, h, k1, tol, project)
