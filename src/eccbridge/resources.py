"""Files that ship with eccbridge: the example profiles and the firmware sources.

In a wheel they are package data under ``eccbridge/_data/`` (copied there by the build hook in
``setup.py``); in a checkout (an editable install) they are read where they live, at the top of the
repository. Either way :func:`profile_path` and :func:`firmware_dir` find them, so
``eccbridge run --profile forth`` and ``eccbridge firmware build`` work from any directory.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from eccbridge.errors import UsageError

_CHECKOUT = Path(__file__).resolve().parents[2]


def _data_dir(*parts: str) -> Path | None:
    """``_data/<parts>`` inside the installed package, or the checkout's own copy."""
    packaged = Path(str(resources.files("eccbridge"))) / "_data" / Path(*parts)
    if packaged.is_dir():
        return packaged
    checkout = {
        ("profiles",): _CHECKOUT / "examples" / "profiles",
        ("firmware", "arduino"): _CHECKOUT / "firmware" / "arduino",
    }.get(parts)
    if checkout is not None and checkout.is_dir():
        return checkout
    return None


def profile_names() -> list[str]:
    """The names of the bundled example profiles (``forth``, ``back``, ``rotate``...)."""
    folder = _data_dir("profiles")
    return sorted(p.stem for p in folder.glob("*.toml")) if folder else []


def profile_path(name: str) -> Path | None:
    """The bundled profile called ``name`` (with or without ``.toml``), or None."""
    folder = _data_dir("profiles")
    if folder is None or "/" in name or "\\" in name:
        return None
    path = folder / (name if name.endswith(".toml") else f"{name}.toml")
    return path if path.is_file() else None


def firmware_dir() -> Path:
    """The firmware's folder: the offline ``Makefile`` and the ``eccbridge/`` sketch folder."""
    folder = _data_dir("firmware", "arduino")
    if folder is None or not (folder / "eccbridge" / "eccbridge.ino").is_file():
        raise UsageError("the firmware sources are not installed with this copy of eccbridge")
    return folder
