"""The native-code cache (sim_backend.native): what is loaded is what was built (issue 14.9)."""

from __future__ import annotations

import logging
import os
import shutil
from pathlib import Path

import pytest

from sim_backend import native
from sim_backend.avr import build

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    directory = tmp_path / "cache"
    monkeypatch.setenv("ECCBRIDGE_CACHE_DIR", str(directory))
    return directory


def _source(tmp: Path, value: int = 1) -> tuple[Path, list[str]]:
    (tmp / "inc").mkdir(exist_ok=True)
    (tmp / "inc" / "answer.h").write_text(f"#define ANSWER {value}\n")
    src = tmp / "lib.c"
    src.write_text('#include "answer.h"\nint answer(void) { return ANSWER; }\n')
    command = ["gcc", "-O1", "-fPIC", "-shared", f"-I{tmp / 'inc'}", "-o", "{out}", str(src)]
    return src, command


def test_a_replaced_library_is_rebuilt_not_loaded(cache: Path, tmp_path: Path) -> None:
    src, command = _source(tmp_path)
    lib = native.build_library(src, "t", command, "the test library")
    built = lib.read_bytes()
    lib.write_bytes(b"\x7fELF not what was built")  # someone replaced it under the same name
    again = native.build_library(src, "t", command, "the test library")
    assert again == lib and again.read_bytes() == built
    record = lib.with_name(lib.name + ".sha256").read_text().strip()
    assert native.digest(again) == record


def test_the_key_covers_included_headers_and_extra(cache: Path, tmp_path: Path) -> None:
    src, command = _source(tmp_path, 1)
    first = native.build_library(src, "t", command, "the test library")
    _source(tmp_path, 2)  # the same .c, another header
    second = native.build_library(src, "t", command, "the test library")
    assert second != first  # on main: the same name, the stale library
    third = native.build_library(src, "t", command, "x", key_extra=b"libsimavr 9.9")
    assert third not in (first, second)


def test_a_cache_writable_by_others_is_refused(cache: Path, tmp_path: Path) -> None:
    cache.mkdir()
    os.chmod(cache, 0o777)
    src, command = _source(tmp_path)
    with pytest.raises(native.NativeBuildError, match="writable by others"):
        native.build_library(src, "t", command, "the test library")
    os.chmod(cache, 0o755)
    assert native.build_library(src, "t", command, "the test library").is_file()


def test_a_build_is_announced_once(
    cache: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    src, command = _source(tmp_path)
    with caplog.at_level(logging.INFO, logger="sim_backend.native"):
        native.build_library(src, "t", command, "the test library")
        native.build_library(src, "t", command, "the test library")
    building = [r for r in caplog.records if "building the test library" in r.getMessage()]
    assert len(building) == 1


def test_simavr_include_and_version_come_from_the_system() -> None:
    include = build.simavr_include()
    if (build.FALLBACK_INCLUDE / "sim_avr.h").is_file():
        assert (include / "sim_avr.h").is_file()
    if shutil.which("pkg-config") and build._pkg_config("--modversion"):
        assert build._pkg_config("--modversion").encode() in build.simavr_version()
