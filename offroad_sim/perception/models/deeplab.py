"""DeepLabv3+ (Chen et al., 2018) with a ResNet18 encoder, written from scratch (no pretrained weights).

* Encoder: ResNet18 (7 x 7 stem, max pool, BasicBlock layers [2, 2, 2, 2] of 64/128/256/512 channels).
  For output stride 16, ``layer4`` keeps stride 1 and uses dilation 2; for 8, ``layer3`` and ``layer4`` use
  dilations 2 and 4.
* ASPP on ``layer4``: a 1 x 1 branch, three 3 x 3 atrous branches (rates 6/12/18 at output stride 16, doubled
  at 8), an image-pooling branch, concatenation and a 1 x 1 projection with dropout 0.1.
* Decoder: ``layer1`` (stride 4) projected to 48 channels, concatenated with the bilinearly upsampled ASPP
  output, two 3 x 3 convolutions, a 1 x 1 classifier and a bilinear upsample to the input size.
* Optional fine refinement (``fine_channels > 0``, not in the paper): the stride-4 logits are upsampled
  to stride 2, concatenated with the stem's stride-2 features projected to ``fine_channels``, passed
  through two separable 3 x 3 convolutions and a 1 x 1 convolution whose output, upsampled to the
  input size, is *added* to the upsampled logits. That last convolution starts at zero, so a model
  with the refinement computes exactly what the same weights compute without it until training
  changes it, and a checkpoint without it fine-tunes into one with it. It sharpens class borders,
  where most errors of small and thin classes lie at 128 px, for about 4 % more multiply-adds
  (width 0.5, ``fine_channels=16``, 128 px).

As in the DeepLabv3+ paper, the 3 x 3 convolutions of ASPP and decoder are depthwise separable (depthwise +
BN + ReLU, pointwise + BN + ReLU): with 256 channels the whole model has about 12.3 M parameters, of which
11.2 M are ResNet18's (dense 3 x 3 convolutions there would add 4.3 M). The image-pooling branch has no batch
norm, so training with batch size 1 works.

Input ``N x 3 x H x W`` with H, W >= 32 (multiples of 16 are best); output logits at ``H x W``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from offroad_sim.perception.models.layers import check_positive_int, check_width, scaled


def conv_bn_relu(c_in: int, c_out: int, kernel: int = 1, groups: int = 1, dilation: int = 1) -> nn.Sequential:
    """Bias-free, same-padded convolution followed by batch norm and ReLU."""
    return nn.Sequential(
        nn.Conv2d(
            c_in,
            c_out,
            kernel,
            padding=dilation * (kernel // 2),
            dilation=dilation,
            groups=groups,
            bias=False,
        ),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


def separable_conv(c_in: int, c_out: int, dilation: int = 1) -> nn.Sequential:
    """Depthwise-separable 3 x 3 convolution (depthwise + BN + ReLU, pointwise + BN + ReLU)."""
    return nn.Sequential(
        conv_bn_relu(c_in, c_in, 3, groups=c_in, dilation=dilation), conv_bn_relu(c_in, c_out)
    )


class BasicBlock(nn.Module):
    """ResNet basic block: two 3 x 3 convolutions with batch norm and an identity or 1 x 1 shortcut."""

    def __init__(self, c_in: int, c_out: int, stride: int = 1, dilation: int = 1) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride=stride, padding=dilation, dilation=dilation, bias=False)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, padding=dilation, dilation=dilation, bias=False)
        self.bn2 = nn.BatchNorm2d(c_out)
        self.shortcut: nn.Module = nn.Identity()
        if stride != 1 or c_in != c_out:
            self.shortcut = nn.Sequential(
                nn.Conv2d(c_in, c_out, 1, stride=stride, bias=False), nn.BatchNorm2d(c_out)
            )

    def conv_bn_pairs(self) -> tuple[tuple[str, str], ...]:
        """Convolution and batch-norm attributes applied in sequence (for ``fold_batch_norms``)."""
        return (("conv1", "bn1"), ("conv2", "bn2"))

    def forward(self, x: Tensor) -> Tensor:
        """Return ``relu(bn2(conv2(relu(bn1(conv1(x))))) + shortcut(x))``."""
        y = F.relu(self.bn1(self.conv1(x)), inplace=True)
        return F.relu(self.bn2(self.conv2(y)) + self.shortcut(x), inplace=True)


class ResNet18Encoder(nn.Module):
    """ResNet18 without its classifier; returns the stride-4 ``layer1`` and the deepest ``layer4`` maps.

    Args:
        width: channel multiplier (64, 128, 256, 512 at 1.0).
        output_stride: 16 (``layer4`` dilated) or 8 (``layer3`` and ``layer4`` dilated).
    """

    def __init__(self, width: float = 1.0, output_stride: int = 16) -> None:
        super().__init__()
        c = [scaled(n, width) for n in (64, 128, 256, 512)]
        dilated = {16: (False, False, True), 8: (False, True, True)}[output_stride]
        self.stem = nn.Sequential(
            nn.Conv2d(3, c[0], 7, stride=2, padding=3, bias=False),
            nn.BatchNorm2d(c[0]),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(3, stride=2, padding=1),
        )
        self.layer1 = nn.Sequential(BasicBlock(c[0], c[0]), BasicBlock(c[0], c[0]))
        layers = []
        dilation = 1
        for c_in, c_out, dilate in zip(c[:-1], c[1:], dilated, strict=True):
            stride = 2
            if dilate:
                dilation, stride = dilation * 2, 1
            layers.append(
                nn.Sequential(
                    BasicBlock(c_in, c_out, stride, dilation), BasicBlock(c_out, c_out, 1, dilation)
                )
            )
        self.layer2, self.layer3, self.layer4 = layers
        self.low_channels, self.out_channels = c[0], c[3]

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """Return ``(layer1, layer4)`` features."""
        _, low, deep = self.features(x)
        return low, deep

    def features(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Return the stride-2 stem (before the max pool), ``layer1`` and ``layer4`` features."""
        fine = self.stem[:3](x)
        low = self.layer1(self.stem[3](fine))
        return fine, low, self.layer4(self.layer3(self.layer2(low)))


