"""The four training losses of shared/spec/uvo-math.md ("The loss",
"Baseline losses") written once over an array namespace, so that the same
code runs on numpy (float64 values, finite differences) and on torch
(autograd), independently of the Rust f64 oracle and of the GPU kernels it
is compared with. Small-angle Taylor branches are left out: the test inputs
keep every rotation angle far from 0 and pi."""

import math

DEEPVO_ROTATION_WEIGHT = 100.0


class Ops:
    """The few calls where numpy and torch differ."""

    def __init__(self, xp):
        self.xp = xp
        self.atan2 = getattr(xp, "atan2", None) or xp.arctan2
        self.concat = getattr(xp, "concat", None) or xp.concatenate

    def eye(self, n, like):
        return self.xp.eye(n, dtype=like.dtype)

    def stack(self, rows):
        return self.xp.stack(rows)


def hat(o, v):
    z = v[0] * 0
    return o.stack(
        [o.stack([z, -v[2], v[1]]), o.stack([v[2], z, -v[0]]), o.stack([-v[1], v[0], z])]
    )


def vee(m, o):
    return o.stack([m[2, 1], m[0, 2], m[1, 0]])


def so3_parts(o, phi):
    """exp(phi^) and the left Jacobian J of SO(3)."""
    t = o.xp.sqrt((phi * phi).sum())
    k = hat(o, phi)
    k2 = k @ k
    i3 = o.eye(3, phi)
    c = i3 + o.xp.sin(t) / t * k + (1 - o.xp.cos(t)) / t**2 * k2
    j = i3 + (1 - o.xp.cos(t)) / t**2 * k + (t - o.xp.sin(t)) / t**3 * k2
    return c, j


def exp_se3(o, xi):
    """4x4 exp of xi = [rho; phi]."""
    c, j = so3_parts(o, xi[3:])
    top = o.concat([c, (j @ xi[:3])[:, None]], 1)
    bottom = o.concat([xi[:1] * 0, xi[:1] * 0, xi[:1] * 0, xi[:1] * 0 + 1])[None, :]
    return o.concat([top, bottom], 0)


def log_se3(o, m):
    """xi = [rho; phi] of a 4x4 pose (angle by atan2: stable, differentiable)."""
    r = m[:3, :3]
    w = vee(r - r.T, o) / 2
    s = o.xp.sqrt((w * w).sum())
    c = (r[0, 0] + r[1, 1] + r[2, 2] - 1) / 2
    t = o.atan2(s, c)
    phi = w * (t / s)
    k = hat(o, phi)
    i3 = o.eye(3, phi)
    j_inv = i3 - k / 2 + (1 - t * o.xp.sin(t) / (2 * (1 - o.xp.cos(t)))) / t**2 * (k @ k)
    return o.concat([j_inv @ m[:3, 3], phi])


def inverse(o, m):
    rt = m[:3, :3].T
    top = o.concat([rt, (-(rt @ m[:3, 3]))[:, None]], 1)
    return o.concat([top, m[3:, :]], 0)


def adjoint(o, m):
    r, t = m[:3, :3], m[:3, 3]
    z = r * 0
    return o.concat([o.concat([r, hat(o, t) @ r], 1), o.concat([z, r], 1)], 0)


def dbl(o, a):
    return -(a[0, 0] + a[1, 1] + a[2, 2]) * o.eye(3, a) + a


def dbl2(o, a, b):
    return dbl(o, a) @ dbl(o, b) + dbl(o, b @ a)


