#!/usr/bin/env python3
"""The UVO network in PyTorch, for interop checks of uvo checkpoints and
`uvo forward` (needs torch and safetensors; not used by the tests). Covers
every preset: plain convolutions, or batch norm after each (`batch_norm`:
convolutions without bias, PyTorch's BatchNorm2d named `encoder.<layer>.bn`),
and standardised targets (`head.target_mean`, `head.target_std`: the raw
outputs z become xi = mean + std z and s = s_z + 2 ln std). With
grad_outputs in X, as `uvo forward --grad`, batch norm uses the batch's
statistics (training mode); without, its running statistics (as Y was
made: with or without --grad).

    python3 tools/uvo_torch.py load C.safetensors              # load_state_dict(strict) into nn modules
    python3 tools/uvo_torch.py forward C.safetensors X.safetensors Y.safetensors
        # recompute Y's `outputs` (and, if X holds grad_outputs, every gradient) and print the largest differences
"""
import json
import sys

import torch
import torch.nn as nn
import torch.nn.functional as F

LAYERS = [("conv1", 7, 2), ("conv2", 5, 2), ("conv3", 5, 2), ("conv3_1", 3, 1), ("conv4", 3, 2),
          ("conv4_1", 3, 1), ("conv5", 3, 2), ("conv5_1", 3, 1), ("conv6", 3, 2)]


class ConvBn(nn.Module):
    """A convolution without bias followed by BatchNorm2d (`<layer>.weight`, `<layer>.bn.*`)."""

    def __init__(self, cin, cout, k, s):
        super().__init__()
        self.weight = nn.Parameter(torch.zeros(cout, cin, k, k))
        self.stride, self.padding = s, k // 2
        self.bn = nn.BatchNorm2d(cout)

    def forward(self, x):
        return self.bn(F.conv2d(x, self.weight, None, self.stride, self.padding))


class Encoder(nn.Module):
    def __init__(self, widths, batch_norm=False):
        super().__init__()
        cin = 6
        for (name, k, s), w in zip(LAYERS, widths):
            setattr(self, name, ConvBn(cin, w, k, s) if batch_norm else nn.Conv2d(cin, w, k, s, k // 2))
            cin = w

    def forward(self, x):
        for name, _, _ in LAYERS:
            x = F.leaky_relu(getattr(self, name)(x), 0.1)
        return x.mean(dim=(2, 3))


class Head(nn.Module):
    def __init__(self, hidden, fc, standardised=False):
        super().__init__()
        self.fc1 = nn.Linear(hidden, fc)
        self.fc2 = nn.Linear(fc, 12)
        self.standardised = standardised
        if standardised:
            self.register_buffer("target_mean", torch.zeros(6))
            self.register_buffer("target_std", torch.ones(6))

    def forward(self, x):
        z = self.fc2(F.leaky_relu(self.fc1(x), 0.1))
        if not self.standardised:
            return z
        return torch.cat([self.target_mean + self.target_std * z[..., :6], z[..., 6:] + 2 * torch.log(self.target_std)], -1)


class UVONet(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        self.encoder = Encoder(cfg["conv_widths"], cfg.get("batch_norm", False))
        self.lstm = nn.LSTM(cfg["conv_widths"][-1], cfg["lstm_hidden"], cfg["lstm_layers"], batch_first=True)
        self.head = Head(cfg["lstm_hidden"], cfg["fc_width"], cfg.get("standardised_targets", False))

    def forward(self, images):  # [B, T+1, 3, H, W] -> [B, T, 12]
        b, t1 = images.shape[:2]
        pairs = torch.cat([images[:, :-1], images[:, 1:]], dim=2).reshape(b * (t1 - 1), 6, *images.shape[3:])
        feats = self.encoder(pairs).reshape(b, t1 - 1, -1)
        y, _ = self.lstm(feats)
        return self.head(y)


def load(path):
    # Imported here so that tools/bench_pytorch.py can use the modules
    # without safetensors installed.
    from safetensors.torch import load_file
    from safetensors import safe_open

    with safe_open(path, "pt") as f:
        cfg = json.loads(f.metadata()["uvo_config"])
    sd = {k: v for k, v in load_file(path).items() if not k.startswith("optim.")}
    net = UVONet(cfg).double()
    net.load_state_dict({k: v.double() for k, v in sd.items()}, strict=True)
    return net, cfg


def main():
    cmd = sys.argv[1]
    net, cfg = load(sys.argv[2])
    print(f"loaded {sys.argv[2]}: {sum(p.numel() for p in net.parameters())} parameters, config {cfg}")
    if cmd == "forward":
        from safetensors.torch import load_file
        x = load_file(sys.argv[3])
        y = load_file(sys.argv[4])
        # `uvo forward --grad` runs the training graph (batch statistics), without it the inference one.
        with_grads = any(name in y for name, _ in net.named_parameters())
        net.train(with_grads)
        out = net(x["images"].double())
        ref = y["outputs"].double()
        print(f"outputs {list(out.shape)}: max |torch - uvo| = {(out - ref).abs().max().item():.3e} (max |torch| {out.abs().max().item():.3e})")
        if with_grads:
            (out * x["grad_outputs"].double()).sum().backward()
            for name, p in net.named_parameters():
                g = y[name].double()
                err = (p.grad - g).abs().max().item()
                print(f"grad {name}: max |torch - uvo| = {err:.3e} (max |torch| {p.grad.abs().max().item():.3e})")


if __name__ == "__main__":
    main()
