"""The spinous-process heatmap network: a small ResNet-style encoder with an upsampling head.

Input: (B, 1, 120, 160) — the 640 × 480 frame averaged over 4 × 4 pixel blocks (0.5 mm pixels), scaled to
``(x / 255 - 0.5) / 0.25``. Encoder: a stride-2 stem and four residual stages (basic blocks, strides 2, 2, 2
and a dilated stage for context) down to 8 × 10. Head: two upsampling steps with skip connections back to
30 × 40 (stride 4 in the input, 2 mm cells in the frame). Output (B, 3, 30, 40): channel 0 the heatmap logit
(peak = spinous-process tip), channels 1–2 the sub-cell offset (x, y) in [0, 1) of the tip inside its cell,
as in CenterNet (Zhou et al., *Objects as Points*, 2019); the paper's network (Victorova et al. 2021) is
likewise a ResNet-based fully convolutional heatmap regressor.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn
from torch.nn import functional as fn

INPUT_HW = (120, 160)
OUTPUT_STRIDE = 4  # in input pixels; 16 pixels of the 640 × 480 frame
FRAME_BLOCK = 4  # frame pixels averaged into one input pixel


@dataclass(frozen=True)
class NetConfig:
    """Widths of the network (the weights file records these; a mismatch is refused on load)."""

    stem: int = 16
    widths: tuple[int, int, int] = (24, 48, 64)
    head: tuple[int, int] = (48, 24)

    def to_dict(self) -> dict[str, object]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict[str, object]) -> NetConfig:
        return cls(
            stem=int(d["stem"]),  # type: ignore[call-overload]
            widths=tuple(d["widths"]),  # type: ignore[arg-type]
            head=tuple(d["head"]),  # type: ignore[arg-type]
        )


class BasicBlock(nn.Module):
    """Two 3 × 3 convolutions with batch norm and an identity (or 1 × 1 projection) shortcut (He et al. 2016)."""

    def __init__(self, c_in: int, c_out: int, stride: int = 1, dilation: int = 1) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, padding=dilation, dilation=dilation, bias=False)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, padding=dilation, dilation=dilation, bias=False)
        self.bn2 = nn.BatchNorm2d(c_out)
        self.shortcut: nn.Module = nn.Identity()
        if stride != 1 or c_in != c_out:
            self.shortcut = nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride, bias=False), nn.BatchNorm2d(c_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = fn.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return fn.relu(y + self.shortcut(x))


def _conv_bn_relu(c_in: int, c_out: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True)
    )


class SpinousNet(nn.Module):
    """(B, 1, 120, 160) normalised image -> (B, 3, 30, 40): heatmap logit, offset x, offset y."""

    def __init__(self, config: NetConfig | None = None) -> None:
        super().__init__()
        self.config = config or NetConfig()
        c = self.config
        w1, w2, w3 = c.widths
        self.stem = _conv_bn_relu(1, c.stem, stride=2)  # 60 × 80
        self.layer1 = BasicBlock(c.stem, w1, stride=2)  # 30 × 40
        self.layer2 = BasicBlock(w1, w2, stride=2)  # 15 × 20
        self.layer3 = BasicBlock(w2, w3, stride=2)  # 8 × 10
        self.layer4 = BasicBlock(w3, w3, dilation=2)  # 8 × 10, wider context
        self.up2 = _conv_bn_relu(w3 + w2, c.head[0])
        self.up1 = _conv_bn_relu(c.head[0] + w1, c.head[1])
        self.out = nn.Conv2d(c.head[1], 3, 1)
        bias = self.out.bias
        assert bias is not None
        with torch.no_grad():
            bias.zero_()
            bias[0] = -4.0  # start from "nothing here" so the focal loss is stable

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        s1 = self.layer1(self.stem(x))
        s2 = self.layer2(s1)
        s4 = self.layer4(self.layer3(s2))
        y = fn.interpolate(s4, size=s2.shape[-2:], mode="bilinear", align_corners=False)
        y = self.up2(torch.cat([y, s2], dim=1))
        y = fn.interpolate(y, size=s1.shape[-2:], mode="bilinear", align_corners=False)
        y = self.up1(torch.cat([y, s1], dim=1))
        out = self.out(y)
        return torch.cat([out[:, :1], torch.sigmoid(out[:, 1:])], dim=1)


def preprocess(frames_u8: torch.Tensor) -> torch.Tensor:
    """(B, 480, 640) uint8 frames -> (B, 1, 120, 160) network input (4 × 4 block means, normalised)."""
    x = frames_u8.to(torch.float32).unsqueeze(1)
    x = fn.avg_pool2d(x, FRAME_BLOCK)
    return normalise_small(x)


def normalise_small(x_small: torch.Tensor) -> torch.Tensor:
    """Block-averaged images in 0–255 -> network scale."""
    return (x_small / 255.0 - 0.5) / 0.25
