import re
from pathlib import Path

import numpy as np
import pytest
import torch

from models.detector import NetConfig, SpinousNet, SpinousProcessDetector, load_weights, save_weights
from models.detector.decode import CELL_PX, decode, heatmap_targets
from models.detector.network import preprocess
from models.errors import SpecError, WeightsMismatch, WeightsNotFound


def test_forward_shape_and_offsets_in_unit_range() -> None:
    torch.manual_seed(0)
    net = SpinousNet().eval()
    with torch.no_grad():
        out = net(preprocess(torch.randint(0, 255, (2, 480, 640), dtype=torch.uint8)))
    assert out.shape == (2, 3, 30, 40)
    assert float(out[:, 1:].min()) >= 0.0 and float(out[:, 1:].max()) <= 1.0


@pytest.mark.parametrize(("col", "row"), [(319.5, 160.2), (3.0, 2.0), (600.75, 455.1), (123.4, 300.0)])
def test_targets_decode_back_to_the_sub_pixel_point(col: float, row: float) -> None:
    heat, offsets, cells, pos = heatmap_targets(np.array([True]), np.array([col]), np.array([row]), (30, 40))
    out = torch.zeros(1, 3, 30, 40)
    out[0, 0] = torch.logit(heat[0].clamp(1e-4, 1 - 1e-4))
    i, j = cells[0]
    out[0, 1:, i, j] = offsets[0]
    peak = decode(out)[0]
    assert peak.x_px == pytest.approx(col, abs=1e-4) and peak.y_px == pytest.approx(row, abs=1e-4)
    assert peak.confidence > 0.99
    assert bool(pos[0]) and float(heat[0].max()) == 1.0


def test_negative_frames_get_empty_targets() -> None:
    heat, _, _, pos = heatmap_targets(np.array([False]), np.array([np.nan]), np.array([np.nan]), (30, 40))
    assert float(heat.sum()) == 0.0 and not bool(pos[0])
    assert CELL_PX == 16


def test_weights_round_trip_and_mismatch_shows_both_shapes(tmp_path: Path) -> None:
    torch.manual_seed(1)
    net = SpinousNet()
    path = save_weights(tmp_path / "w.pt", net, 0.4, {"note": "test"})
    loaded = load_weights(path)
    assert loaded.threshold == 0.4 and loaded.meta["note"] == "test"
    for a, b in zip(net.state_dict().values(), loaded.net.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b)
    with pytest.raises(WeightsMismatch) as err:
        load_weights(path, NetConfig(stem=8))
    assert "stem.0.weight: file has (16, 1, 3, 3), network has (8, 1, 3, 3)" in str(err.value)


def test_missing_or_foreign_weights_are_refused(tmp_path: Path) -> None:
    with pytest.raises(WeightsNotFound):
        load_weights(tmp_path / "none.pt")
    torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
    with pytest.raises(WeightsMismatch, match=re.escape("expected 'sonospine.detector/1'")):
        load_weights(tmp_path / "other.pt")


def test_detector_rejects_frames_of_the_wrong_shape() -> None:
    detector = SpinousProcessDetector(SpinousNet(), threshold=0.5)
    with pytest.raises(SpecError, match=re.escape("(B, 480, 640)")):
        detector.detect(np.zeros((240, 320), dtype=np.uint8))
    d = detector.detect(np.zeros((480, 640), dtype=np.uint8))
    assert 0.0 <= d.confidence <= 1.0
    assert d.lateral_offset_mm == pytest.approx((d.x_px - 319.5) * 0.125)
