"""Wiring faults of a simulated rig: what a board sees when its motors or encoders are miswired.

``eccbridge check`` must recognise each mistake a rig owner can make with two motors and two
quadrature encoders, so each can be injected here, on the virtual device and on the firmware in
simavr alike (both devices pass their encoder counts and motor duties through :class:`Wiring`):

* ``swap_ab0`` / ``swap_ab1``: an encoder's A and B channels swapped (it counts backwards);
* ``dead_a0`` .. ``dead_b1``: one channel of an encoder dead (stuck low): only one channel's
  edges reach the decoder, whose count then flickers by one instead of moving;
* ``encoders_swapped``: encoder 0 on wheel 1's inputs and the other way round;
* ``motors_swapped``: motor 0 on driver channel B and motor 1 on channel A;
* ``reverse_motor0`` / ``reverse_motor1``: a motor's two leads swapped (it turns backwards);
* ``stall0`` / ``stall1``: a wheel that gets no torque through (an open motor lead, a jammed
  gearbox): the firmware's duty never reaches it.

Signal paths: firmware channel -> (motors_swapped) -> motor -> (reverse, stall) -> wheel; wheel
-> its encoder -> (swap_ab, dead) -> (encoders_swapped) -> firmware channel. Counts are those of
the quadrature decoder (x4, Gray order 00, 01, 11, 10 counting up), so a dead channel is modelled
exactly as the decoder's table would count the edges of the remaining one.
"""

from __future__ import annotations

from dataclasses import dataclass

from eccbridge.errors import UsageError

FAULTS = (
    "swap_ab0", "swap_ab1", "dead_a0", "dead_a1", "dead_b0", "dead_b1",
    "encoders_swapped", "motors_swapped", "reverse_motor0", "reverse_motor1", "stall0", "stall1",
)  # fmt: skip
"""The names :meth:`Wiring.parse` accepts."""


def _dead_channel_count(count: int, dead: str) -> int:
    """What the x4 decoder counts from ``count``'s edges when channel ``dead`` is stuck low.

    In Gray order the quadrature state of count c is index c mod 4 (AB = 00, 01, 11, 10). With B
    stuck low the decoder sees only 00 and 10, and 00 -> 10 is one step down: the count is -A.
    With A stuck low it sees 00 and 01, one step up: the count is +B.
    """
    index = count & 3
    if dead == "b":
        return -1 if index in (2, 3) else 0
    return 1 if index in (1, 2) else 0


@dataclass(frozen=True, slots=True)
class Wiring:
    """How a simulated rig is wired; the default is correct wiring."""

    swap_ab: tuple[bool, bool] = (False, False)
    dead: tuple[str | None, str | None] = (None, None)
    """Per encoder, the dead channel (``"a"`` or ``"b"``) or None."""
    encoders_swapped: bool = False
    motors_swapped: bool = False
    reverse_motor: tuple[bool, bool] = (False, False)
    stall: tuple[bool, bool] = (False, False)

    @classmethod
    def parse(cls, text: str) -> Wiring:
        """A wiring from a comma-separated list of :data:`FAULTS` (empty: correct wiring)."""
        names = [n.strip().lower() for n in text.split(",") if n.strip()]
        for name in names:
            if name not in FAULTS:
                raise UsageError(f"unknown wiring fault {name!r} (known: {', '.join(FAULTS)})")
        for i in (0, 1):
            if f"dead_a{i}" in names and f"dead_b{i}" in names:
                raise UsageError(
                    f"wiring: encoder {i} cannot have both channels dead (use stall{i})"
                )
        dead = tuple(
            "a" if f"dead_a{i}" in names else "b" if f"dead_b{i}" in names else None for i in (0, 1)
        )
        return cls(
            swap_ab=(("swap_ab0" in names), ("swap_ab1" in names)),
            dead=(dead[0], dead[1]),
            encoders_swapped="encoders_swapped" in names,
            motors_swapped="motors_swapped" in names,
            reverse_motor=(("reverse_motor0" in names), ("reverse_motor1" in names)),
            stall=(("stall0" in names), ("stall1" in names)),
        )

    @property
    def correct(self) -> bool:
        """Whether nothing is miswired."""
        return self == Wiring()

    def describe(self) -> str:
        """The faults as :meth:`parse` takes them (empty for correct wiring)."""
        names = [f"swap_ab{i}" for i in (0, 1) if self.swap_ab[i]]
        names += [f"dead_{self.dead[i]}{i}" for i in (0, 1) if self.dead[i]]
        names += ["encoders_swapped"] * self.encoders_swapped
        names += ["motors_swapped"] * self.motors_swapped
        names += [f"reverse_motor{i}" for i in (0, 1) if self.reverse_motor[i]]
        names += [f"stall{i}" for i in (0, 1) if self.stall[i]]
        return ",".join(names)

    def counts_seen(self, counts: tuple[int, int]) -> tuple[int, int]:
        """The firmware's channel counts, given each wheel's true encoder count."""
        if self.correct:
            return counts
        seen = []
        for i in (0, 1):
            c = -counts[i] if self.swap_ab[i] else counts[i]
            dead = self.dead[i]
            seen.append(c if dead is None else _dead_channel_count(c, dead))
        if self.encoders_swapped:
            seen.reverse()
        return seen[0], seen[1]

    def duties_applied(self, duties: tuple[float, float]) -> tuple[float, float]:
        """Each wheel's motor duty, given the firmware's channel duties."""
        if self.correct:
            return duties
        d = [duties[1], duties[0]] if self.motors_swapped else [duties[0], duties[1]]
        for i in (0, 1):
            if self.stall[i]:
                d[i] = 0.0
            elif self.reverse_motor[i]:
                d[i] = -d[i]
        return d[0], d[1]
