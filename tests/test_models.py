"""Tests of the segmentation model zoo (CPU, small widths)."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from offroad_sim.perception.models import MODEL_NAMES, build, count_parameters, model_options
from offroad_sim.perception.models.fcn import AttentionGate
from offroad_sim.perception.models.layers import fold_batch_norms
from offroad_sim.perception.models.psp_fcn import PyramidMaxPool

NUM_CLASSES = 6
# Light configurations for the CPU tests.
LIGHT: dict[str, dict[str, float]] = {
    "baseline_fcn": {"width": 0.125},
    "attention_fcn": {"width": 0.125},
    "psp_fcn": {"width": 0.125},
    "deeplabv3plus_resnet18": {},
}

# Table 1 of the FCN paper at a 300 x 300 input (channels of the upsampler: 8, of the classifier: 6).
TABLE1 = {
    "conv1": (96, 227, 227),
    "pool1": (96, 75, 75),
    "conv2": (256, 71, 71),
    "pool2": (256, 35, 35),
    "conv3": (512, 35, 35),
    "conv4": (512, 35, 35),
    "conv5": (512, 35, 35),
    "pool5": (512, 11, 11),
    "conv_fc6": (4096, 10, 10),
    "conv_fc7": (4096, 10, 10),
    "up1": (8, 20, 20),
    "crop_conv5": (512, 20, 20),
    "nin_crop_conv5": (8, 20, 20),
    "up2": (8, 40, 40),
    "nin_pool1": (8, 75, 75),
    "crop_nin_pool1": (8, 40, 40),
    "up3": (8, 120, 120),
    "nin_conv1": (8, 227, 227),
    "crop_nin_conv1": (8, 120, 120),
    "nin6": (6, 120, 120),
    "conv6": (6, 240, 240),
    "conv7": (6, 300, 300),
}


def test_model_names() -> None:
    assert MODEL_NAMES == ("baseline_fcn", "attention_fcn", "psp_fcn", "deeplabv3plus_resnet18")


@pytest.mark.parametrize("name", MODEL_NAMES)
@pytest.mark.parametrize("size", [(64, 64), (128, 96), (128, 128), (45, 77)])
def test_output_shape(name: str, size: tuple[int, int]) -> None:
    model = build(name, NUM_CLASSES, **LIGHT[name]).eval()
    with torch.no_grad():
        y = model(torch.randn(2, 3, *size))
    assert y.shape == (2, NUM_CLASSES, *size)
    assert torch.isfinite(y).all()


@pytest.mark.parametrize("name", ["baseline_fcn", "attention_fcn"])
def test_fcn_large_input_shape(name: str) -> None:
    model = build(name, NUM_CLASSES, width=0.125).eval()
    with torch.no_grad():
        y = model(torch.randn(1, 3, 400, 336))
    assert y.shape == (1, NUM_CLASSES, 400, 336)


def test_table1_shapes_meta() -> None:
    with torch.device("meta"):
        model = build("baseline_fcn", NUM_CLASSES, width=1.0)
        maps = model.trace(torch.empty(1, 3, 300, 300))
    assert {k: tuple(maps[k].shape[1:]) for k in TABLE1} == TABLE1
    assert tuple(maps["out"].shape) == (1, NUM_CLASSES, 300, 300)


def test_table1_spatial_shapes_computed() -> None:
    """A real forward pass (narrow, so it is cheap) gives Table 1's spatial sizes."""
    model = build("attention_fcn", NUM_CLASSES, width=0.125).eval()
    with torch.no_grad():
        maps = model.trace(torch.randn(1, 3, 300, 300))
    assert {k: tuple(maps[k].shape[2:]) for k in TABLE1} == {k: v[1:] for k, v in TABLE1.items()}


