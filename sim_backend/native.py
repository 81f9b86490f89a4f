"""Build a C source of this package into a shared library, once per source version.

The library goes to ``$ECCBRIDGE_CACHE_DIR`` (default ``$XDG_CACHE_HOME/eccbridge``, else
``~/.cache/eccbridge``) under a name holding a hash of the source and the command, written to a
temporary name and renamed, so that parallel builds and parallel instances never clash. Used for
the simavr harness and for the planar model's native step.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

from eccbridge.errors import UsageError


class NativeBuildError(UsageError):
    """A C source cannot be built (gcc or a library missing, or a compile error)."""


def cache_dir() -> Path:
    """Where built libraries are kept."""
    env = os.environ.get("ECCBRIDGE_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "eccbridge"


def build_library(
    source: Path, stem: str, command: Sequence[str], what: str, missing: Sequence[str] = ()
) -> Path:
    """The built library for ``source``; ``command`` is gcc's, with ``{out}`` for the output.

    ``missing`` names tools the caller found absent: then a clear :class:`NativeBuildError`
    (``what`` says which library) instead of a compiler's message.
    """
    key = source.read_bytes() + " ".join(command).encode()
    target = cache_dir() / f"{stem}-{hashlib.sha256(key).hexdigest()[:16]}.so"
    if target.is_file():
        return target
    if missing:
        raise NativeBuildError(f"cannot build {what}: missing " + ", ".join(missing))
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{stem}-", suffix=".so", dir=target.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        args = [a.replace("{out}", str(tmp)) for a in command]
        try:
            proc = subprocess.run(args, capture_output=True, text=True, check=False)
        except OSError as exc:
            raise NativeBuildError(f"cannot build {what}: {exc}") from None
        if proc.returncode != 0:
            raise NativeBuildError(f"cannot build {what}:\n{proc.stderr.strip()}")
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    return target
