"""The simulator's options: one table for the ``sim://`` URL, ``eccbridge sim`` and the docs.

Every option has one name (the URL query key; the CLI spells it with dashes) and one parser, so
``sim://?mu=0.3&drop_rate=0.01`` and ``eccbridge sim --mu 0.3 --drop-rate 0.01`` cannot drift
apart, and a bad value gives the same one-line :class:`~eccbridge.errors.UsageError` from both.
``model`` picks the body's physics (:mod:`sim_backend.device.body`): ``planar`` (the default,
both wheels drive the body) or ``line`` (the paper's 1-D model). Model parameters are the names
of that model: for ``planar`` those of :class:`~sim_backend.model.planar_params.PlanarParams`,
for ``line`` those of :class:`~sim_backend.model.params.Params` (wheel 0 and the body) and
:class:`~sim_backend.device.axle.AxleParams` (wheel 1, prefixed ``w1_``). Names such as ``mu``
belong to both.

Model parameters are numbers from the moment they are read: a URL's query text is parsed once
into :class:`~sim_backend.model.params.Overrides`, the command line hands its parsed numbers in
the same object (``overrides=``), and that object goes to the model. A name (option or
parameter) given twice in one URL is refused.
"""

from __future__ import annotations

import math
import urllib.parse
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

from eccbridge.errors import UsageError
from sim_backend.device import firmware as fw
from sim_backend.device.axle import AxleParams
from sim_backend.device.body import MODELS, BodyModel, LineModel, PlanarModel
from sim_backend.device.core import DeviceConfig
from sim_backend.device.eeprom import Eeprom
from sim_backend.device.native_device import native_wanted, virtual_device
from sim_backend.device.wiring import Wiring
from sim_backend.faults import FAULT_DIRECTIONS, FaultConfig
from sim_backend.model.params import Overrides, Params, read_toml_values
from sim_backend.model.planar_params import PLANAR_SPEC, PlanarParams
from sim_backend.transports.link import DeviceCore, SimLink, check_speed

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


def _one_of(choices: tuple[str, ...]) -> Callable[[str], str]:
    def parse(text: str) -> str:
        if text not in choices:
            raise ValueError(f"{text!r} is not one of {', '.join(choices)}")
        return text

    return parse


_choice = _one_of(FAULT_DIRECTIONS)
_model = _one_of(MODELS)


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
    "eeprom": (str, "none", "keep the board's EEPROM (its settings) in this file: 1024 raw bytes"),
    "model": (_model, MODELS[0], "the body's physics: planar (both wheels) or line (1-D, paper)"),
    "wiring": (str, "none", "miswire on purpose, e.g. swap_ab0,reverse_motor1 (see check)"),
}

PLANAR_NAMES: tuple[str, ...] = tuple(PLANAR_SPEC)
"""Model parameters of ``model=planar``."""
LINE_NAMES: tuple[str, ...] = Params.names() + AxleParams.names()
"""Model parameters of ``model=line``."""
MODEL_NAMES: tuple[str, ...] = PLANAR_NAMES + tuple(n for n in LINE_NAMES if n not in PLANAR_NAMES)
"""Every model parameter name of either model (each belongs to one or both)."""


def model_names(model: str) -> tuple[str, ...]:
    """The parameter names of ``model`` (``planar`` or ``line``)."""
    return PLANAR_NAMES if model == "planar" else LINE_NAMES


