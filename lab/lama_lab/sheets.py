"""Contact sheets, difference images and PNG files in plain numpy (bpy-free).

Labels are drawn with a built-in 5x7 bitmap font so sheets need no font
file or imaging library; PNGs are written with ``zlib`` (PNG spec, W3C
2003: IHDR, one IDAT of filter-type-0 scanlines, IEND). All images here are
display-encoded uint8 RGB unless a function says it takes linear values.
"""

import struct
import zlib

import numpy as np

from .metrics import linear_to_srgb, luminance

# 5x7 glyphs, one string of 7 rows of 5 columns per character ("#" = ink).
_GLYPHS = {
    " ": ".....\n.....\n.....\n.....\n.....\n.....\n.....",
    "A": ".###.\n#...#\n#...#\n#####\n#...#\n#...#\n#...#",
    "B": "####.\n#...#\n#...#\n####.\n#...#\n#...#\n####.",
    "C": ".###.\n#...#\n#....\n#....\n#....\n#...#\n.###.",
    "D": "####.\n#...#\n#...#\n#...#\n#...#\n#...#\n####.",
    "E": "#####\n#....\n#....\n####.\n#....\n#....\n#####",
    "F": "#####\n#....\n#....\n####.\n#....\n#....\n#....",
    "G": ".###.\n#...#\n#....\n#.###\n#...#\n#...#\n.####",
    "H": "#...#\n#...#\n#...#\n#####\n#...#\n#...#\n#...#",
    "I": ".###.\n..#..\n..#..\n..#..\n..#..\n..#..\n.###.",
    "J": "..###\n...#.\n...#.\n...#.\n#..#.\n#..#.\n.##..",
    "K": "#...#\n#..#.\n#.#..\n##...\n#.#..\n#..#.\n#...#",
    "L": "#....\n#....\n#....\n#....\n#....\n#....\n#####",
    "M": "#...#\n##.##\n#.#.#\n#.#.#\n#...#\n#...#\n#...#",
    "N": "#...#\n#...#\n##..#\n#.#.#\n#..##\n#...#\n#...#",
    "O": ".###.\n#...#\n#...#\n#...#\n#...#\n#...#\n.###.",
    "P": "####.\n#...#\n#...#\n####.\n#....\n#....\n#....",
    "Q": ".###.\n#...#\n#...#\n#...#\n#.#.#\n#..#.\n.##.#",
    "R": "####.\n#...#\n#...#\n####.\n#.#..\n#..#.\n#...#",
    "S": ".####\n#....\n#....\n.###.\n....#\n....#\n####.",
    "T": "#####\n..#..\n..#..\n..#..\n..#..\n..#..\n..#..",
    "U": "#...#\n#...#\n#...#\n#...#\n#...#\n#...#\n.###.",
    "V": "#...#\n#...#\n#...#\n#...#\n#...#\n.#.#.\n..#..",
    "W": "#...#\n#...#\n#...#\n#.#.#\n#.#.#\n#.#.#\n.#.#.",
    "X": "#...#\n#...#\n.#.#.\n..#..\n.#.#.\n#...#\n#...#",
    "Y": "#...#\n#...#\n.#.#.\n..#..\n..#..\n..#..\n..#..",
    "Z": "#####\n....#\n...#.\n..#..\n.#...\n#....\n#####",
    "0": ".###.\n#...#\n#..##\n#.#.#\n##..#\n#...#\n.###.",
    "1": "..#..\n.##..\n..#..\n..#..\n..#..\n..#..\n.###.",
    "2": ".###.\n#...#\n....#\n...#.\n..#..\n.#...\n#####",
    "3": "#####\n...#.\n..#..\n...#.\n....#\n#...#\n.###.",
    "4": "...#.\n..##.\n.#.#.\n#..#.\n#####\n...#.\n...#.",
    "5": "#####\n#....\n####.\n....#\n....#\n#...#\n.###.",
    "6": "..##.\n.#...\n#....\n####.\n#...#\n#...#\n.###.",
    "7": "#####\n....#\n...#.\n..#..\n.#...\n.#...\n.#...",
    "8": ".###.\n#...#\n#...#\n.###.\n#...#\n#...#\n.###.",
    "9": ".###.\n#...#\n#...#\n.####\n....#\n...#.\n.##..",
    ".": ".....\n.....\n.....\n.....\n.....\n.##..\n.##..",
    ",": ".....\n.....\n.....\n.....\n.##..\n..#..\n.#...",
    ":": ".....\n.##..\n.##..\n.....\n.##..\n.##..\n.....",
    "-": ".....\n.....\n.....\n#####\n.....\n.....\n.....",
    "+": ".....\n..#..\n..#..\n#####\n..#..\n..#..\n.....",
    "=": ".....\n.....\n#####\n.....\n#####\n.....\n.....",
    "_": ".....\n.....\n.....\n.....\n.....\n.....\n#####",
    "/": "....#\n....#\n...#.\n..#..\n.#...\n#....\n#....",
    "(": "...#.\n..#..\n.#...\n.#...\n.#...\n..#..\n...#.",
    ")": ".#...\n..#..\n...#.\n...#.\n...#.\n..#..\n.#...",
    "%": "##..#\n##..#\n...#.\n..#..\n.#...\n#..##\n#..##",
    "<": "...#.\n..#..\n.#...\n#....\n.#...\n..#..\n...#.",
    ">": ".#...\n..#..\n...#.\n....#\n...#.\n..#..\n.#...",
    "?": ".###.\n#...#\n....#\n...#.\n..#..\n.....\n..#..",
    "'": "..#..\n..#..\n.#...\n.....\n.....\n.....\n.....",
}
GLYPH_W, GLYPH_H = 5, 7
_FONT = {ch: np.array([[c == "#" for c in row] for row in g.split("\n")], dtype=bool) for ch, g in _GLYPHS.items()}


