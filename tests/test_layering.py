"""The import rules of the README's "Layout" section, checked on the source and at run time.

The layers, bottom up:

* **bottom**: ``eccbridge.protocol`` and ``eccbridge.errors``; they import nothing else of either
  package.
* **simulator**: ``sim_backend``; of eccbridge it imports the bottom only (no rig, no plotting).
  ``sim_backend.model`` is pure numerics: no bytes (no protocol), no device, no transport.
* **host**: the rest of ``eccbridge``; it never imports ``sim_backend``, except the users of the
  model (``eccbridge.studies``) and the CLI, which does so only inside its commands (lazily).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BOTTOM = ("eccbridge.protocol", "eccbridge.errors")
MODEL_USERS = ("eccbridge.studies",)


@dataclass(frozen=True)
class Import:
    module: str  # the importing module
    target: str  # the imported module
    lazy: bool  # inside a function body
    line: int


def _within(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT / "src" if path.is_relative_to(ROOT / "src") else ROOT)
    parts = list(rel.with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(source: str, module: str, is_package: bool = False) -> Iterator[Import]:
    """Every import in ``source`` (relative ones resolved against ``module``)."""
    tree = ast.parse(source)
    package = module if is_package else module.rpartition(".")[0]

    def walk(node: ast.AST, lazy: bool) -> Iterator[Import]:
        for child in ast.iter_child_nodes(node):
            inner = lazy or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef)
            if isinstance(child, ast.Import):
                for alias in child.names:
                    yield Import(module, alias.name, lazy, child.lineno)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    anchor = package.split(".")
                    anchor = anchor[: len(anchor) - (child.level - 1)]
                    base = ".".join([*anchor, base] if base else anchor)
                for alias in child.names:
                    # `from pkg import sub` may name a submodule: count it as pkg.sub.
                    yield Import(module, f"{base}.{alias.name}" if base else alias.name, lazy,
                                 child.lineno)  # fmt: skip
            yield from walk(child, inner)

    yield from walk(tree, False)


def violations(imp: Import) -> list[str]:
    """Which rules ``imp`` breaks (empty when it keeps them all)."""
    src, dst = imp.module, imp.target
    broken = []
    ours = dst.startswith(("eccbridge", "sim_backend"))
    if not ours:
        return broken
    if _within(src, BOTTOM) and not _within(dst, BOTTOM):
        broken.append("the bottom layer imports only itself")
    if src.startswith("sim_backend") and dst.startswith("eccbridge") and not _within(dst, BOTTOM):
        broken.append("sim_backend imports only the bottom layer of eccbridge")
    if _within(src, ("sim_backend.model",)) and (
        _within(dst, ("eccbridge.protocol",))
        or _within(dst, ("sim_backend.device", "sim_backend.transports", "sim_backend.avr"))
    ):
        broken.append("sim_backend.model knows no bytes, devices or transports")
    host = src.startswith("eccbridge") and not _within(src, BOTTOM)
    if host and dst.startswith("sim_backend"):
        if _within(src, ("eccbridge.cli",)):
            if not imp.lazy:
                broken.append("the CLI imports sim_backend only inside a command")
        elif not _within(src, MODEL_USERS):
            broken.append("the host never imports sim_backend (only the model's users do)")
        elif not _within(dst, ("sim_backend.model",)):
            broken.append("the model's users import sim_backend.model only")
    return broken


def _sources() -> Iterator[tuple[Path, str]]:
    for top in (ROOT / "src" / "eccbridge", ROOT / "sim_backend"):
        for path in sorted(top.rglob("*.py")):
            yield path, _module_name(path)


def test_the_checker_sees_every_kind_of_violation() -> None:
    cases = {
        ("sim_backend.device.core", "from eccbridge.rig import Rig"): True,
        ("sim_backend.device.core", "from eccbridge import protocol as p"): False,
        ("sim_backend.studies", "from eccbridge.plotting.svg import line_plot"): True,
        ("eccbridge.protocol.framing", "from eccbridge.rig.errors import X"): True,
        ("eccbridge.protocol.framing", "from . import crc"): False,
        ("eccbridge.rig.client", "import sim_backend.transports"): True,
        ("eccbridge.rig.client", "def f():\n    import sim_backend.transports"): True,
        ("eccbridge.cli.sim", "from sim_backend.transports.server import SimServer"): True,
        ("eccbridge.cli.sim", "def f():\n    from sim_backend.transports import server"): False,
        ("eccbridge.studies.sweep", "from sim_backend.model.planar import PlanarRig"): False,
        ("eccbridge.studies.sweep", "from sim_backend.device.core import VirtualDevice"): True,
        ("sim_backend.model.line", "from eccbridge.protocol import encode"): True,
        ("sim_backend.model.line", "from ..device import core"): True,
        ("sim_backend.model.line", "from .errors import ModelError"): False,
    }
    for (module, source), bad in cases.items():
        found = [v for imp in imports_of(source, module) for v in violations(imp)]
        assert bool(found) == bad, (module, source, found)


def test_the_source_keeps_the_import_rules() -> None:
    broken = []
    for path, module in _sources():
        is_package = path.name == "__init__.py"
        for imp in imports_of(path.read_text(encoding="utf-8"), module, is_package):
            broken += [f"{path.relative_to(ROOT)}:{imp.line}: {imp.target}: {v}"
                       for v in violations(imp)]  # fmt: skip
    assert not broken, "\n".join(broken)


@pytest.mark.parametrize(
    ("entry", "allowed"),
    [
        # The whole simulator loads no host module beyond the bottom layer.
        (
            "import sim_backend.transports.protocol_sim, sim_backend.transports.server, "
            "sim_backend.device.core, sim_backend.avr.device, sim_backend.camera.live, "
            "sim_backend.camera.video, sim_backend.camera.board, sim_backend.camera.options",
            ("eccbridge", *BOTTOM),
        ),
        # The host's device-facing side loads no simulator module.
        ("import eccbridge.cli, eccbridge.rig, eccbridge.control, eccbridge.recording", None),
        # The camera side (tracking, calibration, sync, live sources) loads no simulator module.
        (
            "import eccbridge.vision.tracker, eccbridge.vision.live, eccbridge.vision.offline, "
            "eccbridge.vision.udp, eccbridge.vision.rerun_view, eccbridge.vision.sheet, "
            "eccbridge.cli.poseopts, eccbridge.cli.track, eccbridge.cli.goto, eccbridge.cli.run",
            None,
        ),
    ],
)
def test_imports_at_run_time(entry: str, allowed: tuple[str, ...] | None) -> None:
    code = f"{entry}\nimport sys\nprint('\\n'.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = out.stdout.split()
    if allowed is None:
        assert not [m for m in loaded if m.startswith("sim_backend")]
    else:
        host = [m for m in loaded if m.startswith("eccbridge") and not _within(m, allowed)]
        assert not host, host


def test_sim_urls_open_through_the_entry_point_alone() -> None:
    """The host finds ``sim://`` by the entry point, never by naming sim_backend."""
    code = (
        "import sys\n"
        "from eccbridge.rig import open_port\n"
        "assert 'sim_backend' not in sys.modules\n"
        "port = open_port('sim://?lockstep=1')\n"
        "from eccbridge.rig import device_clock\n"
        "clock = device_clock(port)\n"
        "assert clock is not None and clock.lockstep and clock.now_s() == 0.0\n"
        "port.close()\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "ok", out.stderr
