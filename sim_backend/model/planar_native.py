"""The planar model's Dormand-Prince step in C (``planar_native.c``), built at first use.

:class:`~sim_backend.model.planar.PlanarRig` spends nearly all its time in the step's six
right-hand-side evaluations; in C they cost a small fraction of the Python's. The library is
compiled with gcc into the cache of :mod:`sim_backend.native`. Without gcc (or with
``ECCBRIDGE_PLANAR_NATIVE=0``) the rig takes its Python step, which is the reference: the two
agree to a few ulps (``tests/test_planar_native.py``).
"""

from __future__ import annotations

import ctypes
import logging
import os
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, TypeAlias, cast

from sim_backend.native import NativeBuildError, build_library

if TYPE_CHECKING:
    from .planar import PlanarRig

log = logging.getLogger(__name__)

SOURCE = Path(__file__).with_name("planar_native.c")
CFLAGS = ("-O2", "-std=c11", "-Wall", "-Wextra", "-Werror", "-fPIC", "-shared")

_D = ctypes.c_double
_Floats: TypeAlias = "list[ctypes.c_double | float]"  # what typeshed wants for a slice
_CONSTS = tuple("m0 m1 m2 a1 a2 g cx cy hc p1x p1y h1 p2x p2y h2 ic".split(" "))  # noqa: SIM905


class PlanarStruct(ctypes.Structure):
    """``Planar`` of planar_native.c, field for field."""

    _fields_ = [
        *((name, _D) for name in _CONSTS),
        *((name, _D) for name in ("mu", "k_damp", "mga1", "mga2", "j1", "j2")),
        ("feet_w", (_D * 4) * 4),
        ("pivot_sums", ((_D * 9) * 2) * 4),
        *((name, _D) for name in ("v_reg", "atol", "rtol", "xi", "r_feet", "sc_pos", "sc_ang")),
        ("torque1", _D),
        ("torque2", _D),
        ("reg_feet", (_D * 2) * 4),
        ("mode", ctypes.c_int),
        ("pivot", ctypes.c_int),
        ("pivot_sense", _D),
        ("pivot_x", _D),
        ("pivot_y", _D),
    ]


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
            str(
                build_library(
                    SOURCE, "eccbridge-planar", command, "the planar model's native step", missing
                )
            )
        )
    except (NativeBuildError, OSError) as exc:
        log.info("planar model: using the Python step (%s)", exc)
        return None
    ptr = ctypes.POINTER(_D)
    lib.planar_step.argtypes = [ctypes.POINTER(PlanarStruct), ptr, _D, ptr, ptr, ptr, ptr, ptr]
    lib.planar_step.restype = ctypes.c_int
    lib.planar_rhs.argtypes = [ctypes.POINTER(PlanarStruct), ptr, ptr]
    lib.planar_rhs.restype = ctypes.c_int
    lib.planar_contact.argtypes = [ctypes.POINTER(PlanarStruct), ptr, ptr]
    lib.planar_contact.restype = ctypes.c_int
    _lib = lib
    return lib


class NativeStep:
    """One rig's C step: its constants in a :class:`PlanarStruct` and the I/O buffers."""

    def __init__(self, lib: ctypes.CDLL, rig: PlanarRig) -> None:
        self._fn = lib.planar_step
        self._rhs_fn = lib.planar_rhs
        self._contact_fn = lib.planar_contact
        self._contact = (_D * 8)()
        st = PlanarStruct()
        for name, value in zip(_CONSTS, rig._consts, strict=True):
            setattr(st, name, value)
        st.mu, st.k_damp = rig._mu, rig._k_damp
        st.mga1, st.mga2, st.j1, st.j2 = rig._mga1, rig._mga2, rig._j1, rig._j2
        for j, row in enumerate(rig._feet_w):
            for i, v in enumerate(row):
                st.feet_w[j][i] = v
        for j, senses in enumerate(rig._pivot_sums):
            for k, sums in enumerate(senses):
                for i, v in enumerate(sums):
                    st.pivot_sums[j][k][i] = v
        st.v_reg, st.atol, st.rtol = rig._v_reg, rig._atol, rig._rtol
        st.xi, st.r_feet = rig._xi, rig._r_feet
        st.sc_pos, st.sc_ang = rig._sc_fixed[0], rig._sc_fixed[2]
        self.struct = st
        self._ref = ctypes.byref(st)
        self._y = (_D * 10)()
        self._k1 = (_D * 10)()
        self._y5 = (_D * 10)()
        self._k7 = (_D * 10)()
        self._stages = (_D * 50)()
        self._err = _D()
        self._err_ref = ctypes.byref(self._err)

    def set_regularisation(self, offsets: tuple[tuple[float, float], ...]) -> None:
        """The slide's per-foot regularisation offsets (``PlanarRig._reg_feet``)."""
        for j, (ox, oy) in enumerate(offsets):
            self.struct.reg_feet[j][0] = ox
            self.struct.reg_feet[j][1] = oy

    def sync(self, rig: PlanarRig) -> None:
        """The mode and the motors' torques, which change between steps."""
        st = self.struct
        st.torque1, st.torque2 = rig._torque1, rig._torque2
        st.mode = 0 if rig._stick else 2 if rig._pivot >= 0 else 1
        st.pivot = max(rig._pivot, 0)
        st.pivot_sense = rig._pivot_sense
        st.pivot_x, st.pivot_y = rig._pivot_xy

    def step(
        self, y: list[float], h: float, k1: list[float]
    ) -> tuple[list[float], list[float], float, list[float]] | None:
        """``(y5, k7, err, stages)`` of one step, or None if the equations were singular."""
        self._y[:] = cast(_Floats, y)
        self._k1[:] = cast(_Floats, k1)
        if self._fn(
            self._ref, self._y, h, self._k1, self._y5, self._k7, self._stages, self._err_ref
        ):
            return None
        return self._y5[:], self._k7[:], self._err.value, self._stages[:]

    def contact(self, y: list[float]) -> list[float] | None:
        """Slip or pivot at ``y``: ``[N_0..N_3, f_jx, f_jy, Fx, Fy]`` (body axes; f_j: the
        pivot foot's friction, F: the total friction), None if singular."""
        self._y[:] = cast(_Floats, y)
        if self._contact_fn(self._ref, self._y, self._contact):
            return None
        return self._contact[:]

    def rhs(self, y: list[float]) -> list[float] | None:
        """The derivative at ``y`` in the current mode (for tests), None if singular."""
        self._y[:] = cast(_Floats, y)
        out = (_D * 10)()
        if self._rhs_fn(self._ref, self._y, out):
            return None
        return out[:]
