"""Build hook: ship the example profiles and the firmware sources inside the wheel.

They live at the top of the repository (``examples/profiles/``, ``firmware/arduino/``) where users
of a checkout and of arduino-cli expect them; a wheel installed elsewhere has no checkout, so
``build_py`` copies them into ``eccbridge/_data/`` (found by :mod:`eccbridge.resources`).
Everything else about the package is in ``pyproject.toml``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
BUNDLED = {
    "profiles": (ROOT / "examples" / "profiles", ("*.toml",)),
    "firmware/arduino": (ROOT / "firmware" / "arduino", ("Makefile",)),
    "firmware/arduino/eccbridge": (
        ROOT / "firmware" / "arduino" / "eccbridge",
        ("*.ino", "*.cpp", "*.h"),
    ),
}


class BuildPyWithData(build_py):
    """``build_py`` that also copies :data:`BUNDLED` into the built package."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return  # an editable install reads them from the checkout itself
        for dest, (src, patterns) in BUNDLED.items():
            target = Path(self.build_lib) / "eccbridge" / "_data" / dest
            target.mkdir(parents=True, exist_ok=True)
            for pattern in patterns:
                for path in sorted(src.glob(pattern)):
                    shutil.copy2(path, target / path.name)


setup(cmdclass={"build_py": BuildPyWithData})