def test_fcn_output_is_centre_crop_of_conv7() -> None:
    """``conv7`` is computed over the kept window only; it must equal the centre crop of the full layer."""
    model = build("baseline_fcn", NUM_CLASSES, width=0.125).eval()
    with torch.no_grad():
        maps = model.trace(torch.randn(1, 3, 96, 128))
        full = model.conv7(maps["conv6"])
    top, left = (full.shape[-2] - 96) // 2, (full.shape[-1] - 128) // 2
    torch.testing.assert_close(
        maps["out"], full[..., top : top + 96, left : left + 128], rtol=1e-4, atol=1e-5
    )


def test_attention_alpha_in_model() -> None:
    model = build("attention_fcn", NUM_CLASSES, width=0.125).eval()
    with torch.no_grad():
        maps = model.trace(torch.randn(2, 3, 128, 128))
    for i, skip in enumerate(("nin_crop_conv5", "crop_nin_pool1", "crop_nin_conv1"), start=1):
        alpha = maps[f"alpha{i}"]
        assert alpha.shape == (2, 1, *maps[skip].shape[-2:])
        assert alpha.min() >= 0.0 and alpha.max() <= 1.0


def test_attention_gate_resamples_to_skip() -> None:
    torch.manual_seed(0)
    gate = AttentionGate(x_channels=5, g_channels=7, inter_channels=3)
    x, g = torch.randn(2, 5, 24, 30), torch.randn(2, 7, 12, 15)
    out, alpha = gate(x, g)
    assert out.shape == x.shape
    assert alpha.shape == (2, 1, 24, 30)
    assert alpha.min() >= 0.0 and alpha.max() <= 1.0
    torch.testing.assert_close(out, x * alpha)


