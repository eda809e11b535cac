"""Building blocks shared by the segmentation models: channel scaling, cropping and initialisation."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def check_width(width: float) -> float:
    """Validate a channel-width multiplier and return it as a float.

    Raises:
        ValueError: if ``width`` is not a finite number > 0.
    """
    if (
        isinstance(width, bool)
        or not isinstance(width, (int, float))
        or not math.isfinite(width)
        or width <= 0
    ):
        raise ValueError(f"width must be a finite number > 0, got {width!r}")
    return float(width)


def check_positive_int(name: str, value: int) -> int:
    """Validate a positive integer option (a channel or class count) and return it.

    Raises:
        ValueError: if ``value`` is not an int >= 1.
    """
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be an int >= 1, got {value!r}")
    return value


def scaled(channels: int, width: float) -> int:
    """Scale a channel count by ``width``, rounding to the nearest integer and keeping at least 1."""
    return max(1, round(channels * width))


def center_crop(x: Tensor, size: tuple[int, int] | torch.Size) -> Tensor:
    """Crop the centre ``size = (h, w)`` of an ``N x C x H x W`` tensor (``h <= H``, ``w <= W``)."""
    h, w = int(size[0]), int(size[1])
    top = (x.shape[-2] - h) // 2
    left = (x.shape[-1] - w) // 2
    if top < 0 or left < 0:
        raise ValueError(f"cannot crop {tuple(x.shape[-2:])} to {(h, w)}")
    return x[..., top : top + h, left : left + w]


def fit_centered(x: Tensor, size: tuple[int, int] | torch.Size) -> Tensor:
    """Bring a map to ``size`` around its centre without resampling it.

    Dimensions larger than the target are centre-cropped; smaller ones are padded by replicating the border
    (the map keeps its pixel pitch, so pixels stay aligned with the input image).
    """
    h, w = int(size[0]), int(size[1])
    dh, dw = h - x.shape[-2], w - x.shape[-1]
    if dh > 0 or dw > 0:
        ph, pw = max(dh, 0), max(dw, 0)
        x = F.pad(x, (pw // 2, pw - pw // 2, ph // 2, ph - ph // 2), mode="replicate")
    return center_crop(x, (h, w))


def init_conv_(module: nn.Module) -> None:
    """He-normal initialisation for every (transposed) convolution in ``module``; zero biases."""
    for m in module.modules():
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
            # A transposed convolution's weight is (in, out, k, k): its true fan-in is PyTorch's "fan_out".
            mode = "fan_out" if isinstance(m, nn.ConvTranspose2d) else "fan_in"
            nn.init.kaiming_normal_(m.weight, mode=mode, nonlinearity="relu")
            if m.bias is not None:
                nn.init.zeros_(m.bias)


@torch.no_grad()
def init_bilinear_(conv: nn.ConvTranspose2d) -> None:
    """Initialise a square, channel-preserving transposed convolution as a bilinear up-sampler (FCN-style).

    The 1-D taps ``1 - |i - (k - 1) / 2| / stride`` are normalised per output phase (taps ``p, p + s, ...``)
    so a constant map stays constant; with stride 1 this is a centred (sub-pixel) identity.
    """
    c_in, c_out, k, _ = conv.weight.shape
    if c_in != c_out:
        raise ValueError("bilinear initialisation needs as many input as output channels")
    s = conv.stride[0]
    taps = (1.0 - (torch.arange(k, dtype=torch.float32) - (k - 1) / 2).abs() / s).clamp_min(0.0)
    for phase in range(s):
        taps[phase::s] /= taps[phase::s].sum()
    kernel = (taps[:, None] * taps[None, :]).to(conv.weight)
    eye = torch.eye(c_in, dtype=conv.weight.dtype, device=conv.weight.device)
    conv.weight.copy_(eye[:, :, None, None] * kernel)
    if conv.bias is not None:
        conv.bias.zero_()


def fold_conv_bn(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> None:
    """Folds ``bn`` (its running statistics and affine terms) into ``conv``, in place; ``bn`` is then redundant.

    ``conv(x)`` afterwards equals ``bn(conv(x))`` of before in eval mode (the result gets a bias).
    """
    with torch.no_grad():
        scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
        bias = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
        conv.weight.mul_(scale.view(-1, *([1] * (conv.weight.dim() - 1))))
        folded = (bias - bn.running_mean) * scale + bn.bias
        if conv.bias is None:
            conv.bias = nn.Parameter(folded)
        else:
            conv.bias.copy_(folded)


def fold_batch_norms(model: nn.Module) -> int:
    """Folds every batch norm that directly follows a convolution into it, for inference; returns the count.

    Pairs are the ``Conv2d, BatchNorm2d`` neighbours inside an ``nn.Sequential`` and those a module
    names in a ``conv_bn_pairs()`` method (attribute-name pairs, for blocks whose ``forward`` applies
    them in sequence). A folded batch norm becomes ``nn.Identity``. The model must be in eval mode, and
    must not be trained afterwards (the statistics are gone). Outputs are unchanged up to rounding.
    """
    if model.training:
        raise ValueError("fold_batch_norms: put the model in eval mode first")
    count = 0
    for module in list(model.modules()):
        if isinstance(module, nn.Sequential):
            names = list(module._modules)
            for a, b in zip(names, names[1:], strict=False):
                conv, bn = module._modules[a], module._modules[b]
                if isinstance(conv, nn.Conv2d) and isinstance(bn, nn.BatchNorm2d):
                    fold_conv_bn(conv, bn)
                    module._modules[b] = nn.Identity()
                    count += 1
        for conv_name, bn_name in getattr(module, "conv_bn_pairs", lambda: ())():
            conv, bn = getattr(module, conv_name), getattr(module, bn_name)
            if isinstance(bn, nn.BatchNorm2d):
                fold_conv_bn(conv, bn)
                setattr(module, bn_name, nn.Identity())
                count += 1
    return count
