"""Build a C source of this package into a shared library, once per source version, and load
only what was built.

The library goes to ``$ECCBRIDGE_CACHE_DIR`` (default ``$XDG_CACHE_HOME/eccbridge``, else
``~/.cache/eccbridge``) under a name holding a hash of everything that shapes it: the source, every
header it includes (as ``gcc -M`` lists them, the system's included), the command, and what the
caller adds (the libsimavr version). It is written to a temporary name and renamed, so that
parallel builds and parallel instances never clash. Used for the simavr harness and for the
planar model's native step.

Loading native code runs its constructors, so the cache is not trusted blindly:

* a directory writable by others (group or world, or owned by another user) is refused: anyone
  could put a library there;
* beside each library a ``.sha256`` file records the digest of what was built; the library is
  returned only when its content still has that digest, and rebuilt otherwise (a library
  replaced under the expected name is never loaded).

A build takes a second or two; it is announced once on the ``sim_backend.native`` logger, which
the CLI shows on standard error.
"""

from __future__ import annotations

import hashlib
import logging
import os
import stat
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

from eccbridge.errors import UsageError

log = logging.getLogger(__name__)


class NativeBuildError(UsageError):
    """A C source cannot be built (gcc or a library missing, or a compile error), or the cache
    cannot be trusted."""


def cache_dir() -> Path:
    """Where built libraries are kept."""
    env = os.environ.get("ECCBRIDGE_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "eccbridge"


def check_private(directory: Path) -> None:
    """Refuse a cache directory that someone else could write into."""
    st = directory.stat()
    others = st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)
    if others or (hasattr(os, "geteuid") and st.st_uid != os.geteuid()):
        raise NativeBuildError(
            f"refusing the native-code cache {directory}: it is writable by others or owned "
            f"by another user (mode {stat.filemode(st.st_mode)}); run chmod go-w on it or set "
            "ECCBRIDGE_CACHE_DIR to a directory of your own"
        )


def digest(path: Path) -> str:
    """SHA-256 of a file's content."""
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 16), b""):
            h.update(chunk)
    return h.hexdigest()


def included_files(source: Path, command: Sequence[str]) -> list[Path]:
    """The headers ``source`` includes under ``command``'s flags (``gcc -M``), sorted."""
    flags: list[str] = []
    skip = False
    for arg in command[1:]:
        if skip:
            skip = False
            continue
        if arg == "-o":
            skip = True
        elif arg == str(source) or arg.startswith("-l") or "{out}" in arg:
            continue
        else:
            flags.append(arg)
    try:
        proc = subprocess.run(
            [command[0], *flags, "-M", str(source)], capture_output=True, text=True, check=False
        )
    except OSError:
        return []
    if proc.returncode != 0:
        return []  # the build itself will say what is wrong
    words = proc.stdout.replace("\\\n", " ").split()
    deps = {Path(w) for w in words[1:] if not w.endswith(":")}
    deps.discard(source)
    return sorted(d for d in deps if d.is_file())


def build_key(
    source: Path,
    command: Sequence[str],
    extra: bytes = b"",
    inputs: Sequence[Path] | None = None,
) -> str:
    """The cache key: source, included headers (or the caller's list of every other input,
    which spares a ``gcc -M`` run), command and ``extra``, hashed."""
    h = hashlib.sha256(source.read_bytes())
    for header in included_files(source, command) if inputs is None else inputs:
        h.update(str(header).encode() + b"\0" + header.read_bytes())
    h.update(" ".join(command).encode())
    h.update(b"\0" + extra)
    return h.hexdigest()[:16]


def build_library(
    source: Path,
    stem: str,
    command: Sequence[str],
    what: str,
    missing: Sequence[str] = (),
    *,
    key_extra: bytes = b"",
    inputs: Sequence[Path] | None = None,
) -> Path:
    """The built library for ``source``; ``command`` is gcc's, with ``{out}`` for the output.

    ``missing`` names tools the caller found absent: then a clear :class:`NativeBuildError`
    (``what`` says which library) instead of a compiler's message. ``key_extra`` goes into the
    cache key (a library's version the build links against); ``inputs``, every file the build
    reads besides ``source`` (else found with ``gcc -M``, half a second for a large build).
    """
    if missing:
        raise NativeBuildError(f"cannot build {what}: missing " + ", ".join(missing))
    directory = cache_dir()
    directory.mkdir(mode=0o700, parents=True, exist_ok=True)
    check_private(directory)
    target = directory / f"{stem}-{build_key(source, command, key_extra, inputs)}.so"
    record = target.with_name(target.name + ".sha256")
    if target.is_file() and record.is_file():
        if digest(target) == record.read_text(encoding="ascii").strip():
            return target
        log.warning("%s: %s does not match its recorded digest; rebuilding it", what, target)
    log.warning("building %s (first use; a second or two, then cached in %s)", what, directory)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{stem}-", suffix=".so", dir=directory)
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
        sha = digest(tmp)
        fd, rec_name = tempfile.mkstemp(prefix=f".{stem}-", suffix=".sha256", dir=directory)
        with os.fdopen(fd, "w", encoding="ascii") as fh:
            fh.write(sha + "\n")
        os.replace(tmp, target)
        os.replace(rec_name, record)
    finally:
        tmp.unlink(missing_ok=True)
    return target