def test_pyramid_max_pool_matches_direct_pools() -> None:
    x = torch.randn(2, 4, 13, 17)
    direct = torch.cat([F.max_pool2d(x, k, stride=1, padding=k // 2) for k in (1, 3, 5, 7)], dim=1)
    torch.testing.assert_close(PyramidMaxPool(4)(x), direct)


def test_deeplab_parameter_count() -> None:
    for output_stride in (8, 16):
        n = count_parameters(build("deeplabv3plus_resnet18", NUM_CLASSES, output_stride=output_stride))
        assert 11_000_000 <= n <= 13_000_000


def test_deeplab_options() -> None:
    model = build("deeplabv3plus_resnet18", NUM_CLASSES, width=0.25, aspp_channels=32, output_stride=8).eval()
    with torch.no_grad():
        y = model(torch.randn(1, 3, 64, 64))
    assert y.shape == (1, NUM_CLASSES, 64, 64)
    assert model.classifier.in_channels == 32


@pytest.mark.parametrize("size", [(64, 64), (96, 128), (130, 70)])
def test_deeplab_fine_refinement_starts_as_the_plain_model_and_learns(size: tuple[int, int]) -> None:
    torch.manual_seed(0)
    plain = build("deeplabv3plus_resnet18", NUM_CLASSES, width=0.125).eval()
    fine = build("deeplabv3plus_resnet18", NUM_CLASSES, width=0.125, fine_channels=8).eval()
    missing, unexpected = fine.load_state_dict(plain.state_dict(), strict=False)
    assert not unexpected and missing and all(k.startswith("fine_") for k in missing)
    x = torch.randn(2, 3, *size)
    with torch.no_grad():
        torch.testing.assert_close(fine(x), plain(x))  # zero-initialised correction
    # The correction is trainable: one step moves the output away from the plain model's.
    fine.train()
    loss = F.cross_entropy(fine(x), torch.randint(0, NUM_CLASSES, (2, *size)))
    loss.backward()
    assert fine.fine_refine[-1].weight.grad.abs().sum() > 0
    extra = count_parameters(fine) - count_parameters(plain)
    assert 0 < extra < 0.05 * count_parameters(plain)


@pytest.mark.parametrize(
    "options", [{"width": 0.125}, {"width": 0.125, "fine_channels": 4, "output_stride": 8}]
)
def test_folding_batch_norms_keeps_the_outputs(options: dict) -> None:
    torch.manual_seed(0)
    model = build("deeplabv3plus_resnet18", NUM_CLASSES, **options)
    # Non-trivial statistics: a few training-mode passes move the running means and variances.
    with torch.no_grad():
        for _ in range(3):
            model(torch.randn(2, 3, 64, 64) * 2 + 0.5)
    model.eval()
    x = torch.randn(2, 3, 64, 96)
    with torch.no_grad():
        before = model(x)
        norms = sum(isinstance(m, torch.nn.BatchNorm2d) for m in model.modules())
        assert fold_batch_norms(model) == norms > 20
        assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in model.modules())
        torch.testing.assert_close(model(x), before, atol=1e-4, rtol=1e-4)
    with pytest.raises(ValueError, match="eval mode"):
        fold_batch_norms(build("deeplabv3plus_resnet18", NUM_CLASSES, width=0.125))


def test_width_scales_parameters() -> None:
    for name in ("baseline_fcn", "psp_fcn", "deeplabv3plus_resnet18"):
        small = count_parameters(build(name, NUM_CLASSES, width=0.125))
        large = count_parameters(build(name, NUM_CLASSES, width=0.25))
        assert small < large


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_training_lowers_loss(name: str) -> None:
    """30 Adam steps on a fixed random batch lower the loss clearly (random labels on 8 x 8-pixel cells).

    Per-pixel random labels are not used: the FCNs' smooth outputs barely fit them in a few steps.
    """
    torch.manual_seed(0)
    model = build(name, NUM_CLASSES, **LIGHT[name]).train()
    x = torch.randn(2, 3, 64, 64)
    cells = torch.randint(0, NUM_CLASSES, (2, 1, 8, 8), dtype=torch.float32)
    labels = F.interpolate(cells, size=(64, 64), mode="nearest")[:, 0].long()
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
    losses = []
    for _ in range(30):
        optimiser.zero_grad()
        loss = F.cross_entropy(model(x), labels)
        loss.backward()
        optimiser.step()
        losses.append(loss.item())
    assert losses[-1] < 0.95 * losses[0]


def test_unknown_name() -> None:
    with pytest.raises(ValueError, match="unknown model") as err:
        build("unet", NUM_CLASSES)
    for name in MODEL_NAMES:
        assert name in str(err.value)


def test_unknown_option() -> None:
    with pytest.raises(ValueError, match="unknown option") as err:
        build("psp_fcn", NUM_CLASSES, output_stride=16)
    assert "width" in str(err.value)
    assert model_options("attention_fcn") == ("width", "up_channels", "dropout", "attention_channels")


@pytest.mark.parametrize(
    ("name", "options"),
    [
        ("baseline_fcn", {"width": 0.0}),
        ("baseline_fcn", {"dropout": 1.0}),
        ("psp_fcn", {"width": -1.0}),
        ("deeplabv3plus_resnet18", {"output_stride": 32}),
        ("deeplabv3plus_resnet18", {"aspp_channels": 0}),
        ("deeplabv3plus_resnet18", {"fine_channels": -1}),
    ],
)
def test_bad_option_values(name: str, options: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        build(name, NUM_CLASSES, **options)


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_determinism(name: str) -> None:
    """The same seed gives the same weights and outputs; another seed gives other weights.

    (The FCNs' outputs start at zero, as their skip projections are zero-initialised, so weights are compared.)
    """
    x = torch.randn(1, 3, 64, 64)
    states, outputs = [], []
    for seed in (123, 123, 124):
        torch.manual_seed(seed)
        model = build(name, NUM_CLASSES, **LIGHT[name]).eval()
        states.append(model.state_dict())
        with torch.no_grad():
            outputs.append(model(x))
    assert all(torch.equal(states[0][k], states[1][k]) for k in states[0])
    assert not all(torch.equal(states[0][k], states[2][k]) for k in states[0])
    torch.testing.assert_close(outputs[0], outputs[1], rtol=0, atol=0)


def test_count_parameters() -> None:
    model = torch.nn.Linear(3, 4)
    assert count_parameters(model) == 16
