"""The simulator's options: one table for the ``sim://`` URL, ``eccbridge sim`` and the docs.

Every option has one name (the URL query key; the CLI spells it with dashes) and one parser, so
``sim://?mu=0.3&drop_rate=0.01`` and ``eccbridge sim --mu 0.3 --drop-rate 0.01`` cannot drift
apart, and a bad value gives the same one-line :class:`~eccbridge.errors.UsageError` from both.
Model parameters are the names of :class:`~sim_backend.model.params.Params` (wheel 0 and the
body) and :class:`~sim_backend.device.axle.AxleParams` (wheel 1, prefixed ``w1_``).
"""

from __future__ import annotations

import math
import urllib.parse
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import TypeVar

from eccbridge.errors import UsageError
from sim_backend.device import firmware as fw
from sim_backend.device.axle import AxleParams
from sim_backend.device.core import DeviceConfig, VirtualDevice
from sim_backend.faults import FAULT_DIRECTIONS, FaultConfig
from sim_backend.model.params import Params
from sim_backend.transports.link import DeviceCore, SimLink

_T = TypeVar("_T")


def _bool(text: str) -> bool:
    low = text.strip().lower()
    if low in ("1", "true", "yes", "on"):
        return True
    if low in ("0", "false", "no", "off", ""):
        return False
    raise ValueError(f"{text!r} is not a boolean (1/0, true/false)")


def _int(text: str) -> int:
    return int(text.strip(), 10)


def _float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"{text!r} is not a finite number")
    return value


def _choice(text: str) -> str:
    if text not in FAULT_DIRECTIONS:
        raise ValueError(f"{text!r} is not one of {', '.join(FAULT_DIRECTIONS)}")
    return text


# name -> (parser, default shown in docs, help)
OPTIONS: dict[str, tuple[Callable[[str], object], str, str]] = {
    "baud": (_int, str(fw.BAUD), "line rate in baud; bytes never travel faster than baud/10 per s"),
    "speed": (_float, "1", "run this many times faster than real time (real-time modes)"),
    "lockstep": (_bool, "0", "URL only: device time advances only while the host reads"),
    "reset_delay_s": (_float, "0", "Arduino reset-on-open: the device is silent this long"),
    "corrupt_rate": (_float, "0", "probability that a byte is corrupted on the wire"),
    "drop_rate": (_float, "0", "probability that a byte is lost on the wire"),
    "latency_s": (_float, "0", "extra delay of every byte, each direction"),
    "disconnect_after_s": (_float, "none", "pull the cable this long after opening"),
    "rx_drain_ms": (_float, "0", "main loop empties the 64-byte receive buffer only this often"),
    "fault_dir": (_choice, "both", "where corruption and drops apply: both, to_device, to_host"),
    "seed": (_int, "0", "seed of the fault generator (runs replay exactly)"),
    "firmware": (str, "none", "run this firmware ELF in simavr instead of the virtual device"),
}

MODEL_NAMES: tuple[str, ...] = Params.names() + AxleParams.names()


@dataclass(frozen=True, slots=True)
class SimOptions:
    """Everything that configures one simulated rig and its line."""

    params: Params = field(default_factory=Params)
    axle: AxleParams = field(default_factory=AxleParams)
    baud: int = fw.BAUD
    speed: float = 1.0
    lockstep: bool = False
    reset_delay_s: float = 0.0
    faults: FaultConfig = field(default_factory=FaultConfig)
    firmware: str | None = None
    """Path of a firmware ELF: the real sketch in simavr (:mod:`sim_backend.avr`)."""

    def __post_init__(self) -> None:
        if self.baud <= 0 or self.baud > 4_000_000:
            raise UsageError(f"baud must be in 1..4000000, got {self.baud}")
        if not (math.isfinite(self.speed) and self.speed > 0.0):
            raise UsageError(f"speed must be a positive number, got {self.speed}")
        if not (math.isfinite(self.reset_delay_s) and self.reset_delay_s >= 0.0):
            raise UsageError(f"reset_delay_s must be >= 0, got {self.reset_delay_s}")

    def device_factory(self, *, measure_loop: bool = False) -> Callable[[], DeviceCore]:
        """A function building a fresh device (at boot, or after a reset)."""
        if self.firmware is not None:
            from sim_backend.avr.device import FirmwareDevice

            elf, params, axle = self.firmware, self.params, self.axle
            return lambda: FirmwareDevice(elf, params, axle)
        config = DeviceConfig(
            baud=self.baud,
            rx_drain_ms=self.faults.rx_drain_ms,
            measure_loop=measure_loop,
            axle=self.axle,
        )
        params = self.params
        return lambda: VirtualDevice(params, config)

    def build_link(self, *, measure_loop: bool = False) -> SimLink:
        """The device with its line, faults and reset delay, at link time 0."""
        return SimLink(
            self.device_factory(measure_loop=measure_loop),
            baud=self.baud,
            faults=self.faults,
            reset_delay_s=self.reset_delay_s,
        )


