"""RGB8 PNG files written with the standard library alone (one IDAT, no
filtering), for the frames `uvo infer` reads in the streaming test."""

import struct
import zlib


def _chunk(kind, data):
    body = kind + data
    return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))


def write_rgb(path, rgb):
    """rgb: (H, W, 3) uint8."""
    h, w, _ = rgb.shape
    rows = b"".join(b"\x00" + rgb[y].tobytes() for y in range(h))
    png = b"\x89PNG\r\n\x1a\n"
    png += _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += _chunk(b"IDAT", zlib.compress(rows))
    png += _chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(png)
