"""Least squares with a few global unknowns and many small local blocks; profile intervals.

Both fits have that shape: the rig's parameters (mu, M0, k) are shared by all the data, and each
stick phase or shooting segment adds its own start state, seen only by its own rows. The normal
equations are reduced to the globals by eliminating each block (a Schur complement), so the cost
is linear in the number of blocks, and the same reduction gives what the intervals need: the
globals' covariance and how every other unknown follows when one global is held at a value.

Intervals are profile-likelihood intervals (docs/identification.md says why): for a global p,
``P(c) = min chi2`` over every other unknown with p held at c, and the 95 % interval is where
``P(c) - chi2_min <= 3.84`` (times the fit's chi2 per degree of freedom when that exceeds 1, so
that a noise level set too low does not shrink the intervals). The search starts at the
quadratic model's ends, re-minimises the others at each trial value from the point the
quadratic model predicts with one Gauss-Newton step on the Jacobian of the optimum (skipped when
the linear model says it would gain less than a fiftieth of the tolerance), and moves the end by
a secant on the square root of the rise until it is within 5 % of 3.84.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .rundata import FloatArray

CHI2_95 = 3.841458820694124
"""The 95 % point of the chi-square distribution with one degree of freedom."""


@dataclass(frozen=True, slots=True)
class Block:
    """Residual rows ``rows`` that depend on a block's own unknowns, with their Jacobian."""

    rows: np.ndarray
    jac: FloatArray


class Problem(Protocol):
    """Weighted residuals (unit variance when the model is right) and their Jacobian."""

    def residuals(self, g: FloatArray, loc: Sequence[FloatArray]) -> FloatArray: ...

    def jacobian(
        self, g: FloatArray, loc: Sequence[FloatArray], r: FloatArray
    ) -> tuple[FloatArray, list[Block]]: ...


@dataclass(frozen=True, slots=True)
class Normal:
    """The reduced normal equations at one point: ``S dg = -b`` for the globals."""

    s: FloatArray
    b: FloatArray
    inv_ll: tuple[FloatArray, ...]
    h_lg: tuple[FloatArray, ...]
    g_l: tuple[FloatArray, ...]

    def step(self) -> tuple[FloatArray, list[FloatArray]]:
        """The Gauss-Newton step: globals, then each block's locals."""
        dg = -solve_scaled(self.s, self.b)
        return dg, self.locals_for(dg)

    def locals_for(self, dg: FloatArray) -> list[FloatArray]:
        """Each block's best local step once the globals move by ``dg``."""
        return [
            -(inv @ (gl + hlg @ dg))
            for inv, hlg, gl in zip(self.inv_ll, self.h_lg, self.g_l, strict=True)
        ]

    def locals_following(self, dg: FloatArray) -> list[FloatArray]:
        """How each block's locals follow a move ``dg`` of the globals (no step of their own)."""
        return [-(inv @ (hlg @ dg)) for inv, hlg in zip(self.inv_ll, self.h_lg, strict=True)]

    def decrease(self) -> float:
        """How much the full Gauss-Newton step would lower chi2 if the model were linear."""
        d = float(self.b @ solve_scaled(self.s, self.b))
        for inv, gl in zip(self.inv_ll, self.g_l, strict=True):
            d += float(gl @ inv @ gl)
        return d

    def covariance(self) -> FloatArray:
        """Covariance of the globals for unit residual variance (inverse of S)."""
        try:
            cov: FloatArray = np.asarray(np.linalg.inv(self.s), dtype=np.float64)
        except np.linalg.LinAlgError:
            cov = np.full_like(self.s, np.inf)
        return cov

    def follow(self, index: int) -> FloatArray:
        """How the globals move per unit move of global ``index`` (the others re-optimised)."""
        n = self.s.shape[0]
        others = [i for i in range(n) if i != index]
        out = np.zeros(n)
        out[index] = 1.0
        if others:
            out[others] = -solve_scaled(self.s[np.ix_(others, others)], self.s[others, index])
        return out