def text_mask(text, scale=1):
    """Boolean ink mask of ``text`` (upper-cased; unknown characters print as '?')."""
    text = text.upper()
    h, w = GLYPH_H, len(text) * (GLYPH_W + 1) - 1 if text else 0
    out = np.zeros((h, max(w, 0)), dtype=bool)
    for i, ch in enumerate(text):
        out[:, i * (GLYPH_W + 1): i * (GLYPH_W + 1) + GLYPH_W] = _FONT.get(ch, _FONT["?"])
    if scale > 1:
        out = out.repeat(scale, axis=0).repeat(scale, axis=1)
    return out


def draw_text(img, text, x, y, color=(255, 255, 255), scale=1):
    """Draw ``text`` into uint8 ``img`` with its top-left corner at (x, y); clips at the edges."""
    m = text_mask(text, scale)
    h, w = m.shape
    y0, x0 = max(y, 0), max(x, 0)
    y1, x1 = min(y + h, img.shape[0]), min(x + w, img.shape[1])
    if y1 <= y0 or x1 <= x0:
        return img
    sub = m[y0 - y:y1 - y, x0 - x:x1 - x]
    img[y0:y1, x0:x1][sub] = color
    return img


def text_width(text, scale=1):
    return max(0, len(text) * (GLYPH_W + 1) - 1) * scale


def to_display(linear):
    """Linear float RGB(A) -> display uint8 RGB (Standard view: sRGB of clipped values)."""
    a = np.asarray(linear, dtype=np.float64)[..., :3]
    return np.round(linear_to_srgb(np.nan_to_num(a, nan=0.0)) * 255.0).astype(np.uint8)


# Signed difference images: luminance of (render - truth), blue where the
# render is darker, red where it is brighter, full colour at DIFF_RANGE.
# Both images are box-filtered over DIFF_BLUR x DIFF_BLUR pixels first: the
# truth's per-pixel noise (DESIGN.md: far above a BSDF render's) would
# otherwise hide the structure of the error.
DIFF_RANGE = 0.1
DIFF_BLUR = 3


def box_blur(img, k):
    """k x k box filter (k odd) of an HxWxC float image, edges clamped."""
    if k <= 1:
        return np.asarray(img, dtype=np.float64)
    a = np.asarray(img, dtype=np.float64)
    r = k // 2
    p = np.pad(a, ((r, r), (r, r), (0, 0)), mode="edge")
    c = np.cumsum(np.cumsum(p, axis=0), axis=1)
    c = np.pad(c, ((1, 0), (1, 0), (0, 0)))
    h, w = a.shape[:2]
    return (c[k:k + h, k:k + w] - c[:h, k:k + w] - c[k:k + h, :w] + c[:h, :w]) / (k * k)


def difference_image(test, ref, scale=DIFF_RANGE, blur=DIFF_BLUR):
    """Display uint8 RGB of the signed luminance difference test - ref (both box-filtered)."""
    t = box_blur(np.asarray(test, dtype=np.float64)[..., :3], blur)
    r = box_blur(np.asarray(ref, dtype=np.float64)[..., :3], blur)
    d = np.clip((luminance(t) - luminance(r)) / scale, -1.0, 1.0)
    pos, neg = np.maximum(d, 0.0), np.maximum(-d, 0.0)
    # Diverging map through black: red (1, 0.25, 0.1) positive, blue (0.1, 0.45, 1) negative, display-encoded.
    rgb = (pos[..., None] * np.array([1.0, 0.25, 0.1]) + neg[..., None] * np.array([0.1, 0.45, 1.0]))
    return np.round(np.clip(rgb, 0.0, 1.0) ** (1 / 2.2) * 255.0).astype(np.uint8)


