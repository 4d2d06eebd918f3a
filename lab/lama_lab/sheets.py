"""Contact sheets, difference images and PNG files of the lab (no bpy).

Text and layout are drawn with Pillow (pinned in requirements.txt) in the fonts Blender ships
inside the bpy wheel (``bpy/<X.Y>/datafiles/fonts``): Inter, Blender's UI font, for Latin, Greek
and Cyrillic, then the Noto families (CJK, Arabic, Hebrew, Devanagari, Thai ...), DejaVu and the
symbol and emoji fonts as per-character fallbacks, so a label takes any Unicode name. Without the
bpy wheel, Pillow's built-in scalable font is used (Latin only). PNG files are read and written
through OpenImageIO (:mod:`lama_lab.images`: checked, atomic writes). All images here are
display-encoded uint8 RGB unless a function says it takes linear values.
"""

import os
from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from . import images
from .metrics import linear_to_srgb, luminance

# -- fonts ------------------------------------------------------------------------------------------

PRIMARY_FONT = "Inter.woff2"
# Tried in order for a character the primary font lacks.
FALLBACK_FONTS = (
    "DejaVuSansMono.woff2",
    "Noto Sans CJK Regular.woff2",
    "NotoSansArabic-VariableFont_wdth,wght.woff2",
    "NotoSansHebrew-Regular.woff2",
    "NotoSansDevanagari-Regular.woff2",
    "NotoSansBengali-VariableFont_wdth,wght.woff2",
    "NotoSansThai-VariableFont_wdth,wght.woff2",
    "NotoSansArmenian-VariableFont_wdth,wght.woff2",
    "NotoSansGeorgian-VariableFont_wdth,wght.woff2",
    "NotoSansEthiopic-Regular.woff2",
    "NotoSansGujarati-Regular.woff2",
    "NotoSansGurmukhi-VariableFont_wdth,wght.woff2",
    "NotoSansKannada-VariableFont_wdth,wght.woff2",
    "NotoSansKhmer-VariableFont_wdth,wght.woff2",
    "NotoSansMalayalam-VariableFont_wdth,wght.woff2",
    "NotoSansMyanmar-Regular.woff2",
    "NotoSansTamil-VariableFont_wdth,wght.woff2",
    "NotoSansTelugu-VariableFont_wdth,wght.woff2",
    "NotoSansJavanese-Regular.woff2",
    "NotoSansMath-Regular.woff2",
    "NotoSansSymbols-VariableFont_wght.woff2",
    "NotoSansSymbols2-Regular.woff2",
    "NotoEmoji-VariableFont_wght.woff2",
)
_NO_GLYPH = "\U0010fffd"  # a private-use code point no font maps: its mask is the font's .notdef


@lru_cache(maxsize=1)
def font_folder():
    """Blender's font folder inside the bpy wheel, or None (then Pillow's built-in font is used)."""
    folder = images.blender_datafiles("fonts")
    return folder if folder and os.path.isfile(os.path.join(folder, PRIMARY_FONT)) else None


@lru_cache(maxsize=256)
def _font(name, size, bold=False):
    folder = font_folder()
    if name is None or folder is None:
        return ImageFont.load_default(size)
    font = ImageFont.truetype(os.path.join(folder, name), size)
    if bold:
        try:
            font.set_variation_by_name("Bold")
        except (OSError, ValueError):
            pass  # not a variable font
    return font


@lru_cache(maxsize=4096)
def _has_glyph(name, ch):
    font = _font(name, 16)
    mask, tofu = font.getmask(ch), font.getmask(_NO_GLYPH)
    return not (mask.size == tofu.size and bytes(mask) == bytes(tofu))


def _font_name_for(ch):
    if font_folder() is None:
        return None
    if ch.isspace() or not ch.isprintable() or _has_glyph(PRIMARY_FONT, ch):
        return PRIMARY_FONT
    for name in FALLBACK_FONTS:
        if os.path.isfile(os.path.join(font_folder(), name)) and _has_glyph(name, ch):
            return name
    return PRIMARY_FONT  # nothing has it: the primary font's .notdef box shows where