def compound(o, s1, s2, t1):
    """4th-order covariance of T1 T2 (the spec's formula, left perturbations)."""
    ad = adjoint(o, t1)
    s2 = ad @ s2 @ ad.T

    def a_of(s):
        pp, rp = s[3:, 3:], s[:3, 3:]
        z = pp * 0
        return o.concat(
            [o.concat([dbl(o, pp), dbl(o, rp + rp.T)], 1), o.concat([z, dbl(o, pp)], 1)], 0
        )

    a1, a2 = a_of(s1), a_of(s2)
    p1, r1, rr1 = s1[3:, 3:], s1[:3, 3:], s1[:3, :3]
    p2, r2, rr2 = s2[3:, 3:], s2[:3, 3:], s2[:3, :3]
    b_rr = dbl2(o, p1, rr2) + dbl2(o, r1.T, r2) + dbl2(o, r1, r2.T) + dbl2(o, rr1, p2)
    b_rp = dbl2(o, p1, r2.T) + dbl2(o, r1.T, p2)
    b_pp = dbl2(o, p1, p2)
    b = o.concat([o.concat([b_rr, b_rp], 1), o.concat([b_rp.T, b_pp], 1)], 0)
    return (
        s1 + s2 + (a1 @ s2 + s2 @ a1.T + a2 @ s1 + s1 @ a2.T) / 12 + b / 4
    )


def nll(o, r, sigma):
    """r^T Sigma^-1 r + log|Sigma| by the Cholesky factor."""
    chol = o.xp.linalg.cholesky(sigma)
    y = o.xp.linalg.solve(sigma, r)
    return (r * y).sum() + 2 * o.xp.log(o.xp.diagonal(chol)).sum()


def windows(steps, window):
    return [(k, w) for w in range(2, min(window, steps) + 1) for k in range(steps - w + 1)]


def loss(xp, kind, outputs, gt_relative, window=5):
    """The loss of `kind` over outputs (B, L, 12) and gt (B, L, 4, 4)."""
    o = Ops(xp)
    batch, steps = outputs.shape[0], outputs.shape[1]
    weights = o.concat([outputs[0, 0, :3] * 0 + 1, outputs[0, 0, :3] * 0 + DEEPVO_ROTATION_WEIGHT])
    is_nll = kind in ("nll", "uvo")
    composes = kind in ("mse-composed", "uvo")
    inc, comp, n_windows = 0, 0, 0
    for b in range(batch):
        poses = [exp_se3(o, outputs[b, i, :6]) for i in range(steps)]
        sigmas = [xp.diag(xp.exp(outputs[b, i, 6:])) for i in range(steps)]
        gts = [gt_relative[b, i] for i in range(steps)]
        for i in range(steps):
            if is_nll:
                r = log_se3(o, poses[i] @ inverse(o, gts[i]))
                inc = inc + nll(o, r, sigmas[i])
            else:
                e = outputs[b, i, :6] - log_se3(o, gts[i])
                inc = inc + (weights * e * e).sum()
        if not composes:
            continue
        for k, w in windows(steps, window):
            t, sigma, t_gt = poses[k], sigmas[k], gts[k]
            for j in range(k + 1, k + w):
                if is_nll:
                    sigma = compound(o, sigma, sigmas[j], t)
                t = t @ poses[j]
                t_gt = t_gt @ gts[j]
            if is_nll:
                comp = comp + nll(o, log_se3(o, t @ inverse(o, t_gt)), sigma)
            else:
                e = log_se3(o, t) - log_se3(o, t_gt)
                comp = comp + (weights * e * e).sum()
            n_windows += 1
    l_inc = inc / (batch * steps)
    l_comp = comp / n_windows if n_windows else 0 * l_inc
    return l_inc + l_comp, l_inc, l_comp


def random_inputs(rng, batch, steps):
    """Outputs as the Rust oracle's test inputs draw them (rho in +-1, phi in
    +-0.3, s in [-3, 0.5]) and ground truth near them, both float32."""
    import numpy as np

    out = np.zeros((batch, steps, 12))
    gt = np.zeros((batch, steps, 4, 4))
    o = Ops(np)
    for b in range(batch):
        for i in range(steps):
            xi = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-0.3, 0.3, 3)])
            out[b, i, :6] = xi
            out[b, i, 6:] = rng.uniform(-3, 0.5, 6)
            noise = np.concatenate([rng.uniform(-0.1, 0.1, 3), rng.uniform(-0.03, 0.03, 3)])
            gt[b, i] = exp_se3(o, noise) @ exp_se3(o, xi)
    assert math.isfinite(out.sum())
    return out.astype(np.float32), gt.astype(np.float32)
