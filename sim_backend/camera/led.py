"""The sync LED as the simulated camera sees it: when it is lit, on the device's clock.

The LED's state is a list of switching times (device seconds) and the state before the first.
The camera integrates it over each exposure (:meth:`LedSchedule.on_fraction`), so an LED that
switches while the shutter is open shows half lit, as on a real sensor. The LED is the device's
own sync output (docs/protocol.md 3.1), recorded tick by tick from its pin with
:class:`LedRecorder`; a fixed :class:`LedSchedule` serves tests.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from typing import Protocol


class LedSource(Protocol):
    """Anything that knows how much of a device-time interval the LED was lit."""

    def on_fraction(self, t0_s: float, t1_s: float) -> float: ...


def _on_fraction(
    toggles: list[float] | tuple[float, ...], on0: bool, t0: float, t1: float
) -> float:
    """The lit fraction of ``[t0, t1]`` for switching times ``toggles`` and initial state."""
    if t1 <= t0:
        i = bisect.bisect_right(toggles, t0)
        return float(on0 ^ (i % 2 == 1))
    i = bisect.bisect_right(toggles, t0)
    on = on0 ^ (i % 2 == 1)
    lit, t = 0.0, t0
    while i < len(toggles) and toggles[i] < t1:
        if on:
            lit += toggles[i] - t
        t, on, i = toggles[i], not on, i + 1
    if on:
        lit += t1 - t
    return lit / (t1 - t0)


@dataclass(frozen=True, slots=True)
class LedSchedule:
    """A fixed pattern: the LED switches at ``toggles_s`` (sorted, device seconds)."""

    toggles_s: tuple[float, ...]
    initially_on: bool = False

    def __post_init__(self) -> None:
        if any(b <= a for a, b in zip(self.toggles_s, self.toggles_s[1:], strict=False)):
            raise ValueError("LED switching times must increase")

    def on_fraction(self, t0_s: float, t1_s: float) -> float:
        """How much of ``[t0_s, t1_s]`` the LED was lit (0..1)."""
        return _on_fraction(self.toggles_s, self.initially_on, t0_s, t1_s)


@dataclass
class LedRecorder:
    """The LED's switching times as seen tick by tick on a device's pin (live cameras)."""

    initially_on: bool = False
    toggles_s: list[float] = field(default_factory=list)
    _on: bool | None = None

    def record(self, t_s: float, on: bool) -> None:
        """The pin's state at device time ``t_s`` (called every tick, times increasing)."""
        if self._on is None:
            self.initially_on = self._on = on
        elif on != self._on:
            self.toggles_s.append(t_s)
            self._on = on

    def on_fraction(self, t0_s: float, t1_s: float) -> float:
        """How much of ``[t0_s, t1_s]`` the LED was lit, as far as recorded."""
        return _on_fraction(self.toggles_s, self.initially_on, t0_s, t1_s)