def _runs(text):
    """[(font name, text)]: consecutive characters set in the same font."""
    runs = []
    for ch in text:
        name = _font_name_for(ch)
        if runs and runs[-1][0] == name:
            runs[-1][1] += ch
        else:
            runs.append([name, ch])
    return [(n, t) for n, t in runs]


def text_width(text, size=12, bold=False):
    """Width in pixels of one line of ``text`` at ``size`` pixels."""
    return int(round(sum(_font(n, size, bold and n == PRIMARY_FONT).getlength(t) for n, t in _runs(text))))


def line_height(size):
    ascent, descent = _font(PRIMARY_FONT if font_folder() else None, size).getmetrics()
    return ascent + descent


def draw_text(draw, x, y, text, size=12, fill=(235, 235, 235), bold=False):
    """Draw one line of ``text`` with its top-left corner at (x, y) on a Pillow ``ImageDraw``."""
    ascent, _ = _font(PRIMARY_FONT if font_folder() else None, size).getmetrics()
    for name, run in _runs(text):
        font = _font(name, size, bold and name == PRIMARY_FONT)
        draw.text((x, y + ascent), run, font=font, fill=tuple(fill), anchor="ls")
        x += font.getlength(run)
    return x


def fit_text(text, size, width, min_size=None):
    """(text, size): ``text`` at ``size`` or smaller (to ``min_size``) to fit ``width``, else cut with an ellipsis."""
    min_size = min_size or max(8, int(size * 0.7))
    while size > min_size and text_width(text, size) > width:
        size -= 1
    if text_width(text, size) <= width:
        return text, size
    while text and text_width(text + "\u2026", size) > width:
        text = text[:-1]
    return text + "\u2026", size


# -- display values and difference images --------------------------------------------------------------


def to_display(linear):
    """Linear float RGB(A) -> display uint8 RGB (Standard view: sRGB of clipped values)."""
    a = np.asarray(linear, dtype=np.float64)[..., :3]
    return np.round(linear_to_srgb(np.nan_to_num(a, nan=0.0)) * 255.0).astype(np.uint8)


# Signed difference images: luminance of (render - truth), blue where the
# render is darker, red where it is brighter, full colour at DIFF_RANGE.
# Both images are box-filtered over DIFF_BLUR x DIFF_BLUR pixels first: the
# truth's per-pixel noise (far above a BSDF render's) would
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


