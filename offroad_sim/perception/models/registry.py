"""Model registry: build a segmentation model by name."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from torch import nn

from offroad_sim.perception.models.deeplab import DeepLabV3Plus
from offroad_sim.perception.models.fcn import FCN
from offroad_sim.perception.models.psp_fcn import PSPFCN


def _baseline_fcn(
    num_classes: int, *, width: float = 1.0, up_channels: int | None = None, dropout: float = 0.5
) -> FCN:
    return FCN(num_classes, width=width, up_channels=up_channels, dropout=dropout)


def _attention_fcn(
    num_classes: int,
    *,
    width: float = 1.0,
    up_channels: int | None = None,
    dropout: float = 0.5,
    attention_channels: int | None = None,
) -> FCN:
    return FCN(
        num_classes,
        width=width,
        up_channels=up_channels,
        dropout=dropout,
        attention=True,
        attention_channels=attention_channels,
    )


def _psp_fcn(num_classes: int, *, width: float = 1.0) -> PSPFCN:
    return PSPFCN(num_classes, width=width)


def _deeplabv3plus_resnet18(
    num_classes: int,
    *,
    width: float = 1.0,
    aspp_channels: int | None = None,
    output_stride: int = 16,
    fine_channels: int = 0,
) -> DeepLabV3Plus:
    return DeepLabV3Plus(
        num_classes,
        width=width,
        aspp_channels=aspp_channels,
        output_stride=output_stride,
        fine_channels=fine_channels,
    )


_BUILDERS: dict[str, Callable[..., nn.Module]] = {
    "baseline_fcn": _baseline_fcn,
    "attention_fcn": _attention_fcn,
    "psp_fcn": _psp_fcn,
    "deeplabv3plus_resnet18": _deeplabv3plus_resnet18,
}

MODEL_NAMES: tuple[str, ...] = tuple(_BUILDERS)


def model_options(name: str) -> tuple[str, ...]:
    """Return the option names that :func:`build` accepts for model ``name``.

    Raises:
        ValueError: if ``name`` is not one of :data:`MODEL_NAMES`.
    """
    if name not in _BUILDERS:
        raise ValueError(f"unknown model {name!r}; allowed names: {', '.join(MODEL_NAMES)}")
    params = inspect.signature(_BUILDERS[name]).parameters.values()
    return tuple(p.name for p in params if p.kind is inspect.Parameter.KEYWORD_ONLY)


def build(name: str, num_classes: int, **options: Any) -> nn.Module:
    """Build segmentation model ``name`` with ``num_classes`` output classes.

    Every model maps ``N x 3 x H x W`` images to ``N x num_classes x H x W`` logits.

    Args:
        name: one of :data:`MODEL_NAMES`.
        num_classes: number of output classes.
        **options: model options, see :func:`model_options` (e.g. ``width`` for all models).

    Raises:
        ValueError: for an unknown name or option (the message lists the allowed ones) or a bad value.
    """
    allowed = model_options(name)
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise ValueError(
            f"unknown option(s) {', '.join(unknown)} for model {name!r}; allowed options: {', '.join(allowed)}"
        )
    return _BUILDERS[name](num_classes, **options)


def count_parameters(model: nn.Module) -> int:
    """Return the number of parameters of ``model``."""
    return sum(p.numel() for p in model.parameters())