class ASPP(nn.Module):
    """Atrous spatial pyramid pooling: 1 x 1, three separable atrous 3 x 3 and an image-pooling branch."""

    def __init__(self, c_in: int, channels: int, rates: tuple[int, int, int]) -> None:
        super().__init__()
        self.branches = nn.ModuleList(
            [conv_bn_relu(c_in, channels), *(separable_conv(c_in, channels, r) for r in rates)]
        )
        self.image_pool = nn.Sequential(
            nn.AdaptiveAvgPool2d(1), nn.Conv2d(c_in, channels, 1), nn.ReLU(inplace=True)
        )
        self.project = nn.Sequential(conv_bn_relu(5 * channels, channels), nn.Dropout(0.1))

    def forward(self, x: Tensor) -> Tensor:
        """Return ``N x channels x h x w`` context features at the input's resolution."""
        pooled = self.image_pool(x).expand(-1, -1, *x.shape[-2:])
        return self.project(torch.cat([*(b(x) for b in self.branches), pooled], dim=1))


class DeepLabV3Plus(nn.Module):
    """DeepLabv3+ with a ResNet18 encoder (see the module docstring).

    Input ``N x 3 x H x W`` with H, W >= 32 (multiples of 16 best); output logits ``N x num_classes x H x W``.

    Args:
        num_classes: number of output classes.
        width: channel multiplier for the encoder, the 48-channel low-level projection and (by default) ASPP.
        aspp_channels: channels of ASPP and the decoder; default ``round(256 * width)``.
        output_stride: 16 (ASPP rates 6/12/18) or 8 (rates 12/24/36).
        fine_channels: channels of the stride-2 refinement (see the module docstring); 0: none.
    """

    def __init__(
        self,
        num_classes: int,
        width: float = 1.0,
        aspp_channels: int | None = None,
        output_stride: int = 16,
        fine_channels: int = 0,
    ) -> None:
        super().__init__()
        check_positive_int("num_classes", num_classes)
        width = check_width(width)
        if output_stride not in (8, 16):
            raise ValueError(f"output_stride must be 8 or 16, got {output_stride!r}")
        channels = check_positive_int(
            "aspp_channels", scaled(256, width) if aspp_channels is None else aspp_channels
        )
        rates = (6, 12, 18) if output_stride == 16 else (12, 24, 36)
        self.encoder = ResNet18Encoder(width, output_stride)
        self.aspp = ASPP(self.encoder.out_channels, channels, rates)
        low = scaled(48, width)
        self.low_project = conv_bn_relu(self.encoder.low_channels, low)
        self.decoder = nn.Sequential(
            separable_conv(channels + low, channels), separable_conv(channels, channels)
        )
        self.classifier = nn.Conv2d(channels, num_classes, 1)
        if isinstance(fine_channels, bool) or not isinstance(fine_channels, int) or fine_channels < 0:
            raise ValueError(f"fine_channels must be an integer >= 0, got {fine_channels!r}")
        self.fine_channels = fine_channels
        if fine_channels:
            self.fine_project = conv_bn_relu(self.encoder.low_channels, fine_channels)
            self.fine_refine = nn.Sequential(
                separable_conv(num_classes + fine_channels, 2 * fine_channels),
                separable_conv(2 * fine_channels, 2 * fine_channels),
                nn.Conv2d(2 * fine_channels, num_classes, 1),
            )
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
                if m.bias is not None:
                    nn.init.zeros_(m.bias)
        nn.init.normal_(self.classifier.weight, std=0.01)
        if fine_channels:
            nn.init.zeros_(self.fine_refine[-1].weight)  # starts as "no correction"
        # Residual branches start as identities (zero-init of each block's last batch norm).
        for m in self.modules():
            if isinstance(m, BasicBlock):
                nn.init.zeros_(m.bn2.weight)

    def forward(self, x: Tensor) -> Tensor:
        """Return logits ``N x num_classes x H x W`` for an image batch ``N x 3 x H x W``."""
        fine, low, deep = self.encoder.features(x)
        low = self.low_project(low)
        context = F.interpolate(self.aspp(deep), size=low.shape[-2:], mode="bilinear", align_corners=False)
        y = self.classifier(self.decoder(torch.cat([context, low], dim=1)))
        out = F.interpolate(y, size=x.shape[-2:], mode="bilinear", align_corners=False)
        if self.fine_channels:
            y2 = F.interpolate(y, size=fine.shape[-2:], mode="bilinear", align_corners=False)
            correction = self.fine_refine(torch.cat([y2, self.fine_project(fine)], dim=1))
            out = out + F.interpolate(correction, size=x.shape[-2:], mode="bilinear", align_corners=False)
        return out
