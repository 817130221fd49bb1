"""uvo.loss: the GPU training kernels against `uvo loss` on the same
float32 inputs (the same numbers), against an independent float64
implementation of the spec (the value, and the gradient by its finite
differences), and against PyTorch autograd of that implementation where
torch is installed."""

import numpy as np
import pytest

import uvo
import loss_reference
import safetensors_file

KINDS = ["uvo", "nll", "mse", "mse-composed"]


@pytest.fixture(scope="module")
def inputs():
    return loss_reference.random_inputs(np.random.default_rng(7), 2, 6)


@pytest.mark.parametrize("kind", KINDS)
def test_loss_equals_the_cli(kind, inputs, tmp_path, uvo_cli):
    outputs, gt = inputs
    safetensors_file.write(tmp_path / "in.safetensors", {"outputs": outputs, "gt_rel": gt})
    uvo_cli("loss", "--loss", kind, "--window", 4, "--input", tmp_path / "in.safetensors",
            "--output", tmp_path / "out.safetensors")
    cli = safetensors_file.read(tmp_path / "out.safetensors")
    r = uvo.loss(kind, outputs, gt, window=4)
    # One device, the same kernels, the same float32 inputs: the same bits.
    assert r.loss == float(cli["loss"][0])
    assert r.l_inc == float(cli["l_inc"][0])
    assert r.l_comp == float(cli["l_comp"][0])
    assert r.gradient.dtype == np.float32 and r.gradient.shape == outputs.shape
    np.testing.assert_array_equal(r.gradient, cli["grad_outputs"])
    assert r.non_positive_definite == 0 and r.failed == 0
    if kind in ("mse", "nll"):
        assert r.l_comp == 0.0
    else:
        assert r.l_comp > 0.0


def reference_value(kind, outputs, gt, window):
    return float(loss_reference.loss(np, kind, outputs.astype(np.float64), gt.astype(np.float64), window)[0])


@pytest.mark.parametrize("kind", KINDS)
def test_loss_and_gradient_match_the_spec_in_float64(kind, inputs):
    outputs, gt = inputs
    window = 5
    r = uvo.loss(kind, outputs, gt, window=window)
    value = reference_value(kind, outputs, gt, window)
    assert r.loss == pytest.approx(value, rel=2e-4)
    # Central differences of the float64 implementation.
    x = outputs.astype(np.float64)
    fd = np.zeros_like(x)
    h = 1e-6
    for idx in np.ndindex(x.shape):
        up, down = x.copy(), x.copy()
        up[idx] += h
        down[idx] -= h
        fd[idx] = (reference_value(kind, up, gt, window) - reference_value(kind, down, gt, window)) / (2 * h)
    scale = np.abs(fd).max()
    assert scale > 0
    err = np.abs(r.gradient - fd).max() / scale
    assert err < 2e-3, f"{kind}: GPU gradient differs from finite differences by {err:.2e} of the largest entry"


@pytest.mark.parametrize("kind", KINDS)
def test_gradient_matches_pytorch_autograd(kind, inputs):
    torch = pytest.importorskip(
        "torch",
        reason="torch is not installed: the PyTorch autograd comparison is skipped "
        "(the float64 finite-difference check of the same implementation still runs)",
    )
    outputs, gt = inputs
    x = torch.tensor(outputs.astype(np.float64), requires_grad=True)
    g = torch.tensor(gt.astype(np.float64))
    value, _, _ = loss_reference.loss(torch, kind, x, g, 5)
    value.backward()
    r = uvo.loss(kind, outputs, gt)
    assert r.loss == pytest.approx(value.item(), rel=2e-4)
    auto = x.grad.numpy()
    err = np.abs(r.gradient - auto).max() / np.abs(auto).max()
    assert err < 2e-3, f"{kind}: GPU gradient differs from autograd by {err:.2e}"


def test_a_float64_input_gives_the_float32_numbers(inputs):
    outputs, gt = inputs
    a = uvo.loss("uvo", outputs, gt)
    b = uvo.loss("uvo", outputs.astype(np.float64), gt.astype(np.float64))
    assert a.loss == b.loss
    np.testing.assert_array_equal(a.gradient, b.gradient)
