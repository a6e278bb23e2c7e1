"""Synthetic four-view descriptors for the retrieval tests (tests/method, tests/eval, tests/core)."""
import numpy as np


def unit(x):
    return (x / np.linalg.norm(x, axis=-1, keepdims=True)).astype(np.float32)


def random_desc(P, D=32, seed=0):
    return unit(np.random.default_rng(seed).normal(size=(P, 4, D)))


def revisit(desc, t, s, q, noise=0.05, seed=1):
    """Make panorama s a revisit of t under cyclic shift q: z_s^{(v+q)%4} ~ z_t^v."""
    rng = np.random.default_rng(seed)
    for v in range(4):
        desc[s, (v + q) % 4] = unit(desc[t, v] + noise * rng.normal(size=desc.shape[2]))
    return desc
