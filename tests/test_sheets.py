"""Contact sheets and difference images of the lab (no bpy)."""

import numpy as np
import pytest

from lama_lab import sheets


@pytest.mark.unit
def test_01_png_round_trip_and_contact_sheet_labels(tmp_path):
    tile = np.full((20, 20, 3), 200, np.uint8)
    img = sheets.contact_sheet("T", ["A ROW", "B"], ["C1", "C2"], [[tile, None], [tile, tile]],
                               [["E 0.1", ""], ["", ""]])
    path = tmp_path / "s.png"
    sheets.write_png(img, str(path))
    assert (sheets.read_png(str(path)) == img).all()
    assert (img == sheets.MISSING).all(axis=2).any()  # the missing tile is visible
    assert sheets.text_mask("AB").shape == (7, 11)


@pytest.mark.unit
def test_02_box_blur_and_difference_image():
    img = np.zeros((9, 9, 3))
    img[4, 4] = 9.0
    blurred = sheets.box_blur(img, 3)
    assert blurred[3:6, 3:6, 0] == pytest.approx(np.ones((3, 3))) and blurred[0, 0, 0] == 0.0
    diff = sheets.difference_image(np.full((4, 4, 3), 0.6), np.full((4, 4, 3), 0.5))
    assert diff.dtype == np.uint8 and (diff[..., 0] > diff[..., 2]).all()  # brighter -> red
