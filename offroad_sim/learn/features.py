"""A stable-baselines3 features extractor for class-id images (label maps), never scaled as brightness.

SB3 treats a ``uint8`` image space as brightness: ``normalize_images=True`` divides it by 255, and its
CNNs read the ids 0..7 as grey levels. Label maps are categorical, so this extractor turns each
class id into a one-hot channel (``num_classes`` per stacked frame) and runs a small CNN; a
``confidence`` image (uint8, probability x 255) and a ``depth`` image (uint8 decimetres, 0 = invalid)
join the CNN's input as channels scaled to [0, 1] (depth: 25.5 m = 1);
any other ``Box`` keys of a ``Dict`` space (e.g. ``state``) are flattened and concatenated. Pass
:func:`policy_kwargs` to the policy: it also switches SB3's division off (``normalize_images=False``),
without which the ids would arrive as fractions of 1/255 and one-hot to class 0.

Image keys are channel-first after SB3's ``VecTransposeImage`` (or ``VecFrameStack``): (K, H, W)
with K stacked label maps; channel-last (H, W, K) with K <= 4 is accepted too.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from offroad_sim.classes import NUM_CLASSES

LABEL_KEY = "labels"
CONFIDENCE_KEY = "confidence"  # an optional (K, H, W) uint8 image of probabilities x 255
DEPTH_KEY = "depth"  # an optional (K, H, W) uint8 image of sensed depth [dm]
IMAGE_KEYS = (CONFIDENCE_KEY, DEPTH_KEY)  # extra images beside the labels, in this channel order


def _label_layout(space: gym.spaces.Box) -> tuple[int, int, int, bool]:
    """(frames, height, width, channel_first) of a label-map space."""
    if len(space.shape) != 3:
        raise ValueError(f"label maps must be 3-D (K, H, W) or (H, W, K), got shape {space.shape}")
    a, b, c = space.shape
    if c <= 4 and a > 4:  # (H, W, K)
        return c, a, b, False
    return a, b, c, True


class _LabelCNN(nn.Module):
    """One-hot class ids -> three strided convolutions -> flattened features."""

    def __init__(
        self, frames: int, height: int, width: int, num_classes: int, channels: int, extra_channels: int = 0
    ) -> None:
        super().__init__()
        self.num_classes = num_classes
        self.net = nn.Sequential(
            nn.Conv2d(frames * num_classes + extra_channels, channels, kernel_size=4, stride=4),
            nn.ReLU(),
            nn.Conv2d(channels, 2 * channels, kernel_size=3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(2 * channels, 2 * channels, kernel_size=3, stride=1, padding=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            probe = torch.zeros(1, frames * num_classes + extra_channels, height, width)
            self.out_dim = int(self.net(probe).shape[1])

    def forward(self, ids: torch.Tensor, extra: torch.Tensor | None = None) -> torch.Tensor:
        """``ids`` (B, K, H, W) class ids as floats; ``extra`` (B, E, H, W) float channels or None."""
        b, k, h, w = ids.shape
        # One-hot by comparison, straight to float32 (F.one_hot's int64 tensor is 2x the memory and
        # slower); the ids arrive as exact small integers (uint8 observations cast to float).
        classes = torch.arange(self.num_classes, dtype=ids.dtype, device=ids.device).view(1, 1, -1, 1, 1)
        onehot = (ids.unsqueeze(2) == classes).to(torch.float32).view(b, k * self.num_classes, h, w)
        return self.net(onehot if extra is None else torch.cat([onehot, extra], dim=1))


class ClassIdExtractor(BaseFeaturesExtractor):
    """Features of a label map (``Box``) or of a ``Dict`` with a ``labels`` key and vector keys.

    Args:
        observation_space: a label-map ``Box`` (values are class ids) or a ``Dict`` holding one.
        features_dim: size of the output features.
        num_classes: number of class ids (8 YCOR classes).
        channels: width of the first convolution.
    """

    def __init__(
        self,
        observation_space: gym.Space,
        features_dim: int = 128,
        num_classes: int = NUM_CLASSES,
        channels: int = 16,
    ) -> None:
        super().__init__(observation_space, features_dim)
        if isinstance(observation_space, gym.spaces.Dict):
            if LABEL_KEY not in observation_space.spaces:
                raise ValueError(
                    f"a Dict observation needs a {LABEL_KEY!r} key, got {list(observation_space)}"
                )
            label_space = observation_space[LABEL_KEY]
            self._images = [k for k in IMAGE_KEYS if k in observation_space.spaces]
            self._vector_keys = [
                k for k in observation_space.spaces if k != LABEL_KEY and k not in IMAGE_KEYS
            ]
            extra = sum(int(np.prod(observation_space[k].shape)) for k in self._vector_keys)
        else:
            label_space, self._vector_keys, extra, self._images = observation_space, [], 0, []
        frames, height, width, self._channel_first = _label_layout(label_space)
        extra_channels = 0
        for key in self._images:
            shape = observation_space[key].shape
            if len(shape) != 3 or tuple(shape[1:]) != (height, width):
                raise ValueError(f"{key!r} must be (E, {height}, {width}) like the labels, got {shape}")
            extra_channels += int(shape[0])
        self.cnn = _LabelCNN(frames, height, width, num_classes, channels, extra_channels)
        self.head = nn.Sequential(nn.Linear(self.cnn.out_dim + extra, features_dim), nn.ReLU())

    def forward(self, observations: Any) -> torch.Tensor:
        ids = observations[LABEL_KEY] if isinstance(observations, dict) else observations
        if not self._channel_first:
            ids = ids.permute(0, 3, 1, 2)
        images = [observations[k].float() / 255.0 for k in self._images]
        extra = torch.cat(images, dim=1) if images else None
        parts = [self.cnn(ids, extra)] + [observations[k].flatten(1).float() for k in self._vector_keys]
        return self.head(torch.cat(parts, dim=1))


def policy_kwargs(features_dim: int = 128, channels: int = 16, **extra: Any) -> dict[str, Any]:
    """``policy_kwargs`` for SB3 policies on label maps: the one-hot extractor, no /255 scaling."""
    return {
        "features_extractor_class": ClassIdExtractor,
        "features_extractor_kwargs": {"features_dim": features_dim, "channels": channels},
        "normalize_images": False,
        **extra,
    }
