#!/usr/bin/env python3
"""An encoder of `uvo pretrain-flow` (ENCODER.safetensors, batch-norm layout) as
the PyTorch learnability study's `model.cnn` state dict (`--init-encoder` of
its learn.py, `--norm batch`), for the engine-vs-PyTorch learning curves of
docs/LEARNING.md. One-off cross-check tool; needs torch and numpy.

    python3 tools/encoder_to_study.py runs/flow-small/encoder.safetensors enc.pt
"""
import json, struct, sys
import numpy as np, torch
src, dst = sys.argv[1:3]
f = open(src, 'rb'); n = struct.unpack('<Q', f.read(8))[0]; h = json.loads(f.read(n)); base = 8 + n
raw = open(src, 'rb').read()
def get(k):
    m = h[k]; a, b = m['data_offsets']; dt = {'F32': np.float32, 'I64': np.int64}[m['dtype']]
    return torch.from_numpy(np.frombuffer(raw[base + a: base + b], dtype=dt).reshape(m['shape']).copy())
layers = ['conv1', 'conv2', 'conv3', 'conv3_1', 'conv4', 'conv4_1', 'conv5', 'conv5_1', 'conv6']
sd = {}
for i, l in enumerate(layers):
    sd[f'{3*i}.weight'] = get(f'encoder.{l}.weight')
    for part in ['weight', 'bias', 'running_mean', 'running_var', 'num_batches_tracked']:
        sd[f'{3*i+1}.{part}'] = get(f'encoder.{l}.bn.{part}')
torch.save(sd, dst); print('wrote', dst, len(sd), 'tensors')
