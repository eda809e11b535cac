"""Segmentation model zoo: the FCN paper's baseline, attention and PSP FCNs and DeepLabv3+ (ResNet18).

Build a model by name with :func:`build`; every model maps ``N x 3 x H x W`` images to
``N x num_classes x H x W`` logits.
"""

from __future__ import annotations

from offroad_sim.perception.models.registry import MODEL_NAMES, build, count_parameters, model_options

__all__ = ["MODEL_NAMES", "build", "count_parameters", "model_options"]
