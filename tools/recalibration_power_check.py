#!/usr/bin/env python3
# Can a per-axis power recalibration (sigma' = c * sigma^p, c and p fitted by
# the Gaussian NLL of validation 12-13) bring the step coverage into issue
# 27's bands where a per-axis scale (p = 1, mean z^2 = 1 on validation)
# cannot? Scores both on test 14-17 and the unseen world from the
# reproduction's committed predictions (docs/CALIBRATION.md):
#
#   python3 tools/recalibration_power_check.py [RUN] [REPRODUCTION_DIR]
#
# RUN: uvo-seed3 (default), uvo-seed1, ...; REPRODUCTION_DIR: docs/reproduction.
# Errors e = Log(T_true T_est^-1) per step, tangent [rho; phi]; the network's
# step covariances are diagonal. Needs numpy only.
import numpy as np, sys

CHI2_6_95 = 12.591587243743977


def spearman(a, b):
    ra = np.argsort(np.argsort(a)).astype(float)
    rb = np.argsort(np.argsort(b)).astype(float)
    return np.corrcoef(ra, rb)[0, 1]
def load_poses(p):
    a = np.loadtxt(p).reshape(-1, 3, 4)
    T = np.tile(np.eye(4), (len(a), 1, 1)); T[:, :3, :] = a; return T
def so3_log(R):
    c = np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1, 1); th = np.arccos(c)
    w = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], 1)
    k = np.where(th < 1e-8, 0.5, th / (2 * np.sin(np.maximum(th, 1e-12))))
    return w * k[:, None]
def hat(w):
    z = np.zeros(len(w)); return np.stack([np.stack([z, -w[:, 2], w[:, 1]], 1), np.stack([w[:, 2], z, -w[:, 0]], 1), np.stack([-w[:, 1], w[:, 0], z], 1)], 1)
def se3_log(T):
    phi = so3_log(T[:, :3, :3]); th = np.linalg.norm(phi, axis=1); W = hat(phi)
    a = np.where(th < 1e-6, 1 / 12, (1 - th * np.sin(th) / (2 * (1 - np.cos(np.maximum(th, 1e-6))))) / np.maximum(th, 1e-6) ** 2)
    Vinv = np.eye(3) - 0.5 * W + a[:, None, None] * W @ W
    rho = np.einsum('nij,nj->ni', Vinv, T[:, :3, 3]); return np.concatenate([rho, phi], 1)
def steps(T): return np.linalg.inv(T[:-1]) @ T[1:]
def errors(est_dir, gt_dir, names):
    E, S = [], []
    for n in names:
        Te, Tg = steps(load_poses(f'{est_dir}/{n}.txt')), steps(load_poses(f'{gt_dir}/{n}.txt'))
        E.append(se3_log(Tg @ np.linalg.inv(Te)))
        c = np.loadtxt(f'{est_dir}/{n}_cov.txt')
        diagonal = [0, 6, 11, 15, 18, 20]  # in the row-major upper triangle
        S.append(np.sqrt(c[:, diagonal]))
    return np.concatenate(E), np.concatenate(S)
def fit_power(e, s):
    best = None
    for p in np.linspace(0.2, 3.0, 57):
        t = s ** p; c2 = np.mean((e / t) ** 2); nll = np.mean(np.log(c2 * t * t))
        if best is None or nll < best[0]: best = (nll, p, np.sqrt(c2))
    return best[1], best[2]
def score(e, s, tag):
    z = e / s; cov1 = np.mean(np.abs(z) < 1, 0) * 100; cov2 = np.mean(np.abs(z) < 2, 0) * 100
    nees = np.sum(z ** 2, 1); sp = [spearman(s[:, i], np.abs(e[:, i])) for i in range(6)]
    nll = np.mean(np.sum(0.5 * z ** 2 + np.log(s) + 0.5 * np.log(2 * np.pi), 1))
    print(f"{tag:14s} 1s {' '.join(f'{x:5.1f}' for x in cov1)} | 2s {' '.join(f'{x:5.1f}' for x in cov2)} | NEES {nees.mean():6.2f} in95 {np.mean(nees < CHI2_6_95)*100:5.1f} | NLL {nll:7.2f} | Spearman rho_z {sp[2]:.2f} phi_y {sp[4]:.2f}")
run = sys.argv[1] if len(sys.argv) > 1 else 'uvo-seed3'
root = sys.argv[2] if len(sys.argv) > 2 else 'docs/reproduction'
ev, sv = errors(f'{root}/predictions/{run}/val', f'{root}/gt', ['12', '13'])
et, st = errors(f'{root}/predictions/{run}/test', f'{root}/gt', ['14', '15', '16', '17'])
eu, su = errors(f'{root}/predictions/{run}/unseen', f'{root}/gt-unseen', ['00', '01', '02', '03'])
scale = np.sqrt(np.mean((ev / sv) ** 2, 0))
pw = [fit_power(ev[:, i], sv[:, i]) for i in range(6)]
P = np.array([p for p, _ in pw]); C = np.array([c for _, c in pw])
print(run, 'scale', np.round(scale, 2), 'power p', np.round(P, 2))
for name, e, s in [('test', et, st), ('unseen', eu, su)]:
    score(e, s, f'{name} raw')
    score(e, s * scale, f'{name} scale')
    score(e, C * s ** P, f'{name} power')
