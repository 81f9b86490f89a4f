"""CRC-16/CCITT-FALSE of the frame trailer (spec §1), computed by :func:`binascii.crc_hqx` in C."""

from __future__ import annotations

import binascii

CRC_INIT = 0xFFFF


def crc16_ccitt(data: bytes | bytearray | memoryview, crc: int = CRC_INIT) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor) of ``data``.

    ``crc`` continues an earlier computation. ``crc16_ccitt(b"123456789") == 0x29B1``.
    """
    return binascii.crc_hqx(data, crc)
