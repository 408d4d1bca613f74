"""Suite-wide settings: one torch thread (the models in tests are tiny; on a loaded 2-core
machine extra threads make them many times slower, never faster)."""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

try:
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover - torch is a core dependency
    pass
