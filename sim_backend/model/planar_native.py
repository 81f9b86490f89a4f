"""The planar model's engine in C (``planar_native.c``): whole advances, built at first use.

:class:`NativeEngine` has the interface of the Python engine
(:class:`~.planar_contact.PlanarEngine`): the same state, counters and ``advance``; the C file
is a function-by-function port of the integrator core, the equations, the gauge and the contact
modes, so that a 1 ms advance costs one call instead of a Python loop. The constants are
:class:`~.planar_constants.PlanarConstants`, copied field for field into the C struct of the
same name (:class:`ConstantsStruct`, derived from the dataclass's fields); the run's state is
:class:`RunStruct`, which this module reads. The library is compiled with gcc into the cache of
:mod:`sim_backend.native`. Without gcc (or with ``ECCBRIDGE_PLANAR_NATIVE=0``) the rig takes the
Python engine, which is the reference (``tests/test_planar_native.py``).
"""

from __future__ import annotations

import ctypes
import dataclasses
import logging
import os
import shutil
from pathlib import Path
from typing import Any, Generic, TypeVar

from sim_backend.model.errors import ModelError
from sim_backend.native import NativeBuildError, build_library

from .dopri.control import underflow_message
from .planar_constants import PlanarConstants, PlanarMode
from .planar_contact import lift_off_message, step_limit_message, zeno_message

log = logging.getLogger(__name__)

SOURCE = Path(__file__).with_name("planar_native.c")
CFLAGS = ("-O2", "-std=c11", "-Wall", "-Wextra", "-Werror", "-fPIC", "-shared")

_MODES = tuple(PlanarMode)  # by code
_D = ctypes.c_double
_I64 = ctypes.c_int64
_I32 = ctypes.c_int32


def _ctype(f: dataclasses.Field[Any]) -> Any:
    """A double, or nested arrays of doubles of the field's ``shape``."""
    t: Any = _D
    for n in reversed(f.metadata.get("shape", ())):
        t = t * n
    return t


class ConstantsStruct(ctypes.Structure):
    """``PlanarConstants`` of planar_native.c: the dataclass's fields, in order."""

    _fields_ = [(f.name, _ctype(f)) for f in dataclasses.fields(PlanarConstants)]


class RunStruct(ctypes.Structure):
    """``PlanarRun`` of planar_native.c: the state of a run (the Python engine's attributes)."""

    _fields_ = [
        ("c", ctypes.c_void_p),
        ("req_duty1", _D), ("req_duty2", _D), ("req_budget", _I64),
        ("t", _D), ("y", _D * 10), ("k1", _D * 10), ("h", _D), ("err_old", _D),
        ("duty1", _D), ("duty2", _D), ("torque1", _D), ("torque2", _D),
        ("pivot_sense", _D), ("pivot_x", _D), ("pivot_y", _D),
        ("dref", _D * 3), ("offsets", (_D * 2) * 4), ("warm", _D * 3),
        ("burst_t0", _D), ("pivot_time_s", _D), ("stick_time_s", _D),
        ("max_capture_m_s", _D), ("min_normal_n", _D), ("error_t", _D), ("error_value", _D),
        ("burst_n0", _I64), ("captures", _I64), ("grazes", _I64), ("pivots", _I64),
        ("transition_count", _I64), ("steps", _I64), ("rejected", _I64), ("max_steps", _I64),
        ("k1_valid", _I32), ("mode", _I32), ("needs_resolve", _I32), ("pivot", _I32),
        ("warm_valid", _I32), ("gauge_foot", _I32), ("n_fresh", _I32),
        ("graze_pending", _I32), ("error", _I32),
    ]  # fmt: skip


def to_struct(c: PlanarConstants) -> ConstantsStruct:
    """The C struct holding the constants ``c``."""
    st = ConstantsStruct()
    for f in dataclasses.fields(PlanarConstants):
        value = getattr(c, f.name)
        if f.metadata.get("shape"):
            _fill(getattr(st, f.name), value)
        else:
            setattr(st, f.name, value)
    return st


def _fill(array: Any, value: Any) -> None:
    for i, v in enumerate(value):
        if isinstance(v, tuple):
            _fill(array[i], v)
        else:
            array[i] = v


# the error codes of planar_advance (enum E_* in planar_native.c)
E_OK, E_SINGULAR, E_SINGULAR_PIVOT, E_LIFT_OFF, E_STEP_LIMIT, E_ZENO, E_UNDERFLOW = range(7)


def error_message(run: RunStruct) -> str:
    """The ModelError text of the code the C engine returned, worded as the Python engine's."""
    code, t, value = run.error, run.error_t, run.error_value
    if code == E_SINGULAR:
        return "planar model: singular equations of motion"
    if code == E_SINGULAR_PIVOT:
        return "planar model: singular equations of motion (pivot)"
    if code == E_LIFT_OFF:
        return lift_off_message(t, value)
    if code == E_STEP_LIMIT:
        return step_limit_message(t, int(value))
    if code == E_ZENO:
        return zeno_message(t)
    if code == E_UNDERFLOW:
        return underflow_message(t)
    return f"planar model: the native engine failed with code {code}"


T = TypeVar("T")


class _RunValue(Generic[T]):
    """A read-only attribute of the engine: the run struct's field of the same name."""

    def __init__(self) -> None:
        self._name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self._name = name

    def __get__(self, engine: Any, owner: Any = None) -> T:
        return getattr(engine.run, self._name)  # type: ignore[no-any-return]


