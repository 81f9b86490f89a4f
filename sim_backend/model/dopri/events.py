"""Event location: one root finder (Illinois regula falsi) and where a switching function
reaches zero inside a step, on the step's length.

A model's switching function ``g`` is positive while its mode lasts (``s*v`` in a slide,
``mu*N - |F|`` in stick, ...). When a step ends with ``g <= 0`` the event lies inside it;
:func:`locate` finds the step length at which it happens, first on the step's continuous
extension (no Runge-Kutta steps), then with real steps in a narrow bracket around that guess,
until the bracket is a few ulps of t wide (Newton's method instead where the function's slope is
known in closed form). The step returned ends *just past* the root
(``g <= 0`` there), so the new mode starts on the discrete solution itself, on the switching
surface to rounding. A function that dips below zero and comes back within one step has the
same sign at both ends; :func:`find_dip` screens for that from the end values and slopes.
"""

from __future__ import annotations

from collections.abc import Callable

from .control import EPS
from .step import Step, Vec


def illinois(
    f: Callable[[float], float],
    lo: float,
    flo: float,
    hi: float,
    fhi: float,
    width: float,
    iterations: int = 100,
) -> tuple[float, float, float, float]:
    """Illinois regula falsi on ``[lo, hi]`` with ``f(lo) > 0 >= f(hi)``, until the bracket is
    at most ``width`` wide (or f is 0): the final ``(lo, f(lo), hi, f(hi))``."""
    side = 0
    for _ in range(iterations):
        if hi - lo <= width or fhi == 0.0:
            break
        mid = (lo * fhi - hi * flo) / (fhi - flo)
        if not lo < mid < hi:
            mid = 0.5 * (lo + hi)
        fm = f(mid)
        if fm > 0.0:
            lo, flo = mid, fm
            if side == 1:
                fhi *= 0.5
            side = 1
        else:
            hi, fhi = mid, fm
            if side == -1:
                flo *= 0.5
            side = -1
    return lo, flo, hi, fhi


def locate(
    g: Callable[[Vec], float],
    trial: Callable[[float], Step],
    full: Step,
    g0: float,
    hi: Step | None = None,
    slope: Callable[[Step], float] | None = None,
) -> Step:
    """The step from ``full``'s start that ends just past the first zero of ``g``.

    ``g0 = g(full.y0) > 0``; ``hi`` (default ``full``) is a step from the same start with
    ``g(hi.y) <= 0``; ``trial(h)`` takes a real step of length h. The first guess is the root
    on ``full``'s continuous extension. Without ``slope``, real steps then narrow a bracket of
    1e-6 of the step around it (or the whole bracket, if that does not hold the root) by
    Illinois to 8 ulps of t. With ``slope`` (g's time derivative at a step's end, known in
    closed form) Newton's method on the step length refines the guess instead, kept inside the
    bracket, which saves two or three steps per event.
    """
    top = full if hi is None else hi
    h_full = full.h
    lo, glo = 0.0, max(g0, 1e-300)
    h_hi, ghi = top.h, g(top.y)
    best = top
    gb = min(ghi, g(full.at(h_hi)))
    guess = h_hi
    if gb <= 0.0:
        guess = illinois(lambda tau: g(full.at(tau)), 0.0, glo, h_hi, gb, 1e-9 * h_full, 60)[2]
    tol = 8.0 * EPS * max(1.0, abs(full.t) + h_full)
    if slope is not None:
        return _newton(g, slope, trial, guess, h_hi, best, tol)
    if gb <= 0.0:
        d = 1e-6 * h_full
        for edge in (max(lo, guess - d), min(h_hi, guess + d)):
            if lo < edge < h_hi:
                st = trial(edge)
                ge = g(st.y)
                if ge > 0.0:
                    lo, glo = edge, ge
                else:
                    h_hi, ghi, best = edge, ge, st
                    break
    steps = {h_hi: best}

    def on_step(hh: float) -> float:
        st = trial(hh)
        steps[hh] = st
        return g(st.y)

    h_root = illinois(on_step, lo, glo, h_hi, ghi, tol)[2]
    return steps[h_root]


