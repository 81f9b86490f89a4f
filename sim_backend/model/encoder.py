"""A quadrature encoder on the eccentric's shaft: wheel angle to integer counts.

The firmware will only ever see counts, so the simulated device needs the same quantisation the
real sensor imposes: count ``n`` covers angles ``[n, n+1) * 2*pi/cpr``, counting up with the
model's phi (from the downward vertical, positive in the motor's forward sense) unless the encoder
is mounted reversed. Counts are unbounded Python ints; wrapping to a register width is the
device's business.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from eccbridge.errors import UsageError

TAU = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class Encoder:
    """Counts per revolution ``counts_per_rev`` (quadrature edges, i.e. 4x lines) and direction."""

    counts_per_rev: int = 1440
    reversed: bool = False
    zero_rad: float = 0.0

    def __post_init__(self) -> None:
        cpr = self.counts_per_rev
        if isinstance(cpr, bool) or not isinstance(cpr, int) or cpr <= 0:
            raise UsageError(
                f"encoder counts per revolution must be a positive integer, got {cpr!r}"
            )
        if not math.isfinite(self.zero_rad):
            raise UsageError(f"encoder zero angle must be finite, got {self.zero_rad}")

    def counts(self, phi_rad: float) -> int:
        """The count the encoder reports at wheel angle ``phi_rad``."""
        turns = (phi_rad - self.zero_rad) / TAU
        if self.reversed:
            turns = -turns
        return math.floor(turns * self.counts_per_rev)

    def angle_rad(self, counts: int) -> float:
        """The centre of the angle interval that reads ``counts`` (inverse of :meth:`counts`)."""
        turns = (counts + 0.5) / self.counts_per_rev
        if self.reversed:
            turns = -turns
        return self.zero_rad + turns * TAU

    @property
    def resolution_rad(self) -> float:
        """Angle of one count."""
        return TAU / self.counts_per_rev