def solve_scaled(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a x = b`` for a symmetric positive (semi)definite a, equilibrated by its diagonal."""
    scale = np.sqrt(np.abs(np.diag(a)))
    scale[scale == 0.0] = 1.0
    a_s = a / np.outer(scale, scale)
    try:
        x = np.linalg.solve(a_s, b / scale)
    except np.linalg.LinAlgError:
        x = np.linalg.lstsq(a_s, b / scale, rcond=None)[0]
    out: FloatArray = x / scale
    return out


def normal_equations(
    r: FloatArray,
    jg: FloatArray,
    blocks: Sequence[Block],
    fixed: Sequence[int] = (),
    damping: float = 0.0,
) -> Normal:
    """Reduce ``[jg | blocks] d = -r`` to the globals (columns in ``fixed`` held still).

    ``damping`` is Levenberg-Marquardt's: every diagonal element of the normal matrix is
    multiplied by ``1 + damping``.
    """
    jg = jg.copy()
    jg[:, list(fixed)] = 0.0
    s = jg.T @ jg
    s[np.diag_indices_from(s)] *= 1.0 + damping
    for i in fixed:
        s[i, i] = 1.0
    b = jg.T @ r
    inv_ll: list[FloatArray] = []
    h_lg: list[FloatArray] = []
    g_l: list[FloatArray] = []
    for blk in blocks:
        jl = blk.jac
        jgb = jg[blk.rows]
        rb = r[blk.rows]
        h_ll = jl.T @ jl
        h_ll[np.diag_indices_from(h_ll)] *= 1.0 + damping
        try:
            inv = np.asarray(np.linalg.inv(h_ll), dtype=np.float64)
        except np.linalg.LinAlgError:
            inv = np.asarray(np.linalg.pinv(h_ll), dtype=np.float64)
        hlg = jl.T @ jgb
        gl = jl.T @ rb
        s = s - hlg.T @ inv @ hlg
        b = b - hlg.T @ inv @ gl
        inv_ll.append(inv)
        h_lg.append(hlg)
        g_l.append(gl)
    return Normal(s, b, tuple(inv_ll), tuple(h_lg), tuple(g_l))


@dataclass(frozen=True, slots=True)
class Solution:
    """The least-squares point, its residuals and the reduced normal equations there."""

    g: FloatArray
    loc: tuple[FloatArray, ...]
    r: FloatArray
    jg: FloatArray
    blocks: tuple[Block, ...]
    normal: Normal
    iterations: int
    converged: bool

    @property
    def chi2(self) -> float:
        """Sum of squared weighted residuals."""
        return float(self.r @ self.r)

    @property
    def dof(self) -> int:
        """Residuals minus unknowns (at least 1)."""
        n_loc = sum(int(x.size) for x in self.loc)
        return max(1, int(self.r.size) - int(self.g.size) - n_loc)

    @property
    def variance_scale(self) -> float:
        """chi2 per degree of freedom, at least 1: what the intervals are widened by."""
        return max(1.0, self.chi2 / self.dof)

    def standard_errors(self) -> FloatArray:
        """The quadratic model's standard errors of the globals (scaled)."""
        cov = self.normal.covariance()
        se: FloatArray = np.sqrt(np.abs(np.diag(cov)) * self.variance_scale)
        return se


def _add(loc: Sequence[FloatArray], d: Sequence[FloatArray]) -> tuple[FloatArray, ...]:
    return tuple(a + b for a, b in zip(loc, d, strict=True))


def gauss_newton(
    problem: Problem,
    g0: FloatArray,
    loc0: Sequence[FloatArray],
    *,
    max_iter: int = 8,
    tol_chi2: float = 0.05,
    linear_chi2: float = 2.0,
    progress: Callable[[str], None] | None = None,
) -> Solution:
    """Levenberg-Marquardt, until a step would lower chi2 by less than ``tol_chi2``.

    The test needs no extra model evaluation: the linear model's predicted decrease at the
    current point (:meth:`Normal.decrease`) says whether another step is worth taking; an
    undamped step predicted to gain less than ``linear_chi2`` ends the iteration with the
    Jacobian it was taken on (in that regime it lands on the minimum and the Jacobian hardly
    changes over it). At most ``max_iter`` Jacobians.
    """
    g = np.asarray(g0, dtype=np.float64).copy()
    loc = tuple(np.asarray(x, dtype=np.float64).copy() for x in loc0)
    r = problem.residuals(g, loc)
    cost = float(r @ r)
    converged = False
    damping = 0.0
    it = 0
    for it in range(1, max_iter + 1):
        jg, blocks = problem.jacobian(g, loc, r)
        normal = normal_equations(r, jg, blocks)
        predicted = normal.decrease()
        if predicted <= tol_chi2:
            converged = True
            break
        accepted = False
        c_try = math.inf
        for _ in range(8):
            nrm = normal if damping == 0.0 else normal_equations(r, jg, blocks, damping=damping)
            dg, dl = nrm.step()
            g_try = g + dg
            loc_try = _add(loc, dl)
            r_try = problem.residuals(g_try, loc_try)
            with np.errstate(over="ignore", invalid="ignore"):
                c_try = float(r_try @ r_try)
            if math.isfinite(c_try) and c_try < cost:
                accepted = True
                break
            damping = 1e-3 if damping == 0.0 else damping * 10.0
        if progress is not None:
            progress(f"iteration {it}: chi2 {cost:.6g} -> {c_try:.6g}")
        if not accepted:
            break
        linear = damping == 0.0 and predicted <= linear_chi2
        stalled = cost - c_try <= tol_chi2
        g, loc, r, cost = g_try, loc_try, r_try, c_try
        damping = 0.0 if damping <= 1e-3 else damping / 10.0
        if linear or stalled:
            # stalled: the step gained less than the tolerance although the linear model
            # promised more (a Jacobian from differences of a model with events): done.
            converged = True
            break
    else:
        jg, blocks = problem.jacobian(g, loc, r)
        normal = normal_equations(r, jg, blocks)
        converged = normal.decrease() <= tol_chi2
    return Solution(g, loc, r, jg, tuple(blocks), normal, it, converged)


@dataclass(frozen=True, slots=True)
class Interval:
    """A 95 % profile interval; an end is infinite where the profile never rose far enough."""

    low: float
    high: float
    evaluations: int

    @property
    def bounded(self) -> bool:
        """Whether both ends were found."""
        return math.isfinite(self.low) and math.isfinite(self.high)


def profile_interval(
    problem: Problem,
    sol: Solution,
    index: int,
    *,
    lower_bound: float = -math.inf,
    max_trials: int = 6,
    rel_tol: float = 0.05,
) -> Interval:
    """The 95 % profile-likelihood interval of global ``index`` (see the module docstring)."""
    scale2 = sol.variance_scale
    target = CHI2_95 * scale2
    se = float(sol.standard_errors()[index])
    g_hat = float(sol.g[index])
    if not (math.isfinite(se) and se > 0.0):
        return Interval(-math.inf, math.inf, 0)
    follow = sol.normal.follow(index)
    ends = []
    evals = 0
    for side in (-1.0, 1.0):
        dist = 1.96 * se
        end = math.nan
        lo_ok = 0.0  # largest distance known to lie inside
        hi_bad = math.inf  # smallest distance known to lie outside
        for _ in range(max_trials):
            c = g_hat + side * dist
            if c < lower_bound:
                dist = (g_hat - lower_bound) if side < 0 else dist
                c = g_hat + side * dist
                if dist <= 0.0:
                    break
            rise = _profile_rise(problem, sol, follow, index, side * dist, 0.2 * rel_tol * target)
            evals += 1
            if rise is None:  # the model failed there: outside
                hi_bad = min(hi_bad, dist)
                dist = 0.5 * (lo_ok + dist)
                continue
            if abs(rise - target) <= rel_tol * target:
                end = dist
                break
            if rise < target:
                lo_ok = max(lo_ok, dist)
            else:
                hi_bad = min(hi_bad, dist)
            new = dist * math.sqrt(target / rise) if rise > 0.0 else 4.0 * dist
            new = min(new, 4.0 * dist)
            if math.isfinite(hi_bad) and new >= hi_bad:
                new = 0.5 * (max(lo_ok, dist if rise < target else lo_ok) + hi_bad)
            if new <= lo_ok:
                new = 0.5 * (lo_ok + (hi_bad if math.isfinite(hi_bad) else 2.0 * lo_ok))
            dist = new
        if math.isnan(end):
            # Not converged (a profile with kinks, or noisy at this scale): never narrower
            # than the quadratic model's end nor than the farthest distance found inside;
            # open if nothing beyond was found to lie outside.
            end = max(hi_bad, lo_ok, 1.96 * se) if math.isfinite(hi_bad) else math.inf
            if side < 0 and g_hat - end <= lower_bound:
                end = g_hat - lower_bound
        ends.append(g_hat + side * end)
    return Interval(min(ends), max(ends), evals)


def _profile_rise(
    problem: Problem,
    sol: Solution,
    follow: FloatArray,
    index: int,
    delta: float,
    skip_below: float,
) -> float | None:
    """chi2 rise with global ``index`` moved by delta and the others re-minimised (one step)."""
    dg = follow * delta
    dl = sol.normal.locals_following(dg)
    g = sol.g + dg
    loc = _add(sol.loc, dl)
    r = problem.residuals(g, loc)
    if not np.all(np.isfinite(r)):
        return None
    best = float(r @ r)
    # one Gauss-Newton step on the others with the optimum's Jacobian, when it would matter
    nrm = normal_equations(r, sol.jg, sol.blocks, fixed=[index])
    if nrm.decrease() > skip_below:
        step_g, step_l = nrm.step()
        r2 = problem.residuals(g + step_g, _add(loc, step_l))
        if np.all(np.isfinite(r2)):
            best = min(best, float(r2 @ r2))
    return best - sol.chi2
