"""The coronal image as a picture: square pixels, a physical scale bar, orientation marks, saved as PNG.

Display convention (stated on the image): **posterior view** by default, i.e. as seen from behind the patient,
the way the probe saw the back and the way scoliosis radiographs are usually read: cranial at the top, the
patient's right on the image's right (``view="anterior"`` mirrors it to the radiological AP convention). Pixels are
square: one coronal pixel (the voxel spacing) is drawn as ``scale × scale`` image pixels, and the PNG's pHYs chunk
records the resulting spacing. Marks are burned into a black margin around the image: ``R``/``L`` on the sides,
``cranial``/``caudal`` at top and bottom, and a scale bar of ``scale_bar_mm``.

``Overlay`` draws measurements on top (the spinous-process line and tips, the end vertebrae's endplate lines and
the angles) for the annotated copy; ``coronal.png`` itself carries only the orientation marks and the scale bar.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from models.reconstruction.coronal import CoronalImage


@dataclass(frozen=True)
class RenderConfig:
    view: Literal["posterior", "anterior"] = "posterior"
    scale: int = 2  # image pixels per coronal pixel
    margin_px: int = 44
    scale_bar_mm: float = 50.0
    crop_margin_mm: float = 5.0

    def __post_init__(self) -> None:
        if self.view not in ("posterior", "anterior"):
            raise ValueError(f"view={self.view!r}; allowed: 'posterior', 'anterior'")
        if not 1 <= self.scale <= 8:
            raise ValueError(f"scale={self.scale}; allowed 1–8")


@dataclass(frozen=True)
class EndplateMark:
    """A line across a vertebra at its endplate tilt: centre (x, y) [mm, P], tilt [deg], half length [mm]."""

    x_mm: float
    y_mm: float
    tilt_deg: float
    half_length_mm: float = 30.0


@dataclass(frozen=True)
class Overlay:
    spinous_xy_mm: np.ndarray | None = None  # (K, 2) the spinous-process line
    tips_xy_mm: np.ndarray | None = None  # (T, 2)
    endplates: Sequence[EndplateMark] = ()
    labels: Sequence[tuple[float, float, str]] = ()  # (x, y) [mm, P], short text drawn there
    legend: Sequence[str] = ()  # lines under the image
    colours: tuple[str, ...] = field(default=("#ffcc00", "#33ccff", "#ff5555", "#66ff66"))


@dataclass(frozen=True)
class RenderedImage:
    image: Image.Image
    pixel_spacing_mm: float  # of the PNG (square)
    view: str

    def save(self, path: Path) -> Path:
        dpi = 25.4 / self.pixel_spacing_mm
        self.image.save(path, format="PNG", dpi=(dpi, dpi))
        return Path(path)


def _font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    return ImageFont.load_default(size=size)


class _Frame:
    """Maps patient-frame (x, y) [mm] to pixel (column, row) of the rendered picture."""

    def __init__(self, coronal: CoronalImage, config: RenderConfig) -> None:
        s = coronal.spacing_mm
        rows = np.flatnonzero(coronal.support.any(axis=1))
        cols = np.flatnonzero(coronal.support.any(axis=0))
        if rows.size == 0:
            rows, cols = np.arange(coronal.pixels.shape[0]), np.arange(coronal.pixels.shape[1])
        pad = round(config.crop_margin_mm / s)
        self.r0, self.r1 = max(rows[0] - pad, 0), min(rows[-1] + pad + 1, coronal.pixels.shape[0])
        self.c0, self.c1 = max(cols[0] - pad, 0), min(cols[-1] + pad + 1, coronal.pixels.shape[1])
        self.s, self.k = s, config.scale
        self.m_x = self.m_y = config.margin_px  # where the image body starts on the canvas (set when drawing)
        self.anterior = config.view == "anterior"
        self.x0, self.y0 = coronal.origin_mm

    def crop(self, pixels: np.ndarray) -> np.ndarray:
        part = pixels[self.r0 : self.r1, self.c0 : self.c1][::-1]  # cranial at the top
        return part[:, ::-1] if self.anterior else part

    def to_px(self, x_mm: np.ndarray | float, y_mm: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        ix = (np.asarray(x_mm) - self.x0) / self.s - self.c0
        iy = (np.asarray(y_mm) - self.y0) / self.s - self.r0
        col = (self.c1 - self.c0 - 1 - ix) if self.anterior else ix
        row = self.r1 - self.r0 - 1 - iy
        return self.m_x + (col + 0.5) * self.k, self.m_y + (row + 0.5) * self.k


def render_coronal(
    coronal: CoronalImage, config: RenderConfig | None = None, overlay: Overlay | None = None
) -> RenderedImage:
    """The picture of ``coronal`` with marks (and ``overlay`` if given: then in colour, with a legend below)."""
    cfg = config or RenderConfig()
    frame = _Frame(coronal, cfg)
    body = frame.crop(coronal.pixels)
    body = np.repeat(np.repeat(body, cfg.scale, axis=0), cfg.scale, axis=1)
    h, w = body.shape
    m = cfg.margin_px
    line_h = max(16, m // 2)
    legend = list(overlay.legend) if overlay is not None else []
    bottom = 2 * m + line_h * len(legend)
    canvas = np.zeros((h + m + bottom, max(w + 2 * m, 320)), dtype=np.uint8)
    left_x = (canvas.shape[1] - w) // 2  # narrow images are centred on a canvas wide enough for the marks
    canvas[m : m + h, left_x : left_x + w] = body
    frame.m_x, frame.m_y = left_x, m
    image = Image.fromarray(canvas, mode="L")
    if overlay is not None:
        image = image.convert("RGB")
    draw = ImageDraw.Draw(image)
    white = 255 if overlay is None else (255, 255, 255)
    font = _font(max(12, m // 3))
    big = _font(max(14, m // 2))
    left, right = ("R", "L") if cfg.view == "anterior" else ("L", "R")
    draw.text((left_x - m // 2, m + h // 2), left, fill=white, font=big, anchor="mm")
    draw.text((left_x + w + m // 2, m + h // 2), right, fill=white, font=big, anchor="mm")
    draw.text((left_x + w // 2, m // 2), "cranial", fill=white, font=font, anchor="mm")
    draw.text((left_x + w // 2, m + h + m // 3), "caudal", fill=white, font=font, anchor="mm")
    view_text = "posterior view" if cfg.view == "posterior" else "anterior view"
    draw.text((canvas.shape[1] - 8, m // 2), view_text, fill=white, font=_font(max(10, m // 4)), anchor="rm")
    bar_px = cfg.scale_bar_mm / coronal.spacing_mm * cfg.scale
    y_bar = m + h + m
    x_bar = 8
    draw.line([(x_bar, y_bar), (x_bar + bar_px, y_bar)], fill=white, width=3)
    for x in (x_bar, x_bar + bar_px):
        draw.line([(x, y_bar - 5), (x, y_bar + 5)], fill=white, width=2)
    draw.text((x_bar + bar_px + 6, y_bar), f"{cfg.scale_bar_mm:g} mm", fill=white, font=font, anchor="lm")
    if overlay is not None:
        _draw_overlay(draw, frame, overlay, font)
        for i, text in enumerate(legend):
            draw.text((8, y_bar + m // 2 + i * line_h), text, fill=overlay.colours[3], font=font, anchor="lm")
    return RenderedImage(image, coronal.spacing_mm / cfg.scale, cfg.view)


def _draw_overlay(
    draw: ImageDraw.ImageDraw, frame: _Frame, overlay: Overlay, font: ImageFont.FreeTypeFont | ImageFont.ImageFont
) -> None:
    line_c, tip_c, end_c, text_c = overlay.colours
    if overlay.spinous_xy_mm is not None and len(overlay.spinous_xy_mm) > 1:
        cols, rows = frame.to_px(overlay.spinous_xy_mm[:, 0], overlay.spinous_xy_mm[:, 1])
        draw.line(list(zip(cols.tolist(), rows.tolist(), strict=True)), fill=line_c, width=2)
    if overlay.tips_xy_mm is not None:
        cols, rows = frame.to_px(overlay.tips_xy_mm[:, 0], overlay.tips_xy_mm[:, 1])
        for c, r in zip(cols, rows, strict=True):
            draw.ellipse([c - 3, r - 3, c + 3, r + 3], outline=tip_c, width=2)
    for mark in overlay.endplates:
        a = np.radians(mark.tilt_deg)
        dx, dy = mark.half_length_mm * np.cos(a), mark.half_length_mm * np.sin(a)
        cols, rows = frame.to_px(np.array([mark.x_mm - dx, mark.x_mm + dx]), np.array([mark.y_mm - dy, mark.y_mm + dy]))
        draw.line([(cols[0], rows[0]), (cols[1], rows[1])], fill=end_c, width=3)
    for x, y, text in overlay.labels:
        c, r = frame.to_px(x, y)
        draw.text((float(c), float(r)), text, fill=text_c, font=font, anchor="lm", stroke_width=2, stroke_fill="black")
