"""Fixtures of the conformance suite: ``backend`` (each device under test) and ``client``.

Every test in this directory runs once per selected backend (``backends.selected()``). A backend
is started once per session; ``client`` opens a fresh port for each test and, when the device is
shared between tests, normalises its state first.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from backends import BACKENDS, Backend, selected
from raw_client import RawClient

from eccbridge import protocol as p


@pytest.fixture(scope="session")
def _backend_stack() -> Iterator[dict[str, Backend]]:
    started: dict[str, Backend] = {}
    with ExitStack() as stack:

        class Lazy(dict[str, Backend]):
            def __missing__(self, name: str) -> Backend:
                backend = stack.enter_context(BACKENDS[name]())
                self[name] = backend
                return backend

        yield Lazy(started)


@pytest.fixture(params=selected())
def backend(request: pytest.FixtureRequest, _backend_stack: dict[str, Backend]) -> Backend:
    """One device under test, started once per session."""
    name: str = request.param
    return _backend_stack[name]


@pytest.fixture
def client(backend: Backend) -> Iterator[RawClient]:
    """A raw client on a fresh port to the backend's device, in a known state."""
    port = backend.open()
    try:
        c = RawClient(port, lambda: backend.clock(port))
        c.normalize()
        yield c
        if backend.shared:
            c.keepalive_s = None
            c.send(p.Stop())
    finally:
        port.close()
