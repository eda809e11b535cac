"""Baseline FCN (Table 1 of the FCN traversability paper) and its attention-gated variant.

Layer names follow Table 1. At a 300 x 300 input and ``width=1.0`` the maps have exactly Table 1's shapes
(the upsampler has ``up_channels`` channels instead of the table's 8 and ``num_classes`` class maps instead
of its 6). Where the table's kernel sizes cannot produce its shapes, we keep the shapes:

* ``conv1``: 7 x 7, stride 2, padding 80. A stride-1 7 x 7 convolution cannot map 300 to 227 for any padding
  or dilation (the output size would be even); stride 2 needs a large FCN-style padding (Long et al. pad
  conv1 by 100), which the crops later remove. With it the whole net is pixel-aligned: conv1 has a pitch of
  2 input pixels and ``conv6`` doubles the resolution back.
* ``pool1`` 3 x 3 / 3, ``pool2`` 2 x 2 / 2, ``pool5`` 3 x 3 / 3, floor rounding.
* ``conv2``: 5 x 5 without padding (the table's "2" cannot take 75 to 71 without a dilation of 4).
* ``conv3``-``conv5``: 3 x 3, padding 1. ``conv_fc6``: 6 x 6, padding 2 (11 -> 10). ``conv_fc7``: 1 x 1.
  Both are followed by a ReLU and dropout.
* ``score_fc7``: a 1 x 1 projection of ``conv_fc7`` to the upsampler's channels, missing from the table
  (``up1`` takes 8 channels while ``conv_fc7`` gives 4096).
* ``nin_*`` layers are 1 x 1 convolutions (the table lists "8" as the kernel of ``nin_pool1``: that is its
  channel count). Crops are centre crops to the size of the upsampler map they are added to.
* ``up1``, ``up2``: 4 x 4, stride 2, padding 1 (x2). ``up3``: 5 x 5, stride 3, padding 1 (x3).
  ``conv6``: 2 x 2, stride 2 (x2). ``conv7``: 16 x 16, stride 1, dilation 4, which adds 30 pixels on each
  side (240 -> 300); all five are transposed convolutions initialised as bilinear up-samplers (for
  ``conv7``, a centred identity). ``conv7`` is evaluated only over the window that is kept (see below).

The deepest fusion adds ``up1`` (``conv_fc7`` has a pitch of 36 input pixels, so ``up1`` one of 18) to the
crop of ``conv5`` (pitch 12); this mismatch is Table 1's and is kept. Because of it the upsampler covers a
window of about ``2/3 H + 60`` pixels: up to about 324 pixels per side the output is at least as large as
the input and is centre-cropped to it (aligned to within 1.5 pixels); beyond that the window is smaller than
the image and the output is padded by replicating its border. Any input of at least 1 x 1 runs (thanks to the
padding); use at least 32 x 32 and at most 324 x 324 for meaningful, aligned predictions.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from offroad_sim.perception.models.layers import (
    center_crop,
    check_positive_int,
    check_width,
    fit_centered,
    init_bilinear_,
    init_conv_,
    scaled,
)


def _centered_conv_transpose(
    conv: nn.ConvTranspose2d, x: Tensor, size: tuple[int, int] | torch.Size
) -> Tensor:
    """``center_crop(conv(x), size)`` for a stride-1, unpadded transposed convolution, computed directly.

    The transposed convolution is evaluated as a correlation with the flipped kernel over just the kept
    window, which skips the pixels a crop would throw away (about 60 % of ``conv7`` at a 128 x 128 input).
    Dimensions where the full output is smaller than ``size`` come back at full size.
    """
    pads: list[int] = []
    for n, target, k, d in zip(
        x.shape[:-3:-1], tuple(size)[::-1], conv.kernel_size[::-1], conv.dilation[::-1], strict=True
    ):
        extra = d * (k - 1)
        kept = min(int(target), n + extra)
        start = (n + extra - kept) // 2
        pads += [extra - start, kept - n + start]
    weight = conv.weight.transpose(0, 1).flip(-1, -2)
    return F.conv2d(F.pad(x, pads), weight, conv.bias, dilation=conv.dilation)


class AttentionGate(nn.Module):
    """Additive attention gate (Oktay et al., 2018, "Attention U-Net").

    ``alpha = sigmoid(psi(relu(W_x x + W_g g)))`` on the gating signal's grid (``W_x x`` is resampled there
    bilinearly when the sizes differ), then resampled bilinearly to the skip's size and multiplied into it.

    Args:
        x_channels: channels of the skip map ``x``.
        g_channels: channels of the gating signal ``g``.
        inter_channels: channels of the intermediate map.
    """

    def __init__(self, x_channels: int, g_channels: int, inter_channels: int) -> None:
        super().__init__()
        self.w_x = nn.Conv2d(x_channels, inter_channels, 1, bias=False)
        self.w_g = nn.Conv2d(g_channels, inter_channels, 1)
        self.psi = nn.Conv2d(inter_channels, 1, 1)

    def forward(self, x: Tensor, g: Tensor) -> tuple[Tensor, Tensor]:
        """Gate ``x`` by ``g``.

        Returns:
            ``(x * alpha, alpha)`` with ``alpha`` of shape ``N x 1 x H_x x W_x`` in ``[0, 1]``.
        """
        theta = self.w_x(x)
        if theta.shape[-2:] != g.shape[-2:]:
            theta = F.interpolate(theta, size=g.shape[-2:], mode="bilinear", align_corners=False)
        alpha = self.psi(F.relu(theta + self.w_g(g))).sigmoid()
        if alpha.shape[-2:] != x.shape[-2:]:
            alpha = F.interpolate(alpha, size=x.shape[-2:], mode="bilinear", align_corners=False)
        return x * alpha, alpha


class FCN(nn.Module):
    """Baseline FCN of Table 1, optionally with attention gates before its three fusion layers.

    Input ``N x 3 x H x W``; output logits ``N x num_classes x H x W``. See the module docstring for the
    layer choices and the input-size constraint (32 <= H, W <= 324 for aligned output; 300 reproduces
    Table 1).

    Args:
        num_classes: number of output classes.
        width: multiplier for the downsampler's channel counts (96, 256, 512, 4096); e.g. 0.125 for real
            time. The upsampler is not scaled.
        up_channels: upsampler channels (Table 1: 8); default ``max(8, num_classes)``.
        dropout: dropout probability after ``conv_fc6`` and ``conv_fc7``.
        attention: add an :class:`AttentionGate` before each fusion (the "attention FCN").
        attention_channels: intermediate channels of the gates; default ``max(1, up_channels // 2)``.
    """

    def __init__(
        self,
        num_classes: int,
        width: float = 1.0,
        up_channels: int | None = None,
        dropout: float = 0.5,
        attention: bool = False,
        attention_channels: int | None = None,
    ) -> None:
        super().__init__()
        check_positive_int("num_classes", num_classes)
        width = check_width(width)
        up = check_positive_int("up_channels", max(8, num_classes) if up_channels is None else up_channels)
        if not 0.0 <= dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {dropout!r}")
        c1, c2, c3, c6 = (scaled(c, width) for c in (96, 256, 512, 4096))

        self.conv1 = nn.Conv2d(3, c1, 7, stride=2, padding=80)
        self.pool1 = nn.MaxPool2d(3, 3)
        self.conv2 = nn.Conv2d(c1, c2, 5)
        self.pool2 = nn.MaxPool2d(2, 2)
        self.conv3 = nn.Conv2d(c2, c3, 3, padding=1)
        self.conv4 = nn.Conv2d(c3, c3, 3, padding=1)
        self.conv5 = nn.Conv2d(c3, c3, 3, padding=1)
        self.pool5 = nn.MaxPool2d(3, 3)
        self.conv_fc6 = nn.Conv2d(c3, c6, 6, padding=2)
        self.conv_fc7 = nn.Conv2d(c6, c6, 1)
        self.dropout = nn.Dropout(dropout)
        self.score_fc7 = nn.Conv2d(c6, up, 1)
        self.nin_conv5 = nn.Conv2d(c3, up, 1)
        self.nin_pool1 = nn.Conv2d(c1, up, 1)
        self.nin_conv1 = nn.Conv2d(c1, up, 1)
        self.up1 = nn.ConvTranspose2d(up, up, 4, stride=2, padding=1)
        self.up2 = nn.ConvTranspose2d(up, up, 4, stride=2, padding=1)
        self.up3 = nn.ConvTranspose2d(up, up, 5, stride=3, padding=1)
        self.nin6 = nn.Conv2d(up, num_classes, 1)
        self.conv6 = nn.ConvTranspose2d(num_classes, num_classes, 2, stride=2)
        self.conv7 = nn.ConvTranspose2d(num_classes, num_classes, 16, dilation=4)
        self.gates: nn.ModuleList | None = None
        if attention:
            inter = check_positive_int(
                "attention_channels", max(1, up // 2) if attention_channels is None else attention_channels
            )
            self.gates = nn.ModuleList(AttentionGate(up, up, inter) for _ in range(3))

        init_conv_(self)
        # FCN-style: the skip and score projections start at zero, the linear classifier at unit gain.
        for conv in (self.score_fc7, self.nin_conv5, self.nin_pool1, self.nin_conv1):
            nn.init.zeros_(conv.weight)
        nn.init.kaiming_normal_(self.nin6.weight, nonlinearity="linear")
        for conv in (self.up1, self.up2, self.up3, self.conv6, self.conv7):
            init_bilinear_(conv)

    def forward(self, x: Tensor) -> Tensor:
        """Return logits ``N x num_classes x H x W`` for an image batch ``N x 3 x H x W``."""
        return self.trace(x)["out"]

    def trace(self, x: Tensor) -> dict[str, Tensor]:
        """Run the network and return every named intermediate map (Table 1 names) and ``out``.

        Fusion outputs are ``fuse1``-``fuse3``; with attention the gates' coefficients are ``alpha1``-``alpha3``.
        """
        t: dict[str, Tensor] = {}
        t["conv1"] = F.relu(self.conv1(x))
        t["pool1"] = self.pool1(t["conv1"])
        t["conv2"] = F.relu(self.conv2(t["pool1"]))
        t["pool2"] = self.pool2(t["conv2"])
        t["conv3"] = F.relu(self.conv3(t["pool2"]))
        t["conv4"] = F.relu(self.conv4(t["conv3"]))
        t["conv5"] = F.relu(self.conv5(t["conv4"]))
        t["pool5"] = self.pool5(t["conv5"])
        t["conv_fc6"] = self.dropout(F.relu(self.conv_fc6(t["pool5"])))
        t["conv_fc7"] = self.dropout(F.relu(self.conv_fc7(t["conv_fc6"])))
        t["score_fc7"] = self.score_fc7(t["conv_fc7"])

        t["up1"] = self.up1(t["score_fc7"])
        t["crop_conv5"] = center_crop(t["conv5"], t["up1"].shape[-2:])
        t["nin_crop_conv5"] = self.nin_conv5(t["crop_conv5"])
        t["fuse1"] = self._fuse(1, t["nin_crop_conv5"], t["up1"], t)

        t["up2"] = self.up2(t["fuse1"])
        t["nin_pool1"] = self.nin_pool1(t["pool1"])
        t["crop_nin_pool1"] = center_crop(t["nin_pool1"], t["up2"].shape[-2:])
        t["fuse2"] = self._fuse(2, t["crop_nin_pool1"], t["up2"], t)

        t["up3"] = self.up3(t["fuse2"])
        t["nin_conv1"] = self.nin_conv1(t["conv1"])
        t["crop_nin_conv1"] = center_crop(t["nin_conv1"], t["up3"].shape[-2:])
        t["fuse3"] = self._fuse(3, t["crop_nin_conv1"], t["up3"], t)

        t["nin6"] = self.nin6(t["fuse3"])
        t["conv6"] = self.conv6(t["nin6"])
        t["conv7"] = _centered_conv_transpose(self.conv7, t["conv6"], x.shape[-2:])
        t["out"] = fit_centered(t["conv7"], x.shape[-2:])
        return t

    def _fuse(self, index: int, skip: Tensor, up: Tensor, t: dict[str, Tensor]) -> Tensor:
        """Fusion layer ``skip + up``, gating ``skip`` by ``up`` first when the model has attention."""
        if self.gates is not None:
            skip, t[f"alpha{index}"] = self.gates[index - 1](skip, up)
        return skip + up