@dataclass(frozen=True, slots=True)
class SimOptions:
    """Everything that configures one simulated rig and its line."""

    model: BodyModel = field(default_factory=PlanarModel)
    """The body's physics and its parameters (:mod:`sim_backend.device.body`)."""
    baud: int = fw.BAUD
    speed: float = 1.0
    lockstep: bool = False
    reset_delay_s: float = 0.0
    faults: FaultConfig = field(default_factory=FaultConfig)
    firmware: str | None = None
    """Path of a firmware ELF: the real sketch in simavr (:mod:`sim_backend.avr`)."""
    wiring: Wiring = field(default_factory=Wiring)
    """Motors and encoders miswired on purpose (:mod:`sim_backend.device.wiring`)."""
    eeprom: str | None = None
    """File the board's EEPROM is kept in (:mod:`sim_backend.device.eeprom`), else in memory."""

    def __post_init__(self) -> None:
        if self.baud <= 0 or self.baud > 4_000_000:
            raise UsageError(f"baud must be in 1..4000000, got {self.baud}")
        check_speed(self.speed)
        if not (math.isfinite(self.reset_delay_s) and self.reset_delay_s >= 0.0):
            raise UsageError(f"reset_delay_s must be >= 0, got {self.reset_delay_s}")

    def device_factory(self, *, measure_loop: bool = False) -> Callable[[], DeviceCore]:
        """A function building a fresh device (at boot, or after a reset) on one EEPROM."""
        eeprom = Eeprom(self.eeprom)
        if self.firmware is not None:
            from sim_backend.avr.device import FirmwareDevice

            elf, model, wiring = self.firmware, self.model, self.wiring
            return lambda: FirmwareDevice(elf, model, wiring=wiring, eeprom=eeprom)
        config = DeviceConfig(
            baud=self.baud,
            rx_drain_ms=self.faults.rx_drain_ms,
            measure_loop=measure_loop,
            wiring=self.wiring,
        )
        model, native = self.model, native_wanted()  # one choice for every boot of the port
        return lambda: virtual_device(model, config, native, eeprom)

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
    param_file: str | Path | None = None,
    overrides: Overrides | None = None,
    where: str = "sim:// URL",
) -> SimOptions:
    """Options from ``(name, text)`` pairs (URL query items or CLI values), each name once.

    Model parameters among ``items`` (names of the chosen ``model``) are parsed once into
    :class:`Overrides`; ``overrides`` (numbers already, from the command line) come on top of
    them, and both on top of ``param_file``, a TOML file of ``NAME = number`` lines
    (``eccbridge sim --params``), and the model's defaults.
    """
    param_texts: list[tuple[str, str]] = []
    text_of: dict[str, str] = {}
    for name, text in items:
        if name in text_of or any(name == n for n, _ in param_texts):
            raise UsageError(f"{where}: {name} given twice")
        if name in OPTIONS and (allow_lockstep or name != "lockstep"):
            text_of[name] = text
        else:
            param_texts.append((name, text))  # checked below, against the chosen model's names

    def value(name: str, parse: Callable[[str], _T], default: _T) -> _T:
        if name not in text_of:
            return default
        try:
            return parse(text_of[name])
        except ValueError as exc:
            raise UsageError(f"simulator option {name}: {exc}") from None

    model = value("model", _model, MODELS[0])
    names = model_names(model)
    given = Overrides.parse(param_texts).then(overrides or {})
    for name in given:
        if name not in names:
            raise UsageError(_unknown(name, model, [*OPTIONS, *names]))
    params = given
    if param_file is not None:
        from_file = read_toml_values(param_file, names, lambda n: _unknown(n, model, names))
        params = from_file.then(given)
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
        model=_body_model(model, params),
        baud=value("baud", _int, fw.BAUD),
        speed=value("speed", _float, 1.0),
        lockstep=value("lockstep", _bool, False),
        reset_delay_s=value("reset_delay_s", _float, 0.0),
        faults=faults,
        firmware=value("firmware", str, None) or None,
        wiring=Wiring.parse(value("wiring", str, "")),
        eeprom=value("eeprom", str, None) or None,
    )


def _unknown(name: str, model: str, known: Iterable[str]) -> str:
    """The one-line error for a name that is no option (or no parameter) of ``model``."""
    if name in MODEL_NAMES:
        other = next(m for m in MODELS if m != model)
        return f"parameter {name!r} belongs to model={other}, not model={model}"
    return f"unknown simulator option {name!r} (model={model}; known: {', '.join(known)})"


def _body_model(model: str, values: Overrides) -> BodyModel:
    """The chosen model with its parameters (names already checked)."""
    if model == "planar":
        return PlanarModel(PlanarParams().with_overrides(values))
    params = Params().with_overrides(values.only(Params.names()))
    return LineModel(params, AxleParams().with_overrides(values.only(AxleParams.names())))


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


def describe_model(name: str, model: str = MODELS[0]) -> tuple[str, str]:
    """``(unit, description)`` of a model parameter name (of ``model`` if it has it)."""
    if name in PLANAR_SPEC and (model == "planar" or name not in LINE_NAMES):
        unit, desc, _src, _low, _inc = PLANAR_SPEC[name]
        return unit, desc
    if name in Params.names():
        return Params.describe(name)
    return AxleParams.describe(name)
