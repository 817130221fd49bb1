#!/usr/bin/env python3
"""The training step and inference of `uvo bench` in PyTorch, for side-by-side
figures (issue 9). Not a test dependency; needs torch (and numpy for torch).

    python3 tools/bench_pytorch.py [--presets tiny,paper] [--quick] [--threads 2]
                                   [--no-kernels] [--no-steps] [--no-cuda | --no-cpu]
                                   [--batch B --steps T --reps R] [--stream [--frames N]]

Prints one JSON object: per run (CPU with --threads threads; and, when CUDA is
present, CUDA with TF32 off and with TF32 on) the `"kernels"` (conv2d forward,
data and weight gradient at the shapes of `uvo bench`, and the square matmul)
and the `"steps"` entries of `uvo bench --json` (train and infer ms per frame
pair). The network is tools/uvo_torch.py's twin of uvo's (configs/*.toml);
the step is forward + UVO loss (L_inc + L_comp, windows up to 5, float32,
batched over the batch and window starts) + backward + Adam(lr 1e-4), as
src/model/timing.rs times it; inference is the forward under inference_mode.
Batch, pairs per sequence and repetitions default to uvo bench's. With --stream
each run also gets `"stream"`: per preset the per-frame latency of batch-1
inference with the LSTM state carried (median and p99 over --frames frames),
as `uvo bench --stream` measures Odometry::step.
"""
import argparse
import json
import math
import os
import sys
import time
import tomllib

import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from uvo_torch import LAYERS, UVONet  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = 1e-4  # below this angle the series expansions are used


# ---- SE(3) and the UVO loss, batched over leading dimensions (spec: shared/spec/uvo-math.md)

def hat(a):
    z = torch.zeros_like(a[..., 0])
    return torch.stack([
        torch.stack([z, -a[..., 2], a[..., 1]], -1),
        torch.stack([a[..., 2], z, -a[..., 0]], -1),
        torch.stack([-a[..., 1], a[..., 0], z], -1)], -2)


def _angle(phi):
    t = phi.norm(dim=-1)
    small = t < SMALL
    return t, small, torch.where(small, torch.ones_like(t), t)


def so3_exp_and_jl(phi):
    t, small, ts = _angle(phi)
    a = torch.where(small, 1 - t**2 / 6, torch.sin(ts) / ts)
    b = torch.where(small, 0.5 - t**2 / 24, (1 - torch.cos(ts)) / ts**2)
    c = torch.where(small, 1 / 6 - t**2 / 120, (ts - torch.sin(ts)) / ts**3)
    K = hat(phi)
    K2 = K @ K
    eye = torch.eye(3, dtype=phi.dtype, device=phi.device).expand_as(K)
    R = eye + a[..., None, None] * K + b[..., None, None] * K2
    J = eye + b[..., None, None] * K + c[..., None, None] * K2
    return R, J


def se3_exp(xi):
    R, J = so3_exp_and_jl(xi[..., 3:])
    return R, (J @ xi[..., :3, None])[..., 0]


def se3_log(R, t):
    tr = R.diagonal(dim1=-2, dim2=-1).sum(-1)
    c = ((tr - 1) / 2).clamp(-1.0, 1.0)
    w = torch.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1) / 2
    s = w.norm(dim=-1)
    small = s < SMALL
    ss = torch.where(small, torch.ones_like(s), s)
    ang = torch.atan2(s, c)
    phi = w * torch.where(small, 1 + s**2 / 6, ang / ss)[..., None]
    th, tsmall, ths = _angle(phi)
    # J^-1 = I - phi^/2 + k (phi^)^2, k -> 1/12 as th -> 0
    k = torch.where(tsmall, 1 / 12 + th**2 / 720,
                    1 / ths**2 - (1 + torch.cos(ths)) / (2 * ths * torch.sin(ths)))
    K = hat(phi)
    eye = torch.eye(3, dtype=R.dtype, device=R.device).expand_as(K)
    Jinv = eye - 0.5 * K + k[..., None, None] * (K @ K)
    return torch.cat([(Jinv @ t[..., None])[..., 0], phi], -1)


def mul(a, b):
    return a[0] @ b[0], (a[0] @ b[1][..., None])[..., 0] + a[1]


