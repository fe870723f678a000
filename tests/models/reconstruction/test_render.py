from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from models.reconstruction.coronal import CoronalConfig, CoronalImage
from models.reconstruction.render import EndplateMark, Overlay, RenderConfig, render_coronal


def _coronal_with_a_blob_right_and_cranial() -> CoronalImage:
    """200 × 120 pixels at 0.5 mm: support everywhere, one bright blob at x = +20 mm (patient's right), y = 80 mm."""
    ny, nx = 200, 120
    pixels = np.full((ny, nx), 60, np.uint8)
    origin = (-30.0, 0.0)
    iy, ix = round((80.0 - origin[1]) / 0.5), round((20.0 - origin[0]) / 0.5)
    pixels[iy - 3 : iy + 4, ix - 3 : ix + 4] = 250
    return CoronalImage(
        pixels,
        np.ones((ny, nx), bool),
        np.zeros((ny, nx), np.float32),
        np.zeros((ny, nx), np.float32),
        origin,
        0.5,
        CoronalConfig(),
    )


def _blob_position(image: Image.Image) -> tuple[float, float]:
    a = np.asarray(image.convert("L"), dtype=float)
    rows, cols = np.nonzero(a == 250)
    return float(cols.mean()) / a.shape[1], float(rows.mean()) / a.shape[0]


def test_posterior_view_has_the_patients_right_on_the_right_and_cranial_at_the_top(tmp_path: Path) -> None:
    coronal = _coronal_with_a_blob_right_and_cranial()
    posterior = render_coronal(coronal, RenderConfig(view="posterior", margin_px=20))
    anterior = render_coronal(coronal, RenderConfig(view="anterior", margin_px=20))
    (x_post, y_post), (x_ant, y_ant) = _blob_position(posterior.image), _blob_position(anterior.image)
    assert x_post > 0.5 > x_ant  # x = +20 mm of [-30, 30): right of centre seen from behind, left from the front
    assert y_post < 0.5 and y_ant < 0.5  # y = 80 of [0, 100): upper half


def test_pixels_are_square_and_the_png_says_how_big(tmp_path: Path) -> None:
    coronal = _coronal_with_a_blob_right_and_cranial()
    picture = render_coronal(coronal, RenderConfig(scale=3, margin_px=30))
    assert picture.pixel_spacing_mm == pytest.approx(0.5 / 3)
    path = picture.save(tmp_path / "coronal.png")
    with Image.open(path) as png:
        assert png.mode == "L"
        dpi = png.info["dpi"]
        assert dpi[0] == pytest.approx(dpi[1]) and 25.4 / dpi[0] == pytest.approx(0.5 / 3, rel=1e-3)
        body = np.asarray(png)[30 : 30 + 200 * 3]  # the image body: 200 rows of 0.5 mm, 3 px each
        assert body.shape[0] == 600


def test_scale_bar_has_its_physical_length() -> None:
    coronal = _coronal_with_a_blob_right_and_cranial()
    cfg = RenderConfig(scale=2, margin_px=40, scale_bar_mm=50.0)
    a = np.asarray(render_coronal(coronal, cfg).image)
    bar_row = 40 + 200 * 2 + 40  # margin + body + one margin below
    lit = a[bar_row] == 255
    starts = np.flatnonzero(np.diff(np.concatenate([[0], lit.astype(int)])) == 1)
    ends = np.flatnonzero(np.diff(np.concatenate([lit.astype(int), [0]])) == -1)
    longest = int(np.max(ends - starts + 1))  # the bar; its label's strokes are short
    assert longest == pytest.approx(50.0 / 0.5 * 2, abs=3)


def test_overlay_draws_in_colour_with_a_legend() -> None:
    coronal = _coronal_with_a_blob_right_and_cranial()
    overlay = Overlay(
        spinous_xy_mm=np.array([[0.0, 10.0], [2.0, 90.0]]),
        tips_xy_mm=np.array([[1.0, 50.0]]),
        endplates=[EndplateMark(0.0, 50.0, 10.0, 20.0)],
        labels=[(10.0, 50.0, "1")],
        legend=["1: T5-T12, convex right: Cobb 30.0 deg, SPA 23.5 deg"],
    )
    picture = render_coronal(coronal, RenderConfig(), overlay)
    assert picture.image.mode == "RGB"
    plain = render_coronal(coronal, RenderConfig())
    assert picture.image.size[1] > plain.image.size[1]  # the legend line


def test_bad_render_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="allowed: 'posterior', 'anterior'"):
        RenderConfig(view="lateral")  # type: ignore[arg-type]
