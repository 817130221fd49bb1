#!/usr/bin/env python3
"""One-off interop check of `uvo loss` against an independent PyTorch (float64,
autograd) implementation of shared/spec/uvo-math.md. Not a test dependency.

    python3 tools/loss_crosscheck.py [path/to/uvo]

Needs torch, numpy and safetensors (pip). Prints the largest differences.
"""
import subprocess, sys, tempfile, os
import numpy as np
import torch
from safetensors.numpy import save_file, load_file

torch.set_default_dtype(torch.float64)
I3 = torch.eye(3)


def hat(a):
    z = torch.zeros((), dtype=a.dtype)
    return torch.stack([torch.stack([z, -a[2], a[1]]), torch.stack([a[2], z, -a[0]]), torch.stack([-a[1], a[0], z])])


def so3_exp(phi):
    t = phi.norm()
    K = hat(phi)
    return I3 + torch.sin(t) / t * K + (1 - torch.cos(t)) / t**2 * K @ K


def so3_jl(phi):
    t = phi.norm()
    K = hat(phi)
    return I3 + (1 - torch.cos(t)) / t**2 * K + (t - torch.sin(t)) / t**3 * K @ K


def so3_log(R):
    # Inputs here stay well away from angle 0 and pi.
    c = (torch.trace(R) - 1) / 2
    w = torch.stack([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2
    s = w.norm()
    return w * torch.atan2(s, c) / s


def se3_exp(xi):
    rho, phi = xi[:3], xi[3:]
    return so3_exp(phi), so3_jl(phi) @ rho


def se3_log(R, t):
    phi = so3_log(R)
    return torch.cat([torch.linalg.solve(so3_jl(phi), t), phi])


def mul(a, b):
    return a[0] @ b[0], a[0] @ b[1] + a[1]


def inv(a):
    return a[0].T, -(a[0].T @ a[1])


def adjoint(a):
    R, t = a
    top = torch.cat([R, hat(t) @ R], 1)
    bot = torch.cat([torch.zeros(3, 3), R], 1)
    return torch.cat([top, bot], 0)


def dbl(A):
    return -torch.trace(A) * I3 + A


def dbl2(A, B):
    return dbl(A) @ dbl(B) + dbl(B @ A)


def blocks(S):
    return S[:3, :3], S[:3, 3:], S[3:, 3:]


def amat(S):
    rr, rp, pp = blocks(S)
    top = torch.cat([dbl(pp), dbl(rp + rp.T)], 1)
    bot = torch.cat([torch.zeros(3, 3), dbl(pp)], 1)
    return torch.cat([top, bot], 0)


def bmat(S1, S2):
    a_rr, a_rp, a_pp = blocks(S1)
    b_rr, b_rp, b_pp = blocks(S2)
    brr = dbl2(a_pp, b_rr) + dbl2(a_rp.T, b_rp) + dbl2(a_rp, b_rp.T) + dbl2(a_rr, b_pp)
    brp = dbl2(a_pp, b_rp.T) + dbl2(a_rp.T, b_pp)
    bpp = dbl2(a_pp, b_pp)
    return torch.cat([torch.cat([brr, brp], 1), torch.cat([brp.T, bpp], 1)], 0)


def compound(S1, S2, T1):
    Ad = adjoint(T1)
    S2 = Ad @ S2 @ Ad.T
    A1, A2 = amat(S1), amat(S2)
    return S1 + S2 + (A1 @ S2 + S2 @ A1.T + A2 @ S1 + S1 @ A2.T) / 12 + bmat(S1, S2) / 4


def nll(r, S):
    L = torch.linalg.cholesky(S)
    y = torch.cholesky_solve(r[:, None], L)[:, 0]
    return r @ y + 2 * torch.log(torch.diagonal(L)).sum()


def wsq(e, k=100.0):
    return (e[:3] ** 2).sum() + k * (e[3:] ** 2).sum()


def loss(kind, out, gt, W):
    B, L, _ = out.shape
    inc, comp, n_comp = 0.0, 0.0, 0
    for b in range(B):
        T = [se3_exp(out[b, i, :6]) for i in range(L)]
        S = [torch.diag(torch.exp(out[b, i, 6:])) for i in range(L)]
        G = [(gt[b, i, :3, :3], gt[b, i, :3, 3]) for i in range(L)]
        for i in range(L):
            if kind in ("nll", "uvo"):
                Rr, tr = mul(T[i], inv(G[i]))
                r = se3_log(Rr, tr)
                inc = inc + (r**2 / torch.exp(out[b, i, 6:])).sum() + out[b, i, 6:].sum()
            else:
                inc = inc + wsq(out[b, i, :6] - se3_log(*G[i]))
        if kind in ("uvo", "mse-composed"):
            for w in range(2, min(W, L) + 1):
                for k in range(0, L - w + 1):
                    Tc, Sc, Gc = T[k], S[k], G[k]
                    for j in range(k + 1, k + w):
                        Sc = compound(Sc, S[j], Tc)
                        Tc = mul(Tc, T[j])
                        Gc = mul(Gc, G[j])
                    if kind == "uvo":
                        comp = comp + nll(se3_log(*mul(Tc, inv(Gc))), Sc)
                    else:
                        comp = comp + wsq(se3_log(*Tc) - se3_log(*Gc))
                    n_comp += 1
    l_inc = inc / (B * L)
    l_comp = comp / n_comp if n_comp else torch.zeros(())
    return l_inc + l_comp, l_inc, l_comp


def main():
    uvo = sys.argv[1] if len(sys.argv) > 1 else "target/debug/uvo"
    rng = np.random.default_rng(7)
    B, L = 3, 7
    xi = np.concatenate([rng.uniform(-1, 1, (B, L, 3)), rng.uniform(-0.3, 0.3, (B, L, 3))], -1)
    s = rng.uniform(-3, 0.5, (B, L, 6))
    out = np.concatenate([xi, s], -1).astype(np.float32)
    gt = np.zeros((B, L, 4, 4))
    for b in range(B):
        for i in range(L):
            noise = np.concatenate([rng.uniform(-0.1, 0.1, 3), rng.uniform(-0.03, 0.03, 3)])
            R1, t1 = se3_exp(torch.tensor(noise))
            R2, t2 = se3_exp(torch.tensor(out[b, i, :6].astype(np.float64)))
            R, t = mul((R1, t1), (R2, t2))
            gt[b, i, :3, :3] = R.numpy()
            gt[b, i, :3, 3] = t.numpy()
            gt[b, i, 3, 3] = 1
    gt = gt.astype(np.float32)
    worst = {}
    with tempfile.TemporaryDirectory() as d:
        inp = os.path.join(d, "in.safetensors")
        save_file({"outputs": out, "gt_rel": gt}, inp)
        for kind in ["mse", "nll", "mse-composed", "uvo"]:
            res = os.path.join(d, kind + ".safetensors")
            subprocess.run([uvo, "loss", "--loss", kind, "--window", "5", "--input", inp, "--output", res], check=True)
            y = load_file(res)
            o = torch.tensor(out.astype(np.float64), requires_grad=True)
            total, li, lc = loss(kind, o, torch.tensor(gt.astype(np.float64)), 5)
            total.backward()
            g = o.grad.numpy()
            d_loss = max(abs(float(y[n][0]) - float(v)) for n, v in [("loss", total.detach()), ("l_inc", li.detach()), ("l_comp", lc.detach())])
            d_grad = float(np.abs(y["grad_outputs"] - g).max())
            print(f"{kind:>12}: torch loss {total.item():.7f} (l_inc {li.item():.7f}, l_comp {lc.item():.7f}); "
                  f"max |diff| loss/parts {d_loss:.2e}, grad {d_grad:.2e} (max |grad| {np.abs(g).max():.3e})")
            worst[kind] = (d_loss, d_grad)
    return worst


if __name__ == "__main__":
    main()
