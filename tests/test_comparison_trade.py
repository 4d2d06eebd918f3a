"""The speed/accuracy trade (issue 10): curves from the records, where a mode flattens, where the truth
crosses it, the report's sentences and the PNG (bpy-free)."""

import math

import numpy as np
import pytest

from lama_lab import comparison as cmp
from lama_lab import tradeplot

pytestmark = pytest.mark.unit


def _truth(case, points):
    return {"set": "ior", "case": case, "mode": cmp.GROUND_TRUTH, "noise_floor_rmse_down4": 0.001,
            "trade": [{"samples": n, "seconds": s, "error": e} for n, s, e in points]}


def _mode(case, mode, backend, points):
    return {"set": "ior", "case": case, "mode": mode, "backend": backend,
            "trade": [{"samples": n, "seconds": s, "error": e} for n, s, e in points]}


def records():
    # The truth: unbiased, error ~ 1/sqrt(samples); a mode with a bias of 0.03; Fresnel Blend flat at 0.3.
    truth = [(n, n * 0.01, 0.16 / math.sqrt(n)) for n in (16, 64, 256)]
    biased = [(n, n * 0.001, math.sqrt(0.03 ** 2 + (0.1 / math.sqrt(n)) ** 2)) for n in (4, 16, 64, 256)]
    return [_truth("a", truth), _truth("b", truth),
            _mode("a", "ROUGH_COATING", "osl", biased), _mode("b", "ROUGH_COATING", "osl", biased),
            _mode("a", "FRESNEL_BLEND", "native", [(4, 0.004, 0.3), (256, 0.256, 0.3)]),
            _mode("c", "FRESNEL_BLEND", "native", [(4, 0.004, 9.0)])]  # a case without a truth curve: left out


def test_01_curves_average_the_cases_that_have_every_point():
    found = tradeplot.curves(records())
    assert [n for n, _, _ in found["truth"]] == [16, 64, 256]
    assert found["truth"][0][2] == pytest.approx(0.04)
    assert set(found) == {"truth", ("osl", "ROUGH_COATING"), ("native", "FRESNEL_BLEND")}
    assert found[("native", "FRESNEL_BLEND")] == [(4, 0.004, 0.3), (256, 0.256, 0.3)]  # case c is not averaged in


def test_02_plateau_where_it_stops_improving_and_the_truth_crossing():
    facts = tradeplot.analyse(tradeplot.curves(records()))
    rc = facts[("osl", "ROUGH_COATING")]
    assert rc["plateau_error"] == pytest.approx(math.sqrt(0.03 ** 2 + 0.1 ** 2 / 256))
    assert rc["stops_improving_at"] == 64  # 64 spp's 0.0325 is within 10 % of 0.0306, 16 spp's 0.039 is not
    # The truth (0.16/sqrt(n) at 0.01 s per sample) reaches 0.0306 at n = 27, 0.27 s: interpolated (log-log, exact
    # for a power law), not extrapolated.
    assert not rc["extrapolated"]
    assert rc["truth_seconds"] == pytest.approx(0.01 * (0.16 / rc["plateau_error"]) ** 2, rel=1e-6)
    fb = facts[("native", "FRESNEL_BLEND")]
    assert fb["stops_improving_at"] == 4 and fb["truth_seconds"] == pytest.approx(0.16, rel=1e-6)  # before 16 spp


def test_03_crossing_beyond_the_truths_last_point_is_extrapolated():
    truth = [(16, 0.16, 0.04), (64, 0.64, 0.02)]
    seconds, extrapolated = tradeplot.truth_crossing(truth, 0.01)
    assert extrapolated and seconds == pytest.approx(0.64 * 4)  # error ~ 1/sqrt(seconds)
    assert tradeplot.truth_crossing(truth, 0.5) == (0.16, False)  # the first point already reaches it
    assert tradeplot.truth_crossing([], 0.1) == (None, False)


def test_04_sentences_say_bias_plateau_and_what_the_truth_pays():
    lines = tradeplot.sentences(records())
    assert len(lines) == 2
    assert lines[0].startswith("Rough Coating (Cycles OSL): error 0.0306 at 256 spp, within 10 % of it from 64 spp")
    assert "the truth reaches that error after" in lines[0]


def test_05_plot_is_a_png_with_one_panel_per_backend(tmp_path):
    from PIL import Image

    path = tradeplot.write_plot(records(), str(tmp_path / "trade.png"))
    assert path and (tmp_path / "trade.png").is_file() and not list(tmp_path.glob("*.part*"))
    img = np.asarray(Image.open(path).convert("RGB"))
    assert img.shape[1] > 1.6 * img.shape[0]  # two panels side by side
    assert img.std() > 10  # not blank
    assert tradeplot.write_plot([_truth("a", [(16, 0.1, 0.1)])], str(tmp_path / "none.png")) is None
