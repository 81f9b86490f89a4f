"""The command timeout, from the measured round trip (RFC 6298's estimator).

A fixed 100 ms timeout fails on any line slower than that: at 50 ms of latency each way (a radio
link, a chain of USB hubs) every command timed out and was retransmitted until the channel gave
up. The client measures the round trip of every exchange answered at its first try (Karn's rule:
a retransmitted one is ambiguous) and waits ``srtt + max(4 * rttvar, srtt / 2)`` for each try,
never less than :data:`MIN_TIMEOUT_S` (what a direct cable at 115200 baud always met) nor more
than :data:`MAX_TIMEOUT_S`. Before the first measurement it waits :data:`INITIAL_TIMEOUT_S`, long
enough for the handshake on a slow line (HELLO is repeated every 0.25 s meanwhile).
"""

from __future__ import annotations

import math

MIN_TIMEOUT_S = 0.1
MAX_TIMEOUT_S = 5.0
INITIAL_TIMEOUT_S = 1.0
MARGIN = 0.5
"""At least this fraction of the round trip is added (a steady line has rttvar near 0)."""
ALPHA = 1 / 8
BETA = 1 / 4


class RoundTrip:
    """Smoothed round trip and its variation; :attr:`timeout_s` is what one try waits.

    ``fixed_s`` (a number) pins the timeout, as ``--command-timeout`` does; samples are still
    recorded so that :attr:`srtt_s` reports the line.
    """

    def __init__(self, fixed_s: float | None = None) -> None:
        self.fixed_s = fixed_s
        self.srtt_s: float | None = None
        self.rttvar_s = 0.0
        self.samples = 0
        self.max_s = 0.0

    def add(self, rtt_s: float) -> None:
        """One measured round trip (seconds, on the rig's clock)."""
        if not (math.isfinite(rtt_s) and rtt_s >= 0):
            return
        self.samples += 1
        self.max_s = max(self.max_s, rtt_s)
        if self.srtt_s is None:
            self.srtt_s, self.rttvar_s = rtt_s, rtt_s / 2
            return
        self.rttvar_s = (1 - BETA) * self.rttvar_s + BETA * abs(self.srtt_s - rtt_s)
        self.srtt_s = (1 - ALPHA) * self.srtt_s + ALPHA * rtt_s

    @property
    def timeout_s(self) -> float:
        """Seconds one try waits for its answer."""
        if self.fixed_s is not None:
            return self.fixed_s
        if self.srtt_s is None:
            return INITIAL_TIMEOUT_S
        margin = max(4 * self.rttvar_s, MARGIN * self.srtt_s)
        return min(MAX_TIMEOUT_S, max(MIN_TIMEOUT_S, self.srtt_s + margin))

    def summary(self) -> str:
        """``round trip 12.3 ms (max 40.1 ms), timeout 100 ms``."""
        if self.srtt_s is None:
            return f"round trip not measured, timeout {self.timeout_s * 1e3:.0f} ms"
        mode = "fixed" if self.fixed_s is not None else "from the round trip"
        return (
            f"round trip {self.srtt_s * 1e3:.1f} ms (max {self.max_s * 1e3:.1f} ms), "
            f"timeout {self.timeout_s * 1e3:.0f} ms ({mode})"
        )
