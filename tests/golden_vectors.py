"""The golden vectors of ``tests/vectors/protocol.json`` as messages, for the codec tests.

JSON has no tuples or bytes: ``PROFILE_DATA.points`` is a list of ``[x, y]`` lists and a byte
array (the settings' ``name``) a list of integers.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from eccbridge import protocol as p

VECTORS: list[dict[str, Any]] = json.loads(
    (Path(__file__).parent / "vectors" / "protocol.json").read_text()
)


def message_from_json(type_name: str, fields: dict[str, Any]) -> Any:
    """A message of the golden vectors' JSON: points as lists of [x, y], byte arrays as lists."""
    spec = p.spec_of(type_name)
    values = dict(fields)
    for f in spec.layout:
        if isinstance(f.wtype, p.messages.Array):
            if f.wtype.element == "u8":
                values[f.name] = bytes(values[f.name])
            else:
                values[f.name] = tuple(tuple(item) for item in values[f.name])
    return spec.cls(**values)


def scalar_values(msg: Any) -> list[tuple[str, Any]]:
    """(wire type, value) of every scalar of a message in payload order, arrays unrolled."""
    spec = p.SPEC_BY_CLASS[type(msg)]
    out: list[tuple[str, Any]] = []
    for f, value in zip(spec.layout, msg, strict=True):
        if not isinstance(f.wtype, p.messages.Array):
            out.append((f.wtype, value))
        elif f.wtype.element == "u8" or isinstance(f.wtype.element, str):
            out += [(str(f.wtype.element), x) for x in value]
        else:
            types = [t for _, t in f.wtype.element.fields]
            out += [(t, x) for item in value for t, x in zip(types, item, strict=True)]
    return out
