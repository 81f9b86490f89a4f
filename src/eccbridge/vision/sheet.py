"""The marker sheet: every marker of a layout at its printed size, on one A4 page.

``eccbridge track markers --out markers.pdf`` (or ``.png``) draws the case's markers and the
discs' markers (the latter mirrored, for the 45-degree mirrors: their reflection reads right),
each with its id, its side and where it goes, and a 100 mm rule to check that the printer kept
the scale (print at 100 %, no "fit to page"). The PDF is written by hand (one page, one image
at its physical size, deflate-compressed), so nothing beyond OpenCV is needed; the PNG carries
its resolution (``pHYs``), so image viewers and printers know its size too.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from eccbridge.errors import UsageError
from eccbridge.vision.layout import MarkerLayout

U8Array = npt.NDArray[np.uint8]
A4_MM = (210.0, 297.0)
PLACES = {
    0: "case, front left",
    1: "case, rear left",
    2: "case, rear right",
    3: "case, front right",
}


def _marker(dictionary: cv2.aruco.Dictionary, marker_id: int, side_px: int) -> U8Array:
    return np.asarray(cv2.aruco.generateImageMarker(dictionary, marker_id, side_px), np.uint8)


def render_sheet(layout: MarkerLayout, dpi: int = 300) -> U8Array:
    """The page as a grey image at ``dpi``."""
    px_mm = dpi / 25.4
    w, h = round(A4_MM[0] * px_mm), round(A4_MM[1] * px_mm)
    page = np.full((h, w), 255, np.uint8)
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, layout.dictionary))
    font, scale, thick = cv2.FONT_HERSHEY_SIMPLEX, dpi / 300 * 0.9, max(1, dpi // 150)
    x, y = round(15 * px_mm), round(20 * px_mm)
    cv2.putText(
        page,
        f"eccbridge markers ({layout.dictionary}); print at 100 %",
        (x, y),
        font,
        scale * 1.2,
        0,
        thick,
        cv2.LINE_AA,
    )
    y += round(12 * px_mm)
    col = x
    row_h = 0
    items = [(m.id, m.side_m, PLACES.get(m.id, "case"), False) for m in layout.case]
    items += [(q.id, q.side_m, f"disc of wheel {q.wheel} (mirrored)", True) for q in layout.discs]
    for marker_id, side_m, place, mirrored in items:
        side = round(side_m * 1000 * px_mm)
        quiet = round(side / 6)  # one bit cell of white all round
        box = side + 2 * quiet
        if col + box > w - x:
            col, y = x, y + row_h + round(14 * px_mm)
            row_h = 0
        img = _marker(d, marker_id, side)
        if mirrored:
            img = np.ascontiguousarray(img[:, ::-1])
        page[y + quiet : y + quiet + side, col + quiet : col + quiet + side] = img
        cv2.rectangle(page, (col, y), (col + box, y + box), 160, 1)  # cut line
        cv2.putText(
            page,
            f"id {marker_id}, {side_m * 1000:g} mm",
            (col, y + box + round(5 * px_mm)),
            font,
            scale * 0.8,
            0,
            thick,
            cv2.LINE_AA,
        )
        cv2.putText(
            page, place, (col, y + box + round(9 * px_mm)), font, scale * 0.7, 0, thick, cv2.LINE_AA
        )
        col += box + round(12 * px_mm)
        row_h = max(row_h, box)
    y += row_h + round(22 * px_mm)
    length = round(100 * px_mm)
    cv2.rectangle(page, (x, y), (x + length, y + round(3 * px_mm)), 0, -1)
    for k in range(11):
        tick = x + round(k * 10 * px_mm)
        cv2.line(page, (tick, y), (tick, y - round(2 * px_mm)), 0, thick)
    cv2.putText(
        page,
        "100 mm: check with a ruler",
        (x, y + round(9 * px_mm)),
        font,
        scale * 0.8,
        0,
        thick,
        cv2.LINE_AA,
    )
    return page


def _png(image: U8Array, dpi: int) -> bytes:
    """A grey PNG with its resolution (``pHYs``, pixels per metre)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data))
            + kind
            + data
            + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
        )

    h, w = image.shape
    raw = b"".join(b"\x00" + image[r].tobytes() for r in range(h))
    ppm = round(dpi / 0.0254)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
        + chunk(b"pHYs", struct.pack(">IIB", ppm, ppm, 1))
        + chunk(b"IDAT", zlib.compress(raw, 9))
        + chunk(b"IEND", b"")
    )


def _pdf(image: U8Array) -> bytes:
    """A one-page A4 PDF showing ``image`` over the whole page."""
    h, w = image.shape
    pw, ph = A4_MM[0] / 25.4 * 72, A4_MM[1] / 25.4 * 72
    data = zlib.compress(image.tobytes(), 9)
    content = f"q {pw:.3f} 0 0 {ph:.3f} 0 0 cm /Im0 Do Q".encode()
    objects = [
        b"<< /Type /Catalog /Pages 2 0 R >>",
        b"<< /Type /Pages /Kids [3 0 R] /Count 1 >>",
        (
            f"<< /Type /Page /Parent 2 0 R /MediaBox [0 0 {pw:.3f} {ph:.3f}] "
            "/Resources << /XObject << /Im0 4 0 R >> >> /Contents 5 0 R >>"
        ).encode(),
        (
            f"<< /Type /XObject /Subtype /Image /Width {w} /Height {h} /ColorSpace /DeviceGray "
            f"/BitsPerComponent 8 /Filter /FlateDecode /Length {len(data)} >>\nstream\n"
        ).encode()
        + data
        + b"\nendstream",
        f"<< /Length {len(content)} >>\nstream\n".encode() + content + b"\nendstream",
    ]
    out = bytearray(b"%PDF-1.4\n")
    offsets = []
    for i, obj in enumerate(objects, start=1):
        offsets.append(len(out))
        out += f"{i} 0 obj\n".encode() + obj + b"\nendobj\n"
    xref = len(out)
    out += f"xref\n0 {len(objects) + 1}\n0000000000 65535 f \n".encode()
    out += b"".join(f"{o:010d} 00000 n \n".encode() for o in offsets)
    out += (
        f"trailer\n<< /Size {len(objects) + 1} /Root 1 0 R >>\nstartxref\n{xref}\n%%EOF\n"
    ).encode()
    return bytes(out)


def write_sheet(path: Path, layout: MarkerLayout | None = None, dpi: int = 300) -> None:
    """Write the sheet as PDF or PNG (by ``path``'s suffix)."""
    suffix = path.suffix.lower()
    if suffix not in (".pdf", ".png"):
        raise UsageError(f"--out must end in .pdf or .png, got {path.name!r}")
    page = render_sheet(layout or MarkerLayout(), dpi)
    data = _pdf(page) if suffix == ".pdf" else _png(page, dpi)
    try:
        path.write_bytes(data)
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None
