#!/usr/bin/env python3
"""Convert a PyTorch FlowNetS checkpoint (.pth / .pth.tar) to the safetensors
file that `uvo init --init-encoder FILE` reads.

Reads the nine encoder convolutions conv1, conv2, conv3, conv3_1, conv4,
conv4_1, conv5, conv5_1, conv6 of FlowNetS as published by FlowNetPytorch and
flownet2-pytorch (state-dict keys `conv1.0.weight`, `conv1.0.bias`, ...; a
`module.` prefix from DataParallel is dropped; a `state_dict` entry of a
.pth.tar is used when present). For FlowNetS-BN (`convX.1.running_mean`, ...)
the batch norm is folded into the convolution's weight and bias (inference
form), since uvo's encoder has no normalisation.

Writes float32 `encoder.<layer>.weight` [out, in, k, k] and
`encoder.<layer>.bias` [out]. Needs torch and safetensors:

    python3 tools/convert_flownets.py flownets_EPE1.951.pth.tar flownets.safetensors
"""
import argparse
import sys

LAYERS = ["conv1", "conv2", "conv3", "conv3_1", "conv4", "conv4_1", "conv5", "conv5_1", "conv6"]


def load_state_dict(path):
    import torch

    obj = torch.load(path, map_location="cpu", weights_only=False)
    if isinstance(obj, dict) and "state_dict" in obj:
        obj = obj["state_dict"]
    if not isinstance(obj, dict):
        sys.exit(f"{path}: expected a state dict (or a dict with 'state_dict'), got {type(obj).__name__}")
    return {k[len("module."):] if k.startswith("module.") else k: v for k, v in obj.items()}


def convert(sd, path):
    import torch

    out = {}
    for layer in LAYERS:
        wkey = f"{layer}.0.weight"
        if wkey not in sd:
            sys.exit(f"{path}: no tensor {wkey!r}: not a FlowNetS checkpoint (keys: {', '.join(list(sd)[:8])}...)")
        w = sd[wkey].float()
        bias = sd.get(f"{layer}.0.bias")
        b = bias.float() if bias is not None else torch.zeros(w.shape[0])
        if f"{layer}.1.running_mean" in sd:  # FlowNetS-BN: fold y = gamma (x - mean) / sqrt(var + eps) + beta
            mean = sd[f"{layer}.1.running_mean"].float()
            var = sd[f"{layer}.1.running_var"].float()
            gamma = sd.get(f"{layer}.1.weight", torch.ones_like(mean)).float()
            beta = sd.get(f"{layer}.1.bias", torch.zeros_like(mean)).float()
            scale = gamma / torch.sqrt(var + 1e-5)
            w = w * scale[:, None, None, None]
            b = (b - mean) * scale + beta
        if layer == "conv1" and w.shape[1] != 6:
            sys.exit(f"{path}: conv1 has {w.shape[1]} input channels, FlowNetS has 6")
        out[f"encoder.{layer}.weight"] = w.contiguous()
        out[f"encoder.{layer}.bias"] = b.contiguous()
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("input", help="FlowNetS .pth or .pth.tar")
    ap.add_argument("output", help="safetensors file to write")
    args = ap.parse_args()
    from safetensors.torch import save_file

    tensors = convert(load_state_dict(args.input), args.input)
    save_file(tensors, args.output, metadata={"source": "FlowNetS", "converted_by": "uvo tools/convert_flownets.py"})
    for k, v in tensors.items():
        print(f"{k} {list(v.shape)}")


if __name__ == "__main__":
    main()
