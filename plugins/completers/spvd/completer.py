"""The ``spvd`` completer: conditional sparse point-voxel diffusion, novel points only."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from tactilekit.errors import CheckpointError, InputError
from tactilekit.interfaces import Completer
from tactilekit.types import Belief, TactileCloud

from .preprocess import estimate_normals, normalization

#: The shipped weights, trained on simulated contacts on primitives.
DEFAULT_CHECKPOINT = Path(__file__).parent / "weights" / "spvd-primitives.safetensors"
#: DDIM steps when neither the caller nor the checkpoint says (see docs/completion.md).
DEFAULT_STEPS = 10
#: Where a prior's prediction enters the diffusion when the checkpoint does not say.
DEFAULT_PRIOR_T = 200
#: Contacts beyond this many are subsampled: their voxel means change little, the cost does.
MAX_CONTACTS = 4096


def import_torch():
    """Import torch the way this plugin needs it on a small CPU.

    ``OMP_WAIT_POLICY=PASSIVE`` must be in the environment before torch (its OpenMP
    runtime) loads, or ops stall 10x at random under load on 2 cores; it is set here
    (unless the user chose otherwise) when torch is not loaded yet; entry points that
    import torch earlier should set it themselves. Flushing denormals avoids another
    observed 20x slowdown. Both only change speed, not results beyond rounding.
    """
    if "torch" not in sys.modules:
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    import torch

    torch.set_flush_denormal(True)
    return torch


class SPVDCompleter(Completer):
    """Shape completion by conditional sparse point-voxel diffusion (the paper's SPVD).

    The ``N`` output points are generated anew from noise, conditioned on the measured
    contacts and their normals; the output never contains the inputs. Contacts are
    normalised per sample (``(P - mean) / (lambda * sigma)``, see
    :func:`~tactilekit_plugins.completers.spvd.preprocess.normalization`) and the output
    is mapped back, so the prediction follows the cloud's position and scale.

    Parameters
    ----------
    checkpoint : str or Path, optional
        A ``.safetensors`` checkpoint written by ``train``; None uses the shipped
        ``weights/spvd-primitives.safetensors``.
    steps : int, optional
        DDIM steps; defaults to the checkpoint's recommendation, else 10.
    device : str, optional
        ``"cpu"``, ``"cuda"``, ...; None picks CUDA when available.
    eta : float, optional
        DDIM eta (0 deterministic, 1 DDPM-like); defaults to the checkpoint's, else 0.
    prior : str, optional
        Name of a completer plugin whose prediction seeds the diffusion (SDEdit): its
        samples are noised to step ``prior_t`` and denoised from there, instead of
        starting from pure noise at T. Defaults to the checkpoint's choice; ``"none"``
        starts from noise.
    prior_t : int, optional
        The diffusion step the prior is noised to (0..T-1); larger trusts it less.

    Raises
    ------
    CheckpointError
        The checkpoint is missing, unreadable or of another format or architecture.
    """

    name = "spvd"

    def __init__(
        self,
        checkpoint: str | Path | None = None,
        steps: int | None = None,
        device: str | None = None,
        eta: float | None = None,
        prior: str | None = None,
        prior_t: int | None = None,
    ):
        torch = import_torch()

        from .checkpoint import load_checkpoint
        from .diffusion import Schedule

        if checkpoint is None:
            if not DEFAULT_CHECKPOINT.is_file():
                raise CheckpointError(
                    f"the shipped SPVD weights ({DEFAULT_CHECKPOINT}) are not there yet:"
                    " train a model with `tactilekit train` and pass checkpoint=PATH"
                )
            checkpoint = DEFAULT_CHECKPOINT
        if device is None:
            device = "cuda" if torch.cuda.is_available() else "cpu"
        try:
            self.device = torch.device(device)
        except (RuntimeError, TypeError):
            raise InputError(f"unknown torch device {device!r}") from None
        if self.device.type == "cuda" and not torch.cuda.is_available():
            raise InputError("device 'cuda' was asked for but CUDA is not available here")
        self.checkpoint_path = Path(checkpoint)
        ck = load_checkpoint(checkpoint, device=self.device)
        self.model = ck.model
        self.config = ck.config
        self.lam = ck.lam
        self.scale_mode = ck.scale
        self.train_step = ck.step
        self.clip_x0 = ck.sampler.get("clip_x0", 8.0)
        cfg = ck.config
        self.schedule = Schedule(cfg.T, cfg.beta_start, cfg.beta_end)
        chosen = steps if steps is not None else ck.sampler.get("steps", DEFAULT_STEPS)
        if not isinstance(chosen, (int, np.integer)) or not 1 <= int(chosen) <= self.schedule.T:
            raise InputError(
                f"DDIM steps must be an integer in 1..{self.schedule.T}, got {chosen!r}"
            )
        self.steps = int(chosen)
        eta = float(ck.sampler.get("eta", 0.0) if eta is None else eta)
        if not 0.0 <= eta <= 1.0:
            raise InputError(f"DDIM eta must be in [0, 1], got {eta}")
        self.eta = eta
        prior = ck.sampler.get("prior") if prior is None else prior
        self.prior_name = None if prior in (None, "", "none") else str(prior)
        t_prior = ck.sampler.get("prior_t", DEFAULT_PRIOR_T) if prior_t is None else prior_t
        if not isinstance(t_prior, (int, np.integer)) or not 0 <= t_prior < self.schedule.T:
            raise InputError(
                f"prior_t must be an integer in 0..{self.schedule.T - 1}, got {t_prior!r}"
            )
        self.prior_t = int(t_prior)
        self.prior: Completer | None = None
        if self.prior_name is not None:
            if self.prior_name == self.name:
                raise InputError("spvd cannot be its own prior")
            from tactilekit.plugins import create

            self.prior = create("completer", self.prior_name)

    def _predict(
        self, cloud: TactileCloud, n_points: int, n_samples: int, rng: np.random.Generator
    ) -> Belief:
        """The first of ``n_samples`` samples of ``n_points`` points, batched.

        ``points`` is the first sample, ``normals`` are by local PCA oriented away from
        the centroid, ``samples`` all of them when n_samples > 1. The same ``rng`` state
        gives the same belief.
        """
        import torch

        from .diffusion import ddim_sample

        points, normals = cloud.points, cloud.normals
        seed = int(rng.integers(0, 2**63 - 1))
        if len(points) > MAX_CONTACTS:
            keep = np.sort(np.random.default_rng(seed).choice(len(points), MAX_CONTACTS, False))
            points, normals = points[keep], normals[keep]
        mean, scale = normalization(points, self.lam, self.scale_mode)

        dev = self.device
        cp = torch.as_tensor((points - mean) / scale, dtype=torch.float32, device=dev)
        cn = torch.as_tensor(normals, dtype=torch.float32, device=dev)
        m = cp.shape[0]
        cp, cn = cp.repeat(n_samples, 1), cn.repeat(n_samples, 1)
        cb = torch.arange(n_samples, device=dev).repeat_interleave(m)
        generator = torch.Generator().manual_seed(seed)
        model = self.model
        x_start, prior_time = None, 0.0
        if self.prior is not None:
            pb = self.prior.complete(cloud, n_points, n_samples, rng=np.random.default_rng(seed))
            prior_time = pb.info["time_s"]
            init = pb.samples if pb.samples is not None else pb.points[None]
            init = np.broadcast_to(init, (n_samples, n_points, 3))
            x_start = torch.as_tensor((init - mean) / scale, dtype=torch.float32, device=dev)

        def denoise(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
            return model(x, t, cp, cn, cb)

        t1 = time.perf_counter()
        with torch.inference_mode():
            x = ddim_sample(
                denoise,
                self.schedule,
                (n_samples, n_points, 3),
                steps=self.steps,
                eta=self.eta,
                generator=generator,
                device=dev,
                clip_x0=self.clip_x0,
                x_start=x_start,
                t_start=self.prior_t if x_start is not None else None,
            )
        sampling_time = time.perf_counter() - t1
        samples = x.double().cpu().numpy() * scale + mean
        first = samples[0]
        belief_normals = estimate_normals(first) if n_points >= 3 else None
        info: dict[str, Any] = {
            "checkpoint": str(self.checkpoint_path),
            "train_step": self.train_step,
            "device": str(dev),
            "steps": self.steps,
            "eta": self.eta,
            "prior": self.prior_name,
            "prior_t": self.prior_t if self.prior_name else None,
            "prior_time_s": prior_time,
            "n_contacts": int(m),
            "normalization": {
                "mean": mean.tolist(),
                "scale": float(scale),
                "lambda": self.lam,
                "kind": self.scale_mode,
            },
            "seed": seed,
            "sampling_time_s": sampling_time,
            "time_per_step_s": sampling_time / self.steps,
        }
        return Belief(
            points=first,
            normals=belief_normals,
            samples=samples if n_samples > 1 else None,
            info=info,
        )