def upscale(img, factor):
    """Nearest-neighbour enlargement (small previews stay readable on a sheet)."""
    return img if factor <= 1 else img.repeat(factor, axis=0).repeat(factor, axis=1)


def write_png(rgb8, path):
    """Write an HxWx3 uint8 image (top row first) as an 8-bit RGB PNG."""
    a = np.ascontiguousarray(rgb8, dtype=np.uint8)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"write_png expects HxWx3 uint8, got {a.shape}")
    h, w = a.shape[:2]
    raw = np.concatenate([np.zeros((h, 1), dtype=np.uint8), a.reshape(h, w * 3)], axis=1).tobytes()

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    with open(path, "wb") as fh:
        fh.write(b"\x89PNG\r\n\x1a\n")
        fh.write(chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)))
        fh.write(chunk(b"IDAT", zlib.compress(raw, 9)))
        fh.write(chunk(b"IEND", b""))


def read_png(path):
    """Read back a PNG written by :func:`write_png` (8-bit RGB, filter 0 only) -- for tests."""
    with open(path, "rb") as fh:
        data = fh.read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(f"{path}: not a PNG file")
    pos, idat = 8, b""
    w = h = None
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos:pos + 4])
        tag, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        if tag == b"IHDR":
            w, h, depth, ctype = struct.unpack(">IIBB", body[:10])
            if depth != 8 or ctype != 2:
                raise ValueError(f"{path}: only 8-bit RGB PNGs are read here")
        elif tag == b"IDAT":
            idat += body
        pos += 12 + n
    raw = np.frombuffer(zlib.decompress(idat), dtype=np.uint8).reshape(h, 1 + w * 3)
    if raw[:, 0].any():
        raise ValueError(f"{path}: uses PNG row filters this reader does not decode")
    return raw[:, 1:].reshape(h, w, 3).copy()


BACKGROUND = (24, 24, 24)
INK = (235, 235, 235)
DIM_INK = (150, 150, 150)
MISSING = (70, 20, 20)


def contact_sheet(title, row_labels, col_labels, tiles, captions=None, tile_size=None, scale=1):
    """Labelled grid of uint8 tiles.

    ``tiles[r][c]`` is an HxWx3 uint8 image or None (drawn as a dark red
    "missing" tile, so a failed render is visible, not a hole); ``captions``
    (same shape, optional strings) are printed under each tile, e.g. its error.
    """
    nrows, ncols = len(row_labels), len(col_labels)
    if tile_size is None:
        shapes = [t.shape[:2] for row in tiles for t in row if t is not None]
        tile_size = shapes[0] if shapes else (32, 32)
    th, tw = tile_size
    pad = 4 * scale
    line = (GLYPH_H + 3) * scale
    label_w = max(text_width(s, scale) for s in row_labels) + 2 * pad
    cap_h = line if captions else 0
    cap_w = max((text_width(c or "") for row in (captions or []) for c in row), default=0)
    col_w = max(tw, cap_w, max(text_width(s, scale) for s in col_labels)) + 2 * pad
    head = 2 * line + pad
    height = head + nrows * (th + cap_h + pad) + pad
    width = label_w + ncols * col_w + pad
    width = max(width, text_width(title, scale) + 2 * pad)
    img = np.empty((height, width, 3), dtype=np.uint8)
    img[:] = BACKGROUND
    draw_text(img, title, pad, pad, INK, scale)
    for c, label in enumerate(col_labels):
        x = label_w + c * col_w + max(0, (tw - text_width(label, scale)) // 2)  # wide labels start at the tile
        draw_text(img, label, x, pad + line, INK, scale)
    for r, label in enumerate(row_labels):
        y = head + r * (th + cap_h + pad)
        draw_text(img, label, pad, y + (th - GLYPH_H * scale) // 2, INK, scale)
        for c in range(ncols):
            x = label_w + c * col_w
            tile = tiles[r][c]
            if tile is None:
                img[y:y + th, x:x + tw] = MISSING
                draw_text(img, "MISSING", x + 2, y + 2, INK, 1)
            else:
                t = tile[:th, :tw]
                img[y:y + t.shape[0], x:x + t.shape[1]] = t
            if captions and captions[r][c]:
                draw_text(img, captions[r][c], x, y + th + 2 * scale, DIM_INK, 1)
    return img
