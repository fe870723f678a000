"""The detector's weights file (format ``sonospine.detector/1``): network widths, tensors, threshold, provenance.

Loading checks the file against the architecture tensor by tensor and refuses a mismatch with both shapes
shown. Files are read with ``torch.load(weights_only=True)``: plain tensors and JSON-like metadata only.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from models.detector.network import INPUT_HW, NetConfig, SpinousNet
from models.errors import WeightsMismatch, WeightsNotFound

WEIGHTS_FORMAT = "sonospine.detector/1"
DEFAULT_WEIGHTS = Path(__file__).resolve().parent / "weights" / "spinous_v1.pt"
# Trained on domain-randomised physics-world frames (MODEL_CARD.md, v2); not the default until the simulator's
# default model is switched to physics, which the closed-loop figures depend on.
PHYSICS_V2_WEIGHTS = DEFAULT_WEIGHTS.parent / "spinous_v2_physics.pt"


@dataclass(frozen=True)
class WeightsFile:
    net: SpinousNet
    threshold: float  # confidence above which a spinous process is reported present
    meta: dict[str, Any] = field(default_factory=dict)


def save_weights(path: Path, net: SpinousNet, threshold: float, meta: dict[str, Any]) -> Path:
    """Write ``net`` (its state dict in float32) with its widths, threshold and provenance."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().to(torch.float32).clone() for k, v in net.state_dict().items()}
    torch.save(
        {
            "format": WEIGHTS_FORMAT,
            "net_config": net.config.to_dict(),
            "input_hw": list(INPUT_HW),
            "threshold": float(threshold),
            "meta": meta,
            "state_dict": state,
        },
        path,
    )
    return path


def load_weights(path: Path, config: NetConfig | None = None) -> WeightsFile:
    """Read a weights file into a network of ``config`` (default: the widths the file records)."""
    path = Path(path)
    if not path.exists():
        raise WeightsNotFound(f"detector weights {path} do not exist (train them with `sonospine detector train`)")
    blob = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(blob, dict) or blob.get("format") != WEIGHTS_FORMAT:
        got = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise WeightsMismatch(f"{path}: format is {got!r}; expected {WEIGHTS_FORMAT!r}")
    if list(blob.get("input_hw", [])) != list(INPUT_HW):
        raise WeightsMismatch(
            f"{path}: input size {blob.get('input_hw')} does not match the network's {list(INPUT_HW)}"
        )
    net = SpinousNet(config or NetConfig.from_dict(blob["net_config"]))
    expected = net.state_dict()
    state = blob["state_dict"]
    problems = []
    for name in sorted(set(expected) | set(state)):
        if name not in state:
            problems.append(f"{name}: missing in file, network has {tuple(expected[name].shape)}")
        elif name not in expected:
            problems.append(f"{name}: file has {tuple(state[name].shape)}, network has no such tensor")
        elif tuple(state[name].shape) != tuple(expected[name].shape):
            problems.append(f"{name}: file has {tuple(state[name].shape)}, network has {tuple(expected[name].shape)}")
    if problems:
        shown = "; ".join(problems[:6]) + (f"; ... ({len(problems)} in all)" if len(problems) > 6 else "")
        raise WeightsMismatch(f"{path} does not fit the detector network: {shown}")
    net.load_state_dict(state)
    net.eval()
    return WeightsFile(net=net, threshold=float(blob["threshold"]), meta=dict(blob.get("meta", {})))