def inv(a):
    Rt = a[0].transpose(-1, -2)
    return Rt, -(Rt @ a[1][..., None])[..., 0]


def adjoint(T):
    R, t = T
    top = torch.cat([R, hat(t) @ R], -1)
    bot = torch.cat([torch.zeros_like(R), R], -1)
    return torch.cat([top, bot], -2)


def dbl(A):
    eye = torch.eye(3, dtype=A.dtype, device=A.device)
    return -A.diagonal(dim1=-2, dim2=-1).sum(-1)[..., None, None] * eye + A


def dbl2(A, B):
    return dbl(A) @ dbl(B) + dbl(B @ A)


def blocks(S):
    return S[..., :3, :3], S[..., :3, 3:], S[..., 3:, 3:]


def amat(S):
    _, rp, pp = blocks(S)
    top = torch.cat([dbl(pp), dbl(rp + rp.transpose(-1, -2))], -1)
    bot = torch.cat([torch.zeros_like(pp), dbl(pp)], -1)
    return torch.cat([top, bot], -2)


def bmat(S1, S2):
    a_rr, a_rp, a_pp = blocks(S1)
    b_rr, b_rp, b_pp = blocks(S2)
    T = lambda m: m.transpose(-1, -2)  # noqa: E731
    brr = dbl2(a_pp, b_rr) + dbl2(T(a_rp), b_rp) + dbl2(a_rp, T(b_rp)) + dbl2(a_rr, b_pp)
    brp = dbl2(a_pp, T(b_rp)) + dbl2(T(a_rp), b_pp)
    bpp = dbl2(a_pp, b_pp)
    return torch.cat([torch.cat([brr, brp], -1), torch.cat([T(brp), bpp], -1)], -2)


def compound(S1, S2, T1):
    Ad = adjoint(T1)
    S2 = Ad @ S2 @ Ad.transpose(-1, -2)
    A1, A2 = amat(S1), amat(S2)
    return (S1 + S2 + (A1 @ S2 + S2 @ A1.transpose(-1, -2) + A2 @ S1 + S1 @ A2.transpose(-1, -2)) / 12
            + bmat(S1, S2) / 4)


def uvo_loss(out, gt_R, gt_t, window=5):
    """L_inc + L_comp of the spec for outputs [B, L, 12] and ground truth
    relative poses (R [B, L, 3, 3], t [B, L, 3]); windows 2..window over
    every start, folded for all starts at once."""
    B, L, _ = out.shape
    T = se3_exp(out[..., :6])
    s = out[..., 6:]
    G = (gt_R, gt_t)
    r = se3_log(*mul(T, inv(G)))
    l_inc = ((r**2 / torch.exp(s)).sum(-1) + s.sum(-1)).mean()
    W = min(window, L)
    if W < 2:
        return l_inc
    S = torch.diag_embed(torch.exp(s))
    Tc, Sc, Gc = T, S, G
    comp, n = out.new_zeros(()), 0
    for d in range(1, W):
        # after this fold entry k is the window k..k+d (length d+1)
        m = L - d
        Tk = (Tc[0][:, :m], Tc[1][:, :m])
        Sc = compound(Sc[:, :m], S[:, d:], Tk)
        Tc = mul(Tk, (T[0][:, d:], T[1][:, d:]))
        Gc = mul((Gc[0][:, :m], Gc[1][:, :m]), (G[0][:, d:], G[1][:, d:]))
        rc = se3_log(*mul(Tc, inv(Gc)))
        Lc = torch.linalg.cholesky(Sc)
        y = torch.cholesky_solve(rc[..., None], Lc)[..., 0]
        nll = (rc * y).sum(-1) + 2 * torch.log(Lc.diagonal(dim1=-2, dim2=-1)).sum(-1)
        comp = comp + nll.sum()
        n += B * m
    return l_inc + comp / n


# ---- cases of uvo bench (src/bench/cases.rs, src/bench/steps.rs)

def load_config(preset):
    path = preset if preset.endswith(".toml") else os.path.join(ROOT, "configs", preset + ".toml")
    with open(path, "rb") as f:
        return tomllib.load(f)


def step_size(preset, quick):
    if quick:
        return 1, 2, 1
    return (2, 5, 3) if preset == "paper" else (8, 5, 3)