def _newton(
    g: Callable[[Vec], float],
    slope: Callable[[Step], float],
    trial: Callable[[float], Step],
    h: float,
    h_hi: float,
    best: Step,
    tol: float,
) -> Step:
    """Safeguarded Newton on the step length from ``h`` in ``(0, h_hi]`` (``best``: the step
    of length h_hi, g <= 0 there): the step that ends within ``tol`` past the root."""
    h_lo = 0.0
    for _ in range(40):
        st = trial(h)
        gv = g(st.y)
        if gv <= 0.0:
            h_hi, best = h, st
        else:
            h_lo = h
        if gv == 0.0 or h_hi - h_lo <= tol:
            break
        dg = slope(st)
        nxt = h - gv / dg if dg != 0.0 else -1.0
        if abs(nxt - h) <= tol:
            if gv <= 0.0:
                break  # the root is within tol before this end
            nxt = h + tol  # within tol after it: step just past
        if not h_lo < nxt < h_hi:
            nxt = 0.5 * (h_lo + h_hi)
        h = nxt
    return best


def hermite_minimum(
    h: float, g0: float, g1: float, d0: float, d1: float
) -> tuple[float, float] | None:
    """Interior minimum ``(tau, value)`` of the cubic Hermite interpolant of g on [0, h], if any.

    Used to spot an event function that dips below zero and comes back within one step, which a
    sign test at the step ends would miss (a grazing stick-slip or a velocity that touches zero).
    Only called when ``d0 < 0 < d1``, so a minimum lies strictly inside.
    """
    # g(s) = g0 + s*(d0*h) + s^2*c2 + s^3*c3 with s in [0, 1]
    dd0, dd1 = d0 * h, d1 * h
    c2 = 3.0 * (g1 - g0) - 2.0 * dd0 - dd1
    c3 = 2.0 * (g0 - g1) + dd0 + dd1
    # g'(s) = dd0 + 2*c2*s + 3*c3*s^2 ; take the root where g' goes from - to +.
    qa, qb, qc = 3.0 * c3, 2.0 * c2, dd0
    if abs(qa) < 1e-300:
        if qb <= 0.0:
            return None
        s = -qc / qb
    else:
        disc = qb * qb - 4.0 * qa * qc
        if disc < 0.0:
            return None
        root = disc**0.5
        # the root with g'' = 2*c2 + 6*c3*s > 0
        s1 = (-qb + root) / (2.0 * qa)
        s2 = (-qb - root) / (2.0 * qa)
        s = s1 if qb + 2.0 * qa * s1 > 0.0 else s2
    if not 0.0 < s < 1.0:
        return None
    return s * h, g0 + s * (dd0 + s * (c2 + s * c3))


def find_dip(
    h: float,
    g0: float,
    g1: float,
    d0: float,
    d1: float,
    on_extension: Callable[[float], tuple[float, float]],
    on_step: Callable[[float], tuple[float, float, Step]],
) -> Step | None:
    """A real step inside (0, h) at whose end g (> 0 at both ends of the step) is <= 0, if any.

    ``g0, g1`` and ``d0, d1`` are g and its time derivative at the step's ends;
    ``on_extension(tau)`` gives ``(g, dg/dt)`` on the continuous extension, ``on_step(tau)``
    the same at the end of a real step of length tau, and that step. Only a function whose
    slope goes from - to + has an interior minimum; the cubic Hermite model of the step filters
    out minima far from zero; for the rest the minimum is found on the extension (Illinois on
    the slope) and, if it comes within a tenth of the end values, checked with real steps, the
    minimum's place refined by regula falsi on their slopes (the extension is only as accurate
    as the step).
    """
    if not d0 < 0.0 < d1:
        return None
    m = hermite_minimum(h, g0, g1, d0, d1)
    low = min(g0, g1)
    if m is not None and m[1] > 0.5 * low:
        return None
    _a, _da, tau, _db = illinois(lambda s: -on_extension(s)[1], 0.0, -d0, h, -d1, 1e-6 * h, 40)
    if on_extension(tau)[0] > 0.1 * low:
        return None
    a, da, b, db = 0.0, d0, h, d1
    for _ in range(4):
        g, dg, st = on_step(tau)
        if g <= 0.0:
            return st
        if dg > 0.0:
            b, db = tau, dg
        else:
            a, da = tau, dg
        nxt = b - db * (b - a) / (db - da)
        if abs(nxt - tau) <= 1e-9 * h:
            break
        tau = nxt
    return None
