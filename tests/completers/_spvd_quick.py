"""What the SPVD completer and training tests share: a tiny network and a trivial task.

The test modules import it by name: pytest puts this folder on ``sys.path``.
"""

import numpy as np
from tactilekit_plugins.completers.spvd.model import SPVDConfig

from tactilekit.testing import sphere_patch_cloud

#: A network small enough to train for a few steps in a test.
TINY = SPVDConfig(widths=(8, 16, 16), groups=4, time_dim=16, voxel_size=0.2)
#: Training options of a quick run on :class:`BallSource`: 64 points, no augmentation,
#: no saves but the last; each test module adds its logging and validation.
QUICK_RECIPE = dict(
    n_points=64,
    rotate=False,
    noise_max=0.0,
    normal_noise=0.0,
    save_every=1000,
    warmup=0.02,
)


class BallSource:
    """Trivially learnable: ``n`` times the same 64 points of a 3 cm ball, touched on one cap."""

    def __init__(self, n: int = 16):
        rng = np.random.default_rng(0)
        self.cloud = sphere_patch_cloud(rng, n=120, cap=1.2)
        u = rng.normal(size=(64, 3))
        self.normals = u / np.linalg.norm(u, axis=1, keepdims=True)
        self.points = np.array([0.5, 0.0, 0.03]) + 0.03 * self.normals
        self.n = n

    def __len__(self):
        return self.n

    def get(self, index, rng):
        return self.cloud, self.points, self.normals


class Killed(Exception):
    """Raised from a progress callback to stop a training run as a crash would."""