def conv_cases(quick):
    tiny = load_config("tiny")
    def encoder(n):
        c, h, w = 6, tiny["image_height"], tiny["image_width"]
        out = []
        for (name, k, s), co in zip(LAYERS, tiny["conv_widths"]):
            out.append(dict(label=f"tiny {name}", n=n, ci=c, h=h, w=w, co=co, k=k, s=s))
            h, w, c = (h + 2 * (k // 2) - k) // s + 1, (w + 2 * (k // 2) - k) // s + 1, co
        return out
    paper = lambda n: dict(label="paper conv4_1", n=n, ci=512, h=8, w=26, co=512, k=3, s=1)  # noqa: E731
    if quick:
        t = encoder(2)
        return [t[0], t[3], t[5], paper(1)]
    return encoder(8) + [paper(8)]


def describe(c):
    p = c["k"] // 2
    ho, wo = (c["h"] + 2 * p - c["k"]) // c["s"] + 1, (c["w"] + 2 * p - c["k"]) // c["s"] + 1
    return (f"N={c['n']} Ci={c['ci']} {c['h']}x{c['w']} -> Co={c['co']} {ho}x{wo}, "
            f"k={c['k']}x{c['k']} s={c['s']} p={p} ({c['label']})"), ho, wo


# ---- timing

def sync(dev):
    if dev.type == "cuda":
        torch.cuda.synchronize()


def time_ms(dev, f, quick, warmup=2):
    """Median ms of `f` after warm-up; about a second of replays (5..50), 3 when quick."""
    for _ in range(warmup):
        f()
    sync(dev)
    t0 = time.perf_counter()
    f()
    sync(dev)
    first = (time.perf_counter() - t0) * 1e3
    reps = 3 if quick else max(5, min(50, int(1000 / max(first, 1e-3))))
    ms = []
    for _ in range(reps):
        t0 = time.perf_counter()
        f()
        sync(dev)
        ms.append((time.perf_counter() - t0) * 1e3)
    ms.sort()
    mid = len(ms) // 2
    return (ms[mid] if len(ms) % 2 else 0.5 * (ms[mid - 1] + ms[mid])), reps


def kernel_figures(dev, quick):
    out = []
    g = torch.Generator(device="cpu").manual_seed(1000)
    rnd = lambda *shape: (torch.rand(*shape, generator=g) * 2 - 1).to(dev)  # noqa: E731
    for c in conv_cases(quick):
        shape, ho, wo = describe(c)
        p, s = c["k"] // 2, c["s"]
        x, w, b = rnd(c["n"], c["ci"], c["h"], c["w"]), rnd(c["co"], c["ci"], c["k"], c["k"]), rnd(c["co"])
        dz = rnd(c["n"], c["co"], ho, wo)
        flops = 2.0 * c["n"] * c["co"] * ho * wo * c["ci"] * c["k"] ** 2
        bwd = lambda mask: torch.ops.aten.convolution_backward(  # noqa: E731
            dz, x, w, None, [s, s], [p, p], [1, 1], False, [0, 0], 1, mask)
        with torch.no_grad():
            for name, f in [("conv2d_fwd", lambda: F.leaky_relu(F.conv2d(x, w, b, s, p), 0.1)),
                            ("conv2d_bwd_data", lambda: bwd([True, False, False])),
                            ("conv2d_bwd_weight", lambda: bwd([False, True, True]))]:
                ms, reps = time_ms(dev, f, quick)
                out.append(dict(name=name, shape=shape, median_ms=ms, gflops=flops / (ms * 1e6), replays=reps))
                print(f"  {name:<18} {ms:10.3f} ms {flops / (ms * 1e6):8.2f} GFLOP/s  {shape}", file=sys.stderr)
    n = 256 if quick else 1024
    a, b = rnd(n, n), rnd(n, n)
    ms, reps = time_ms(dev, lambda: a @ b, quick)
    out.append(dict(name="gemm", shape=f"M=N=K={n} (C = A B, row-major)", median_ms=ms,
                    gflops=2.0 * n**3 / (ms * 1e6), replays=reps))
    print(f"  {'gemm':<18} {ms:10.3f} ms {2.0 * n**3 / (ms * 1e6):8.2f} GFLOP/s", file=sys.stderr)
    return out


def inputs(cfg, batch, steps, dev):
    # The same deterministic images and straight-ahead targets as src/model/timing.rs.
    n = batch * (steps + 1) * 3 * cfg["image_height"] * cfg["image_width"]
    i = torch.arange(n, dtype=torch.int64)
    images = (((i * 7919) % 255).float() / 128.0 - 1.0).reshape(batch, steps + 1, 3, cfg["image_height"], cfg["image_width"])
    gt_R = torch.eye(3).expand(batch, steps, 3, 3).contiguous()
    gt_t = torch.tensor([0.0, 0.0, 0.8]).expand(batch, steps, 3).contiguous()
    return images.to(dev), gt_R.to(dev), gt_t.to(dev)


def step_figure(preset, dev, quick, over):
    cfg = load_config(preset)
    batch, steps, reps = step_size(preset, quick)
    batch, steps, reps = over.batch or batch, over.steps or steps, over.reps or reps
    torch.manual_seed(0)
    net = UVONet(cfg).to(dev)
    opt = torch.optim.Adam(net.parameters(), lr=1e-4)
    images, gt_R, gt_t = inputs(cfg, batch, steps, dev)
    pairs = batch * steps

    def train():
        opt.zero_grad(set_to_none=True)
        loss = uvo_loss(net(images), gt_R, gt_t, window=5)
        loss.backward()
        opt.step()
        return loss

    def infer():
        with torch.inference_mode():
            return net(images)

    def per_pair(f):
        f()  # warm-up, as uvo's timing does
        sync(dev)
        ms = []
        for _ in range(reps):
            t0 = time.perf_counter()
            f()
            sync(dev)
            ms.append((time.perf_counter() - t0) * 1e3 / pairs)
        return sorted(ms)[len(ms) // 2]

    net.train()
    train_ms = per_pair(train)
    loss = float(train().detach())
    net.eval()
    infer_ms = per_pair(infer)
    fig = dict(preset=preset, train_ms_per_pair=train_ms, infer_ms_per_pair=infer_ms, batch=batch,
               pairs_per_sequence=steps, reps=reps, parameters=sum(p.numel() for p in net.parameters()),
               loss_after_steps=loss if math.isfinite(loss) else str(loss))
    print(f"  {preset:<18} train {train_ms:.2f} ms/pair, infer {infer_ms:.2f} ms/pair", file=sys.stderr)
    return fig


def moving_texture(w, h, shift):
    """src/bench/stream.rs's frame: an RGB8 texture shifted `shift` pixels to the left, [H, W, 3] uint8."""
    u = torch.arange(w, dtype=torch.float32).view(1, w, 1) + shift
    v = torch.arange(h, dtype=torch.float32).view(h, 1, 1)
    c = torch.arange(1, 4, dtype=torch.float32).view(1, 1, 3)
    s = torch.sin(0.21 * u + 0.13 * v * c) * torch.cos(0.05 * u - 0.3 * v)
    return (127.5 + 120.0 * s).to(torch.uint8)


def folded_encoder(net):
    """The encoder's layers with batch norm folded into each convolution (as uvo's inference plan does)."""
    layers = []
    for name, _, _ in LAYERS:
        m = getattr(net.encoder, name)
        if hasattr(m, "bn"):
            scale = m.bn.weight / torch.sqrt(m.bn.running_var + m.bn.eps)
            w = m.weight * scale.view(-1, 1, 1, 1)
            b = m.bn.bias - m.bn.running_mean * scale
            layers.append((w.detach(), b.detach(), m.stride, m.padding))
        else:
            layers.append((m.weight.detach(), m.bias.detach(), m.stride[0], m.padding[0]))
    return layers


def percentile(sorted_ms, q):
    """Nearest rank, as src/bench/stream.rs."""
    rank = math.ceil(q * len(sorted_ms))
    return sorted_ms[min(max(rank, 1), len(sorted_ms)) - 1]


def stream_figure(preset, dev, frames):
    """What `uvo bench --stream` times, in PyTorch: one RGB8 frame in (made before the clock starts),
    converted and paired with the previous one, the encoder with batch norm folded, one LSTM step with
    its state carried, the head; batch 1 under inference_mode. The first frame only primes, the second
    runs the network first; `frames` frames after those are timed."""
    cfg = load_config(preset)
    h, w = cfg["image_height"], cfg["image_width"]
    torch.manual_seed(0)
    net = UVONet(cfg).to(dev).eval()
    layers = [(wt.to(dev), b.to(dev), s, p) for wt, b, s, p in folded_encoder(net)]
    state = {"prev": None, "hc": None}

    def step(frame):
        with torch.inference_mode():
            x = frame.to(dev).permute(2, 0, 1).float().div_(127.5).sub_(1.0)
            prev, state["prev"] = state["prev"], x
            if prev is None:
                return None
            y = torch.cat([prev, x], 0).unsqueeze(0)
            for wt, b, s, p in layers:
                y = F.leaky_relu(F.conv2d(y, wt, b, s, p), 0.1)
            feat = y.mean(dim=(2, 3)).unsqueeze(1)
            out, state["hc"] = net.lstm(feat, state["hc"])
            z = net.head(out)
            sync(dev)
            return z

    step(moving_texture(w, h, 0))
    t0 = time.perf_counter()
    step(moving_texture(w, h, 1))
    first_ms = (time.perf_counter() - t0) * 1e3
    ms = []
    for k in range(frames):
        frame = moving_texture(w, h, k + 2)
        t0 = time.perf_counter()
        step(frame)
        ms.append((time.perf_counter() - t0) * 1e3)
    ms.sort()
    fig = dict(preset=preset, frames=frames, median_ms=percentile(ms, 0.5), p99_ms=percentile(ms, 0.99),
               max_ms=ms[-1], first_ms=first_ms)
    print(f"  {preset:<18} stream median {fig['median_ms']:.2f} ms, p99 {fig['p99_ms']:.2f} ms", file=sys.stderr)
    return fig


def run(dev, tf32, args, presets):
    if dev.type == "cuda":
        torch.backends.cuda.matmul.allow_tf32 = tf32
        torch.backends.cudnn.allow_tf32 = tf32
    label = f"{dev.type}" + (f" tf32={'on' if tf32 else 'off'}" if dev.type == "cuda" else f" threads={torch.get_num_threads()}")
    print(f"pytorch {torch.__version__} on {label}", file=sys.stderr)
    r = dict(device=dev.type, tf32=tf32 if dev.type == "cuda" else None,
             threads=torch.get_num_threads() if dev.type == "cpu" else None,
             name=torch.cuda.get_device_name(dev) if dev.type == "cuda" else "cpu")
    r["kernels"] = [] if args.no_kernels else kernel_figures(dev, args.quick)
    r["steps"] = [] if args.no_steps else [step_figure(p, dev, args.quick, args) for p in presets]
    if args.stream:
        r["stream"] = [stream_figure(p, dev, args.frames) for p in presets]
    return r


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--presets", default="tiny", help="comma-separated presets or config files (default tiny)")
    ap.add_argument("--quick", action="store_true", help="batch 1 x 2 pairs, 3 replays: a smoke run")
    ap.add_argument("--threads", type=int, default=2, help="CPU threads (default 2, the machine's cores)")
    ap.add_argument("--no-kernels", action="store_true")
    ap.add_argument("--no-steps", action="store_true")
    ap.add_argument("--no-cuda", action="store_true", help="CPU only even when CUDA is present")
    ap.add_argument("--no-cpu", action="store_true", help="CUDA only (a GPU machine's check: its CPU is not the comparison)")
    ap.add_argument("--stream", action="store_true",
                    help="also stream frames one at a time (batch 1, LSTM state carried), as uvo bench --stream")
    ap.add_argument("--frames", type=int, default=200, help="timed frames of --stream (default 200)")
    ap.add_argument("--batch", type=int)
    ap.add_argument("--steps", type=int)
    ap.add_argument("--reps", type=int)
    args = ap.parse_args()
    presets = [p.strip() for p in args.presets.split(",") if p.strip()]
    torch.set_num_threads(args.threads)
    runs = [] if args.no_cpu else [run(torch.device("cpu"), False, args, presets)]
    if torch.cuda.is_available() and not args.no_cuda:
        for tf32 in (False, True):
            runs.append(run(torch.device("cuda"), tf32, args, presets))
    print(json.dumps(dict(library=f"pytorch {torch.__version__}", runs=runs), indent=2))


if __name__ == "__main__":
    main()