_lib: ctypes.CDLL | None = None
_tried = False


def library() -> ctypes.CDLL | None:
    """The built library, or None when it cannot be had (the reason is logged once)."""
    global _lib, _tried
    if _tried:
        return _lib
    _tried = True
    if os.environ.get("ECCBRIDGE_PLANAR_NATIVE", "1") == "0":
        return None
    command = ["gcc", *CFLAGS, "-o", "{out}", str(SOURCE), "-lm"]
    missing = [] if shutil.which("gcc") else ["gcc"]
    try:
        lib = ctypes.CDLL(
            str(build_library(SOURCE, "eccbridge-planar", command, "the planar engine", missing))
        )
    except (NativeBuildError, OSError) as exc:
        log.info("planar model: using the Python engine (%s)", exc)
        return None
    cp, rp, dp = ctypes.POINTER(ConstantsStruct), ctypes.c_void_p, ctypes.POINTER(_D)
    lib.planar_init.argtypes = [rp, cp, _D, dp, _I64]
    lib.planar_init.restype = None
    lib.planar_advance.argtypes = [rp, _D]
    lib.planar_advance.restype = ctypes.c_int
    lib.planar_contact_forces.argtypes = [rp, dp]
    lib.planar_contact_forces.restype = ctypes.c_int
    lib.planar_deriv.argtypes = [rp, dp, dp]
    lib.planar_deriv.restype = ctypes.c_int
    lib.planar_trial.argtypes = [rp, _D, dp, dp, dp]
    lib.planar_trial.restype = ctypes.c_int
    lib.planar_layout.argtypes = [ctypes.c_int, ctypes.POINTER(ctypes.c_size_t)]
    lib.planar_layout.restype = ctypes.c_size_t
    lib.planar_mode_code.argtypes = [ctypes.c_int]
    lib.planar_mode_code.restype = ctypes.c_int
    _lib = lib
    return lib


class NativeEngine:
    """A planar rig's state and its advance in C; the interface of the Python engine."""

    def __init__(
        self,
        lib: ctypes.CDLL,
        c: PlanarConstants,
        t: float,
        y: list[float],
        max_steps: int | None = None,
    ) -> None:
        self.c = c
        self.lib = lib
        self.consts = to_struct(c)
        self.run = RunStruct()
        self.addr = ctypes.addressof(self.run)
        """The run's address, the C functions' first argument."""
        self._advance = lib.planar_advance
        self._out = (_D * 6)()
        # t and y are neighbours in the struct: one view of both, whose tolist() is fast
        t_and_y = (_D * 11).from_buffer(self.run, RunStruct.t.offset)
        self._ty = memoryview(t_and_y).cast("B").cast("d")
        self._y = self._ty[1:]
        self._d1, self._d2, self._limit = 0.0, 0.0, -1  # req_duty1, req_duty2, req_budget
        lib.planar_init(
            self.addr, ctypes.byref(self.consts), t, (_D * 10)(*y),
            -1 if max_steps is None else max_steps,
        )  # fmt: skip

    def _check(self, code: int) -> None:
        if code != E_OK:
            raise ModelError(error_message(self.run))

    def advance_by(self, dt_s: float, d1: float, d2: float, budget: int | None = None) -> None:
        """Integrate over ``dt_s`` at the duties; ``budget`` bounds this call's steps."""
        limit = -1 if budget is None else budget
        if d1 != self._d1 or d2 != self._d2 or limit != self._limit:
            run = self.run
            run.req_duty1, run.req_duty2, run.req_budget = d1, d2, limit
            self._d1, self._d2, self._limit = d1, d2, limit
        if self._advance(self.addr, dt_s):
            raise ModelError(error_message(self.run))

    def snapshot(self) -> list[Any]:
        """``[t, *y, mode]`` now: the fields of a :class:`~.planar.PlanarState`, in one copy."""
        values: list[Any] = self._ty.tolist()
        values.append(_MODES[self.run.mode])
        return values

    def contact_forces(self) -> tuple[tuple[float, float, float, float], tuple[float, float]]:
        """The normal forces and the total friction (body axes) the mode requires now."""
        out = self._out
        self._check(self.lib.planar_contact_forces(self.addr, out))
        return (out[0], out[1], out[2], out[3]), (out[4], out[5])

    def wheel_angles(self) -> tuple[float, float]:
        """``(phi1, phi2)`` now."""
        y = self.run.y
        return y[6], y[8]

    # the state and counters, named as the Python engine's attributes

    @property
    def y(self) -> list[float]:
        return self._y.tolist()  # type: ignore[return-value]

    t: _RunValue[float] = _RunValue()
    mode: _RunValue[int] = _RunValue()
    pivot: _RunValue[int] = _RunValue()
    pivot_sense: _RunValue[float] = _RunValue()
    torque1: _RunValue[float] = _RunValue()
    torque2: _RunValue[float] = _RunValue()
    steps: _RunValue[int] = _RunValue()
    rejected: _RunValue[int] = _RunValue()
    transition_count: _RunValue[int] = _RunValue()
    pivots: _RunValue[int] = _RunValue()
    grazes: _RunValue[int] = _RunValue()
    captures: _RunValue[int] = _RunValue()
    stick_time_s: _RunValue[float] = _RunValue()
    pivot_time_s: _RunValue[float] = _RunValue()
    max_capture_m_s: _RunValue[float] = _RunValue()
    min_normal_n: _RunValue[float] = _RunValue()