def shrink(img, max_width):
    """Box-filtered reduction by a whole factor so the width is at most ``max_width`` (uint8 in, uint8 out)."""
    factor = -(-img.shape[1] // max_width)
    if factor <= 1:
        return img
    h, w = (img.shape[0] // factor) * factor, (img.shape[1] // factor) * factor
    c = img.shape[2]
    small = img[:h, :w].astype(np.float64).reshape(h // factor, factor, w // factor, factor, c).mean(axis=(1, 3))
    return np.round(small).astype(img.dtype) if img.dtype == np.uint8 else small


# -- PNG files ----------------------------------------------------------------------------------------


def write_png(rgb8, path, meta=None):
    """Write an HxWx3 uint8 image (top row first) as an 8-bit RGB PNG (atomic, read back; ``meta`` in its header)."""
    a = np.ascontiguousarray(rgb8)
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"write_png expects HxWx3 uint8, got {a.dtype} {a.shape}")
    images.write_png(a, path, meta)


def read_png(path):
    """An 8-bit image as HxWx3 uint8 RGB (grey expanded, alpha dropped)."""
    a = images.read_uint8(path)
    if a.shape[2] < 3:
        a = np.repeat(a[..., :1], 3, axis=2)
    return np.ascontiguousarray(a[..., :3])


# -- contact sheets ----------------------------------------------------------------------------------

BACKGROUND = (24, 24, 24)
INK = (235, 235, 235)
ACCENT = (222, 200, 140)
DIM_INK = (150, 150, 150)
MISSING = (70, 20, 20)
TITLE_SIZE, LABEL_SIZE, CAPTION_SIZE = 15, 12, 11


def _lines(text):
    if text is None:
        return []
    if isinstance(text, str):
        return text.split("\n")
    return [line for part in text for line in str(part).split("\n")]


def contact_sheet(title, row_labels, col_labels, tiles, captions=None, tile_size=None, scale=1):
    """Labelled grid of uint8 tiles, as an HxWx3 uint8 image.

    ``title`` is a string or a list of lines (the first bold, the second in the accent colour, the
    rest dimmed: name, mode, how it was rendered). Row labels sit left of their row, column
    labels above their column (a label wider than its tile starts at the tile's left edge);
    either may hold several lines (``\\n``). ``tiles[r][c]`` is an HxWx3 uint8 image or None
    (drawn as a dark red "missing" tile, so a failed render is visible, not a hole);
    ``captions`` (same shape, optional strings) are printed under each tile, e.g. its error.
    ``scale`` multiplies the text sizes and gaps.
    """
    nrows, ncols = len(row_labels), len(col_labels)
    if tile_size is None:
        shapes = [t.shape[:2] for row in tiles for t in row if t is not None]
        tile_size = shapes[0] if shapes else (32, 32)
    th, tw = tile_size
    pad = 4 * scale
    title_sizes = [TITLE_SIZE * scale] + [LABEL_SIZE * scale] * 64
    title_lines = _lines(title)
    label_size, cap_size = LABEL_SIZE * scale, CAPTION_SIZE * scale
    lh, ch = line_height(label_size), line_height(cap_size)
    max_label_w = max(2 * tw, 220 * scale)
    rows = [[fit_text(line, label_size, max_label_w) for line in _lines(s)] for s in row_labels]
    label_w = max((text_width(t, s) for row in rows for t, s in row), default=0)
    label_w = label_w + 2 * pad if label_w else pad
    cols = [[fit_text(line, label_size, max(tw, 2 * max_label_w)) for line in _lines(s)] for s in col_labels]
    col_lines = max((len(c) for c in cols), default=0)
    cap_rows = [[c or "" for c in row] for row in (captions or [])]
    cap_w = max((text_width(c, cap_size) for row in cap_rows for c in row), default=0)
    col_w = max([tw, cap_w] + [text_width(t, s) for c in cols for t, s in c]) + 2 * pad
    title_h = sum(line_height(title_sizes[i]) + 2 for i in range(len(title_lines)))
    head = pad + title_h + col_lines * (lh + 2) + pad
    cap_h = ch + 2 * scale if captions else 0
    row_h = [max(th, len(r) * (lh + 2)) + cap_h + pad for r in rows]
    height = head + sum(row_h) + pad
    width = label_w + ncols * col_w + pad
    width = max(width, max((text_width(t, title_sizes[i], i == 0) for i, t in enumerate(title_lines)),
                           default=0) + 2 * pad)
    img = Image.new("RGB", (int(width), int(height)), BACKGROUND)
    draw = ImageDraw.Draw(img)
    y = pad
    for i, line in enumerate(title_lines):
        colour = INK if i == 0 else ACCENT if i == 1 else DIM_INK
        draw_text(draw, pad, y, line, title_sizes[i], colour, bold=i == 0)
        y += line_height(title_sizes[i]) + 2
    for c, lines in enumerate(cols):
        for j, (line, size) in enumerate(lines):
            x = label_w + c * col_w + pad + max(0, (tw - text_width(line, size)) // 2)
            draw_text(draw, x, y + j * (lh + 2), line, size, INK)
    y = head
    for r in range(nrows):
        lines = rows[r]
        ly = y + max(0, (th - len(lines) * (lh + 2)) // 2)
        for j, (line, size) in enumerate(lines):
            draw_text(draw, pad, ly + j * (lh + 2), line, size, INK)
        for c in range(ncols):
            x = label_w + c * col_w + pad
            tile = tiles[r][c] if c < len(tiles[r]) else None
            if tile is None:
                draw.rectangle((x, y, x + tw - 1, y + th - 1), fill=MISSING)
                draw_text(draw, x + 2, y + 2, "missing", cap_size, INK)
            else:
                t = np.ascontiguousarray(np.asarray(tile, np.uint8)[:th, :tw, :3])
                img.paste(Image.fromarray(t, "RGB"), (int(x), int(y)))
            if captions and cap_rows[r][c]:
                draw_text(draw, x, y + th + scale, cap_rows[r][c], cap_size, DIM_INK)
        y += row_h[r]
    return np.asarray(img, dtype=np.uint8).copy()
