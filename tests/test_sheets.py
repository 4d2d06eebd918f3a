"""Contact sheets, difference images and PNG files of the lab (no bpy: Pillow and Blender's OpenImageIO)."""

import numpy as np
import pytest

from lama_lab import images, sheets

NAMES = "Émaille vert 緑 — Жёлтый λ ذهب"


@pytest.mark.unit
def test_01_png_round_trip_and_contact_sheet_layout(tmp_path):
    tile = np.full((20, 20, 3), 200, np.uint8)
    img = sheets.contact_sheet("T", ["A ROW", "B"], ["C1", "C2"], [[tile, None], [tile, tile]],
                               [["E 0.1", ""], ["", ""]])
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    path = tmp_path / "s.png"
    sheets.write_png(img, str(path), {"key": "abc"})
    assert (sheets.read_png(str(path)) == img).all()
    assert images.read_meta(str(path)) == {"key": "abc"}
    assert (img == sheets.MISSING).all(axis=2).sum() > 300  # the missing tile is visible, not a hole
    assert ((img == 200).all(axis=2)).sum() >= 3 * 20 * 20  # three tiles pasted whole
    assert not list(tmp_path.glob("*.part*"))  # the temporary name was renamed away


@pytest.mark.unit
def test_02_box_blur_and_difference_image():
    img = np.zeros((9, 9, 3))
    img[4, 4] = 9.0
    blurred = sheets.box_blur(img, 3)
    assert blurred[3:6, 3:6, 0] == pytest.approx(np.ones((3, 3))) and blurred[0, 0, 0] == 0.0
    diff = sheets.difference_image(np.full((4, 4, 3), 0.6), np.full((4, 4, 3), 0.5))
    assert diff.dtype == np.uint8 and (diff[..., 0] > diff[..., 2]).all()  # brighter -> red


@pytest.mark.unit
def test_03_non_ascii_names_are_drawn_in_fonts_that_have_them():
    """Regression (issue 11/13): the bitmap font printed every non-ASCII character as '?'."""
    assert sheets.font_folder() is not None, "Blender's fonts inside the bpy wheel were not found"
    for ch in NAMES.replace(" ", ""):
        name = sheets._font_name_for(ch)
        assert sheets._has_glyph(name, ch), f"{ch!r} (U+{ord(ch):04X}) has no glyph in {name}"
    tile = np.zeros((16, 16, 3), np.uint8)
    asked = sheets.contact_sheet([NAMES], ["row"], [""], [[tile]])
    as_before = sheets.contact_sheet(["".join(c if c.isascii() else "?" for c in NAMES)], ["row"], [""], [[tile]])
    assert asked.shape != as_before.shape or (asked != as_before).any()
    # The name is ink on the title line, as wide as its text.
    band = asked[:20]
    ink = np.nonzero((band > 120).any(axis=2).any(axis=0))[0]
    assert ink.size and ink.max() - ink.min() >= 0.8 * sheets.text_width(NAMES, sheets.TITLE_SIZE, bold=True)


@pytest.mark.unit
def test_04_labels_fit_and_write_png_checks_its_input(tmp_path):
    text, size = sheets.fit_text("x" * 400, 12, 100)
    assert text.endswith("\u2026") and sheets.text_width(text, size) <= 100
    assert sheets.fit_text("short", 12, 100) == ("short", 12)
    with pytest.raises(ValueError, match="HxWx3 uint8"):
        sheets.write_png(np.zeros((4, 4), np.uint8), str(tmp_path / "bad.png"))
    with pytest.raises(ValueError, match="HxWx3 uint8"):
        sheets.write_png(np.zeros((4, 4, 3), np.float32), str(tmp_path / "bad.png"))
    assert not any(tmp_path.iterdir())


@pytest.mark.unit
def test_05_shrink_box_filters_by_a_whole_factor():
    img = np.zeros((8, 12, 3), np.uint8)
    img[:, ::2] = 200
    small = sheets.shrink(img, 6)
    assert small.shape == (4, 6, 3) and (small == 100).all()
    assert sheets.shrink(img, 12) is img
