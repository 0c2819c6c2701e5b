"""The ``spvd`` completer: conditional sparse point-voxel diffusion, novel points only."""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from tactilekit.errors import CheckpointError, InputError
from tactilekit.interfaces import Completer
from tactilekit.types import Belief, TactileCloud

from .preprocess import estimate_normals, normalization

#: The shipped default weights, trained on simulated contacts on primitives and sampled
#: from the superquadric fit (SDEdit): the best in the exploration loop on primitives.
DEFAULT_CHECKPOINT = Path(__file__).parent / "weights" / "spvd-primitives.safetensors"
#: The noise-start weights of the ``spvd-noise`` completer: the long run's EMA distilled
#: into one network call from pure noise (the paper's sampler); better on shapes beyond
#: primitives (docs/completion.md, "The noise-start completer", "Distilled").
NOISE_CHECKPOINT = Path(__file__).parent / "weights" / "spvd-noise.safetensors"
#: Their teacher: the long run's EMA itself, 6 DPM-Solver++ steps from noise; what
#: training continues from and what distillation starts from.
NOISE_TEACHER_CHECKPOINT = Path(__file__).parent / "weights" / "spvd-noise-teacher.safetensors"
#: DDIM steps when neither the caller nor the checkpoint says (see docs/completion.md).
DEFAULT_STEPS = 10
#: DPM-Solver++(2M) steps per DDIM step of the same quality (measured, docs/completion.md).
DPM_STEP_RATIO = 0.4
#: Where a prior's prediction enters the diffusion when the checkpoint does not say.
DEFAULT_PRIOR_T = 200
#: The prior of ``sampler="prior"`` when neither the caller nor the checkpoint names one.
DEFAULT_PRIOR = "superquadric"
#: Where the diffusion starts: ``"noise"`` (pure noise at T, the paper's sampler) or
#: ``"prior"`` (a prior completer's fit noised to ``prior_t``, SDEdit).
SAMPLERS = ("noise", "prior")
#: Contacts beyond this many are subsampled: their voxel means change little, the cost does.
MAX_CONTACTS = 4096
#: The solver when neither the caller nor the checkpoint says (see docs/completion.md).
DEFAULT_SOLVER = "dpm++2m"
#: Falloff of the contacts' pull on the generated surface, in normalised units (the RMS
#: radius of the contacts about their mean): see :func:`.contacts.pull_to_contacts`.
DEFAULT_CONTACT_SIGMA = 0.2
#: Contacts beyond this many are subsampled for the pull: a point's move averages its
#: 24 nearest contacts, which a dense strip crowds within a millimetre or two anyway,
#: and each pass fits a plane at every contact.
MAX_PULL_CONTACTS = 2048
#: Measure-and-move passes of that pull when neither the caller nor the checkpoint says.
CONTACT_ITERATIONS = 3
#: Largest classifier-free guidance scale accepted: beyond it samples only degrade.
MAX_GUIDANCE = 10.0
#: Most diffusion samples pooled into one returned sample.
MAX_POOL = 16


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
        A ``.safetensors`` checkpoint written by ``train``; None uses the completer's
        shipped weights (:attr:`default_checkpoint`: ``weights/spvd-primitives`` for
        ``spvd``, ``weights/spvd-noise`` for ``spvd-noise``).
    steps : int, optional
        Denoising steps (network calls); defaults to the checkpoint's recommendation,
        else 10. A checkpoint that names no solver recommends DDIM steps: DPM-Solver++
        then takes :data:`DPM_STEP_RATIO` of them, rounded up (4 on the quadratic grid
        match 10 DDIM steps: docs/completion.md, "Solvers and steps").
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
    sampler : str, optional
        ``"noise"`` (the same as ``prior="none"``) or ``"prior"`` (start from ``prior``,
        else the checkpoint's, else :data:`DEFAULT_PRIOR`); None leaves it to ``prior``.
    solver : str, optional
        ``"ddim"`` or ``"dpm++2m"`` (DPM-Solver++(2M): better with few steps); defaults
        to the checkpoint's, else :data:`DEFAULT_SOLVER` (DDIM when ``eta > 0``).
    spacing : str, optional
        The steps' grid, ``"linear"`` or ``"quadratic"``; defaults to the checkpoint's,
        else quadratic for DPM-Solver++ and linear for DDIM.
    guidance : float, optional
        Classifier-free guidance scale (0..:data:`MAX_GUIDANCE`); 1 (the default unless
        the checkpoint says otherwise) is the plain conditional model, anything else
        costs a second network call per step and needs a checkpoint trained with
        condition dropout.
    contact_sigma : float, optional
        Make the surface pass through the contacts: the output is deformed smoothly
        toward them (:func:`~.contacts.pull_to_contacts`, falloff ``contact_sigma``
        in normalised units; defaults to the checkpoint's, else
        :data:`DEFAULT_CONTACT_SIGMA`); 0 turns it off. Points move along the local
        surface normal, so none becomes a contact.
    contact_iterations : int, optional
        Measure-and-move passes of that pull (1..20); defaults to the checkpoint's,
        else :data:`CONTACT_ITERATIONS`.
    contact_t : int, optional
        Also apply that pull to the x0 estimate of every denoising step at ``t <=
        contact_t`` (the next steps then denoise from the corrected shape); default 0:
        only to the final output.
    pool : int, optional
        Diffusion samples pooled into each returned sample (default 1: none). Each
        returned sample is ``n_points`` points drawn at random from the union of
        ``pool`` independent samples of ``n_points`` each, all drawn in one batch (the
        cost grows ``pool`` times): points of the posterior over surfaces rather than
        one of its surfaces. Where the samples disagree (the untouched side) the pooled
        belief covers each of them, which lowers the Chamfer to the true surface
        (``spvd-noise`` on the held-out models: 7.97 -> 7.41 mm at 4) and thickens the
        surface there.

    Raises
    ------
    CheckpointError
        The checkpoint is missing, unreadable or of another format or architecture.
    """

    name = "spvd"
    #: The weights used when no checkpoint is given.
    default_checkpoint: ClassVar[Path] = DEFAULT_CHECKPOINT

    def __init__(
        self,
        checkpoint: str | Path | None = None,
        steps: int | None = None,
        device: str | None = None,
        eta: float | None = None,
        prior: str | None = None,
        prior_t: int | None = None,
        sampler: str | None = None,
        solver: str | None = None,
        spacing: str | None = None,
        guidance: float | None = None,
        contact_sigma: float | None = None,
        contact_t: int | None = None,
        pool: int | None = None,
        contact_iterations: int | None = None,
    ):
        torch = import_torch()

        from .checkpoint import load_checkpoint
        from .diffusion import SOLVERS, SPACINGS, Schedule

        if checkpoint is None:
            if not self.default_checkpoint.is_file():
                raise CheckpointError(
                    f"the shipped SPVD weights ({self.default_checkpoint}) are not there"
                    " yet: train a model with `tactilekit train` and pass checkpoint=PATH"
                )
            checkpoint = self.default_checkpoint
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
        eta = float(ck.sampler.get("eta", 0.0) if eta is None else eta)
        if not 0.0 <= eta <= 1.0:
            raise InputError(f"DDIM eta must be in [0, 1], got {eta}")
        self.eta = eta
        if sampler is not None and sampler not in SAMPLERS:
            raise InputError(f"unknown sampler {sampler!r}; known: {', '.join(SAMPLERS)}")
        if sampler == "noise":
            if prior not in (None, "none"):
                raise InputError(f"sampler 'noise' starts from noise, not from prior {prior!r}")
            prior = "none"
        if sampler == "prior" and prior in ("", "none"):
            raise InputError("sampler 'prior' needs a prior completer, not prior='none'")
        prior = ck.sampler.get("prior") if prior is None else prior
        if sampler == "prior" and prior in (None, "", "none"):
            prior = DEFAULT_PRIOR
        self.prior_name = None if prior in (None, "", "none") else str(prior)
        t_prior = ck.sampler.get("prior_t", DEFAULT_PRIOR_T) if prior_t is None else prior_t
        if not isinstance(t_prior, (int, np.integer)) or not 0 <= t_prior < self.schedule.T:
            raise InputError(
                f"prior_t must be an integer in 0..{self.schedule.T - 1}, got {t_prior!r}"
            )
        self.prior_t = int(t_prior)
        self.prior: Completer | None = None
        if self.prior_name is not None:
            if self.prior_name in ("spvd", "spvd-noise", self.name):
                raise InputError(f"{self.name} cannot have spvd as its own prior")
            from tactilekit.plugins import create

            self.prior = create("completer", self.prior_name)
        if solver is None:  # DPM-Solver++ is deterministic: an eta > 0 asks for DDIM
            solver = ck.sampler.get("solver", DEFAULT_SOLVER if self.eta == 0 else "ddim")
        if solver not in SOLVERS:
            raise InputError(f"unknown solver {solver!r}; known: {', '.join(SOLVERS)}")
        if solver != "ddim" and self.eta != 0.0:
            raise InputError(f"the {solver} solver is deterministic: eta must be 0, got {eta}")
        self.solver = str(solver)
        chosen = steps if steps is not None else ck.sampler.get("steps", DEFAULT_STEPS)
        if steps is None and "solver" not in ck.sampler and self.solver != "ddim":
            chosen = max(1, math.ceil(DPM_STEP_RATIO * int(chosen)))  # DDIM's -> DPM's
        if not isinstance(chosen, (int, np.integer)) or not 1 <= int(chosen) <= self.schedule.T:
            raise InputError(
                f"sampler steps must be an integer in 1..{self.schedule.T}, got {chosen!r}"
            )
        self.steps = int(chosen)
        default_spacing = "linear" if self.solver == "ddim" else "quadratic"
        spacing = ck.sampler.get("spacing", default_spacing) if spacing is None else spacing
        if spacing not in SPACINGS:
            raise InputError(f"unknown step spacing {spacing!r}; known: {', '.join(SPACINGS)}")
        self.spacing = str(spacing)
        w = ck.sampler.get("guidance", 1.0) if guidance is None else guidance
        if not isinstance(w, (int, float, np.floating)) or not 0.0 <= w <= MAX_GUIDANCE:
            raise InputError(f"guidance must be a number in 0..{MAX_GUIDANCE:g}, got {w!r}")
        self.guidance = float(w)
        sig = ck.sampler.get("contact_sigma", DEFAULT_CONTACT_SIGMA)
        sig = sig if contact_sigma is None else contact_sigma
        if not isinstance(sig, (int, float, np.floating)) or not 0.0 <= sig <= 10.0:
            raise InputError(f"contact_sigma must be a number in 0..10, got {sig!r}")
        self.contact_sigma = float(sig)
        it = ck.sampler.get("contact_iterations", CONTACT_ITERATIONS)
        it = it if contact_iterations is None else contact_iterations
        if not isinstance(it, (int, np.integer)) or not 1 <= it <= 20:
            raise InputError(f"contact_iterations must be an integer in 1..20, got {it!r}")
        self.contact_iterations = int(it)
        ct = 0 if contact_t is None else contact_t
        if not isinstance(ct, (int, np.integer)) or not 0 <= ct < self.schedule.T:
            raise InputError(
                f"contact_t must be an integer in 0..{self.schedule.T - 1}, got {ct!r}"
            )
        self.contact_t = int(ct)
        pool = 1 if pool is None else pool
        if not isinstance(pool, (int, np.integer)) or not 1 <= pool <= MAX_POOL:
            raise InputError(f"pool must be an integer in 1..{MAX_POOL}, got {pool!r}")
        self.pool = int(pool)

    def _predict(
        self, cloud: TactileCloud, n_points: int, n_samples: int, rng: np.random.Generator
    ) -> Belief:
        """The first of ``n_samples`` samples of ``n_points`` points, batched.

        ``points`` is the first sample, ``normals`` are by local PCA oriented away from
        the centroid, ``samples`` all of them when n_samples > 1. The same ``rng`` state
        gives the same belief. With ``pool`` > 1, ``n_samples * pool`` diffusion samples
        are drawn and each returned sample pools ``pool`` of them.
        """
        import torch

        from .contacts import pull_to_contacts
        from .diffusion import ddim_sample
        from .model import empty_condition

        points, normals = cloud.points, cloud.normals
        seed = int(rng.integers(0, 2**63 - 1))
        n_returned, n_samples = n_samples, n_samples * self.pool
        if n_samples > self.max_samples:
            raise InputError(
                f"{n_returned} samples pooling {self.pool} each are {n_samples} diffusion"
                f" samples; at most {self.max_samples} in one call"
            )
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

        empty = empty_condition(dev)

        def uncond(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
            return model(x, t, *empty)

        contacts_n = cp[:m].double().cpu().numpy()
        normals_n = np.asarray(normals, np.float64)  # a uniform scale keeps normals
        if m > MAX_PULL_CONTACTS:
            keep = np.random.default_rng(seed).choice(m, MAX_PULL_CONTACTS, replace=False)
            contacts_n, normals_n = contacts_n[keep], normals_n[keep]

        def pulled(x0: np.ndarray) -> np.ndarray:
            sig, it, nrm = self.contact_sigma, self.contact_iterations, normals_n
            return np.stack([pull_to_contacts(s, contacts_n, sig, it, normals=nrm) for s in x0])

        def x0_fn(x0: torch.Tensor, t: int) -> torch.Tensor:
            # Steps 0 < t <= contact_t only: the output itself is pulled after the loop
            # (so also with one step, whose only t is the start).
            if not 0 < t <= self.contact_t:
                return x0
            moved = pulled(x0.double().cpu().numpy())
            return torch.as_tensor(moved, dtype=x0.dtype, device=x0.device)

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
                guidance=self.guidance,
                uncond=uncond if self.guidance != 1.0 else None,
                solver=self.solver,
                spacing=self.spacing,
                x0_fn=x0_fn if self.contact_sigma > 0 and self.contact_t > 0 else None,
            )
        x = x.double().cpu().numpy()
        if self.contact_sigma > 0:
            x = pulled(x)
        sampling_time = time.perf_counter() - t1
        samples = x * scale + mean
        if self.pool > 1:
            samples = pool_samples(samples, self.pool, np.random.default_rng(seed))
        first = samples[0]
        belief_normals = estimate_normals(first) if n_points >= 3 else None
        info: dict[str, Any] = {
            "checkpoint": str(self.checkpoint_path),
            "train_step": self.train_step,
            "device": str(dev),
            "steps": self.steps,
            "eta": self.eta,
            "solver": self.solver,
            "spacing": self.spacing,
            "guidance": self.guidance,
            "contact_sigma": self.contact_sigma,
            "contact_iterations": self.contact_iterations,
            "contact_t": self.contact_t,
            "prior": self.prior_name,
            "prior_t": self.prior_t if self.prior_name else None,
            "prior_time_s": prior_time,
            "pool": self.pool,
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
            samples=samples if n_returned > 1 else None,
            info=info,
        )


def pool_samples(samples: np.ndarray, pool: int, rng: np.random.Generator) -> np.ndarray:
    """Pool consecutive groups of ``pool`` samples into one each.

    Parameters
    ----------
    samples : (k * pool, n, 3) float64
    pool : int
    rng : numpy.random.Generator
        Picks which points of each group's union are kept.

    Returns
    -------
    (k, n, 3) float64
        Each row ``n`` points drawn without replacement from the union of its group's
        ``pool * n`` points, so every sample of the group keeps about ``n / pool``.
    """
    k, n = len(samples) // pool, samples.shape[1]
    groups = samples.reshape(k, pool * n, 3)
    keep = np.stack([np.sort(rng.choice(pool * n, n, replace=False)) for _ in range(k)])
    return np.take_along_axis(groups, keep[:, :, None], axis=1)


class SPVDNoiseCompleter(SPVDCompleter):
    """``spvd`` with the noise-start weights (:data:`NOISE_CHECKPOINT`) by default.

    The same model and options; its shipped weights sample the paper's way, from pure
    noise, in one network call (the long run's EMA, 6 DPM-Solver++ steps, distilled into
    one: :data:`NOISE_TEACHER_CHECKPOINT` is the teacher), then a wide pull onto the
    contacts (sigma 0.5, 10 passes). They are better than ``spvd``'s superquadric-seeded
    default on shapes beyond primitives (held-out models 7.57 against 10.79 mm; 7.41
    with ``pool=4``) and worse inside the exploration loop on the benchmark's primitives
    (docs/completion.md). More ``steps`` than the one it was distilled for are worse.
    """

    name = "spvd-noise"
    default_checkpoint: ClassVar[Path] = NOISE_CHECKPOINT