def from_items(
    items: Iterable[tuple[str, str]],
    *,
    allow_lockstep: bool = True,
    base_params: Params | None = None,
) -> SimOptions:
    """Options from ``(name, text)`` pairs (URL query items or CLI values); later ones win.

    Model parameters apply on top of ``base_params`` (default: Table 3).
    """
    model: dict[str, str] = {}
    text_of: dict[str, str] = {}
    for name, text in items:
        if name in MODEL_NAMES:
            model[name] = text
        elif name in OPTIONS and (allow_lockstep or name != "lockstep"):
            text_of[name] = text
        else:
            known = ", ".join([*OPTIONS, *MODEL_NAMES])
            raise UsageError(f"unknown simulator option {name!r} (known: {known})")

    def value(name: str, parse: Callable[[str], _T], default: _T) -> _T:
        if name not in text_of:
            return default
        try:
            return parse(text_of[name])
        except ValueError as exc:
            raise UsageError(f"simulator option {name}: {exc}") from None

    params = (base_params or Params()).with_overrides(
        f"{k}={v}" for k, v in model.items() if k in Params.names()
    )
    axle_values: dict[str, float] = {}
    for k, v in model.items():
        if k in AxleParams.names():
            try:
                axle_values[k] = float(v)
            except ValueError:
                raise UsageError(f"parameter {k}: {v!r} is not a number") from None
    disconnect = value("disconnect_after_s", _float_or_none, None)
    faults = FaultConfig(
        corrupt_rate=value("corrupt_rate", _float, 0.0),
        drop_rate=value("drop_rate", _float, 0.0),
        latency_s=value("latency_s", _float, 0.0),
        disconnect_after_s=disconnect,
        rx_drain_ms=value("rx_drain_ms", _float, 0.0),
        fault_dir=value("fault_dir", _choice, "both"),
        seed=value("seed", _int, 0),
    )
    return SimOptions(
        params=params,
        axle=AxleParams().with_values(axle_values),
        baud=value("baud", _int, fw.BAUD),
        speed=value("speed", _float, 1.0),
        lockstep=value("lockstep", _bool, False),
        reset_delay_s=value("reset_delay_s", _float, 0.0),
        faults=faults,
        firmware=value("firmware", str, None) or None,
    )


def _float_or_none(text: str) -> float | None:
    if text.strip().lower() in ("", "none"):
        return None
    return _float(text)


def parse_url(url: str) -> SimOptions:
    """Options of a ``sim://[?name=value&...]`` URL."""
    parts = urllib.parse.urlsplit(url)
    if parts.scheme.lower() != "sim":
        raise UsageError(f"not a sim:// URL: {url!r}")
    if parts.path not in ("", "/") or parts.netloc not in ("", "localhost"):
        raise UsageError(f"a sim:// URL takes only query options, e.g. sim://?mu=0.3; got {url!r}")
    items = urllib.parse.parse_qsl(parts.query, keep_blank_values=True, strict_parsing=False)
    return from_items(items)


def describe_model(name: str) -> tuple[str, str]:
    """``(unit, description)`` of a model parameter name."""
    if name in Params.names():
        return Params.describe(name)
    return AxleParams.describe(name)
