"""PSP-FCN: the FCN paper's appendix variant with a pyramid max-pooling layer (its Table 2).

Table 2 is not self-consistent: ``conv3`` takes 512 channels although ``conv2`` gives 256, its spatial sizes
grow and shrink without matching paddings, the stride-1 ``up`` layers cannot undo ``conv1``'s 300 -> 227
reduction geometrically, and a 1 x 1 max pool is the identity, so a 5x concatenation would repeat a branch.
We keep its kernel sizes and channel counts and make it sound:

* ``conv1`` 7 x 7 stride 2 (96), ``conv2`` 7 x 7 (256), ``conv3`` 5 x 5 (256), ``conv4`` 5 x 5 (512),
  ``conv5`` 3 x 3 (1024), all "same"-padded with ReLU: the features sit at half resolution.
* ``spp``: max pools with kernels 1, 3, 5, 7, stride 1, same padding, concatenated: 4x channels, not the
  table's 5x (the 1 x 1 pool is the identity branch; a fifth block would duplicate it).
* ``up1`` 3 x 3 (256), ``up2`` 5 x 5 (96), ``up3`` 9 x 9 (64; the table's "61" read as 64): stride-1,
  same-padded transposed convolutions with ReLU; ``up4`` 8 x 8, stride 2, padding 3 to ``num_classes``
  logits at twice the feature resolution, cropped to the input size (odd sizes lose one pixel).

Any input of at least 2 x 2 works; even sizes are exact. All convolutions run at half the input resolution
with wide layers, so the model is heavy: use ``width`` (e.g. 0.125) on a CPU.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from offroad_sim.perception.models.layers import (
    center_crop,
    check_positive_int,
    check_width,
    init_conv_,
    scaled,
)


class PyramidMaxPool(nn.Module):
    """Stride-1, same-padded max pools with kernels 1, 3, ..., ``2 * levels - 1``, concatenated along channels.

    A ``(2r + 1)``-pool equals ``r`` chained 3 x 3 pools, which is how the pyramid is computed (in channels-last
    layout, several times faster on a CPU than large-kernel pools).
    """

    def __init__(self, levels: int = 4) -> None:
        super().__init__()
        self.levels = check_positive_int("levels", levels)

    def forward(self, x: Tensor) -> Tensor:
        """Return ``N x (levels * C) x H x W``: ``[x, pool3(x), pool5(x), ...]``."""
        maps = [x.contiguous(memory_format=torch.channels_last)]
        for _ in range(self.levels - 1):
            maps.append(F.max_pool2d(maps[-1], 3, stride=1, padding=1))
        return torch.cat(maps, dim=1)


class PSPFCN(nn.Module):
    """FCN with a pyramid max-pooling layer between its convolutions and its up layers.

    Input ``N x 3 x H x W`` (H, W >= 2, even sizes best); output logits ``N x num_classes x H x W``.

    Args:
        num_classes: number of output classes.
        width: multiplier for every hidden channel count (96, 256, 256, 512, 1024; 256, 96, 64).
    """

    def __init__(self, num_classes: int, width: float = 1.0) -> None:
        super().__init__()
        check_positive_int("num_classes", num_classes)
        width = check_width(width)
        c1, c2, c4, c5, u3 = (scaled(c, width) for c in (96, 256, 512, 1024, 64))
        self.conv1 = nn.Conv2d(3, c1, 7, stride=2, padding=3)
        self.conv2 = nn.Conv2d(c1, c2, 7, padding=3)
        self.conv3 = nn.Conv2d(c2, c2, 5, padding=2)
        self.conv4 = nn.Conv2d(c2, c4, 5, padding=2)
        self.conv5 = nn.Conv2d(c4, c5, 3, padding=1)
        self.spp = PyramidMaxPool(4)
        self.up1 = nn.ConvTranspose2d(4 * c5, c2, 3, padding=1)
        self.up2 = nn.ConvTranspose2d(c2, c1, 5, padding=2)
        self.up3 = nn.ConvTranspose2d(c1, u3, 9, padding=4)
        self.up4 = nn.ConvTranspose2d(u3, num_classes, 8, stride=2, padding=3)
        init_conv_(self)
        nn.init.normal_(self.up4.weight, std=0.01)  # small logits at first keep the narrow up3 alive

    def forward(self, x: Tensor) -> Tensor:
        """Return logits ``N x num_classes x H x W`` for an image batch ``N x 3 x H x W``."""
        y = x
        for conv in (self.conv1, self.conv2, self.conv3, self.conv4, self.conv5):
            y = F.relu(conv(y))
        y = self.spp(y)
        for up in (self.up1, self.up2, self.up3):
            y = F.relu(up(y))
        return center_crop(self.up4(y), x.shape[-2:])
