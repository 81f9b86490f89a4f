"""The duty a wheel ran at, as the device applied it: constant pieces between control ticks.

Telemetry reports the duty of the tick it was sent on, and the duty holds over that tick (the
firmware applies it, then the motor runs a tick on it). Between two rows the device ran ticks
the host did not see, so a change of duty between rows happened at one of those ticks: which
one is not in the data. :class:`DutySchedule` keeps the candidates of every change and lets the
fit choose them (:meth:`DutySchedule.with_choice`); the default is the latest candidate, the
tick of the row that first shows the new duty.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .rundata import FloatArray

CONTROL_TICK_S = 1e-3
"""The firmware's control period (1 kHz, docs/firmware.md): duties change only on its ticks."""


@dataclass(frozen=True, slots=True)
class DutyChange:
    """A change of duty between rows: the ticks it may have happened on, and the chosen one."""

    candidates_s: tuple[float, ...]
    duty: float
    choice: int

    @property
    def t_s(self) -> float:
        """The chosen change time."""
        return self.candidates_s[self.choice]


@dataclass(frozen=True, slots=True)
class DutySchedule:
    """Piecewise-constant duty: ``initial`` from ``t0_s``, then each change in order."""

    t0_s: float
    initial: float
    changes: tuple[DutyChange, ...]

    @classmethod
    def from_rows(
        cls, t_s: FloatArray, duty: FloatArray, tick_s: float = CONTROL_TICK_S
    ) -> DutySchedule:
        """The schedule of a run's rows; each change's candidates are the unseen ticks."""
        changes = []
        idx = np.nonzero(np.diff(duty) != 0.0)[0]
        for i in idx:
            ta, tb = float(t_s[i]), float(t_s[i + 1])
            n = max(1, round((tb - ta) / tick_s))
            cands = tuple(ta + (j + 1) * (tb - ta) / n for j in range(n))
            changes.append(DutyChange(cands, float(duty[i + 1]), len(cands) - 1))
        return cls(float(t_s[0]), float(duty[0]), tuple(changes))

    def with_choice(self, index: int, choice: int) -> DutySchedule:
        """A copy with change ``index`` placed on its candidate ``choice``."""
        ch = list(self.changes)
        ch[index] = replace(ch[index], choice=choice)
        return replace(self, changes=tuple(ch))

    def pieces(self, t_start: float, t_end: float) -> list[tuple[float, float, float]]:
        """``(t_from, t_to, duty)`` covering [t_start, t_end] in order."""
        out: list[tuple[float, float, float]] = []
        d = self.initial
        t = t_start
        for c in self.changes:
            tc = c.t_s
            if tc <= t_start:
                d = c.duty
                continue
            if tc >= t_end:
                break
            if tc > t:
                out.append((t, tc, d))
            t, d = tc, c.duty
        if t_end > t:
            out.append((t, t_end, d))
        return out

    def at(self, t_s: float) -> float:
        """The duty in force at ``t_s``."""
        d = self.initial
        for c in self.changes:
            if c.t_s <= t_s:
                d = c.duty
            else:
                break
        return d

    def changes_within(self, t_start: float, t_end: float) -> list[int]:
        """Indices of the changes whose candidates fall inside (t_start, t_end]."""
        return [
            i
            for i, c in enumerate(self.changes)
            if c.candidates_s[-1] > t_start and c.candidates_s[0] <= t_end
        ]

    def constant_between(self, t_start: float, t_end: float) -> bool:
        """Whether no change can have happened inside (t_start, t_end]."""
        return not self.changes_within(t_start, t_end) and math.isfinite(t_end - t_start)
