"""docs/paper-reproduction.md is what its generator produces now (no stale numbers)."""

from __future__ import annotations

from pathlib import Path

from eccbridge.studies.reproduction import generate

ROOT = Path(__file__).resolve().parent.parent


def test_document_is_up_to_date(tmp_path: Path) -> None:
    text = generate(tmp_path)
    committed = (ROOT / "docs" / "paper-reproduction.md").read_text(encoding="utf-8")
    assert text == committed, "rerun: python -m eccbridge.studies.reproduction"
    for name in ("paper-fig8-x.svg", "paper-x-zoom.svg", "paper-table2-x.svg", "planar-sweep.svg"):
        fresh = (tmp_path / "img" / name).read_text(encoding="utf-8")
        assert fresh == (ROOT / "docs" / "img" / name).read_text(encoding="utf-8"), name
        assert f"img/{name}" in text
