"""Training loop for the SPVD completer: resumable, logged, safetensors checkpoints.

``train(dataset_root, out_dir, ...)`` reads a ``tactilekit generate`` dataset (or any
:class:`~.synthetic.SampleSource`, e.g. :class:`~.synthetic.SyntheticSource`), applies
the paper's augmentations per sample and optimises the DDPM loss (weighted per step,
EDM-style by default) with Adam, a one-cycle learning rate (linear warm-up, cosine
decay) and gradient-norm clipping at 10. It keeps an exponential moving average (EMA)
of the weights, which is what ships and what is sampled from, and drops each sample's
contacts with probability ``cond_drop`` so the model also learns the unconditional
prediction that classifier-free guidance needs.

Every ``save_every`` steps it writes, atomically, ``out_dir/last.safetensors`` (training
weights + EMA + Adam state: what ``resume`` reads) and ``out_dir/model.safetensors``
(the EMA weights only: what ``SPVDCompleter(checkpoint=...)`` reads), and appends JSON
lines to ``out_dir/train.jsonl``; every ``val_every`` steps it also samples the EMA
model from noise on a fixed validation subset and logs the mean Chamfer, keeping the
best checkpoint as ``out_dir/best.safetensors``. Randomness is a pure function of
``(seed, step)``, so a resumed run draws the same batches it would have drawn without
the interruption.
"""

from __future__ import annotations

import copy
import json
import math
import os
import shutil
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from tactilekit.errors import CheckpointError, ExecutionError, InputError
from tactilekit.transforms import random_rotations

from .preprocess import check_cloud, normalization
from .synthetic import DatasetSource, SampleSource, SyntheticSource

LAST = "last.safetensors"
FINAL = "model.safetensors"
LOG = "train.jsonl"
BEST = "best.safetensors"


@dataclass
class TrainOptions:
    """Everything about a run besides the data, the length and the optimiser basics.

    Attributes
    ----------
    n_points : int
        Generated (target) points per sample.
    lam : float
        Normalisation lambda (stored in the checkpoint; inference uses the same).
    scale : str
        Normalisation scale definition, ``"rms-norm"`` or ``"std-norm"``.
    max_contacts : int
        Contacts kept per sample (random subset above that).
    noise_max : float
        Contact noise: sigma uniform in [0, noise_max] per sample, metres.
    normal_noise : float
        Std of the Gaussian added to each normal before renormalising.
    rotate : bool
        Random rotation of contacts, normals and target (the same one).
    truncate : bool
        Extra random reverse-chronological truncation (0-90 %) on top of the source's.
    warmup : float
        Fraction of the steps spent warming the learning rate up (from lr / 25).
    final_lr : float
        Learning rate at the end, as a fraction of ``lr``.
    grad_clip : float
        Gradient-norm clip.
    save_every, log_every, val_every : int
        Checkpoint, log and validation periods in steps (0 disables validation).
    val_samples : int
        Fixed validation samples (from the source's 'val' split when it has one).
    max_time : float, optional
        Stop (saving first) after this many seconds of this call.
    device : str, optional
        None picks CUDA when available.
    threads : int, optional
        ``torch.set_num_threads`` for this process.
    sampler_steps, sampler_eta, clip_x0 : int, float, float
        Sampler defaults written into the checkpoint for the completer.
    t_max : int, optional
        Train on diffusion steps 0..t_max only (and validate there): for a model that
        samples from a prior noised to at most that step.
    sampler_prior : str, optional
        Prior completer written into the checkpoint's sampler defaults (with ``t_max`` as
        its step).
    ema_decay : float
        Decay of the weights' EMA (0 keeps none: the training weights ship). The
        effective decay is ``min(ema_decay, (1 + n) / (10 + n))`` after n updates, so a
        young average is not dominated by the initial weights.
    cond_drop : float
        Probability of dropping a sample's contacts (the unconditional case of
        classifier-free guidance).
    loss_weight : str
        Per-step loss weight: ``"eps"`` (plain), ``"min-snr"`` or ``"edm"`` (see
        :func:`~.diffusion.loss_weights`).
    snr_gamma : float
        Gamma of ``"min-snr"``.
    val_chamfer_samples : int
        Validation clouds completed from noise (the paper's sampler) at every
        validation, for the mean Chamfer (0 skips it).
    val_steps : int
        DDIM steps of that sampler.
    distill : str, optional
        A teacher checkpoint: train a student to reproduce, in ``distill_steps`` steps,
        the teacher's sample from the same noise with the teacher's own sampler (its
        checkpoint's solver, steps and spacing; :func:`~.diffusion.distillation_loss`)
        instead of the denoising loss. The student starts from the teacher's weights
        unless ``init`` says otherwise, must have its architecture, and ships with the
        teacher's sampler settings at ``distill_steps`` steps; ``cond_drop``,
        ``loss_weight`` and ``t_max`` do not apply, and the validation Chamfer samples
        the student as it ships.
    distill_steps : int
        The student's steps.
    tune_sampler : bool
        Fine-tune the few-step sampler of ``init`` (or of the resumed run) on the true
        surfaces instead of the denoising loss: each step samples from noise with the
        checkpoint's own sampler, gradients through every network call, and the loss
        is :func:`~.diffusion.surface_loss`, the evaluation's Chamfer distance to the
        target points plus ``contact_weight`` times the contacts' distance to the
        sample. The sampler must be a trajectory from noise (no prior, guidance or
        DDIM noise) and ships unchanged; ``cond_drop``, ``loss_weight`` and ``t_max``
        do not apply. Cheap only for a sampler of 1-2 steps (a distilled one).
    contact_weight : float
        Weight of the contacts' term under ``tune_sampler``.
    density_weight : float
        Weight of the density-aware Chamfer term under ``tune_sampler``
        (:func:`~.diffusion.surface_loss`): the plain Chamfer alone teaches the sampler to
        pile its points onto the measured patches.
    contact_relative : bool
        Under ``tune_sampler``, count only each contact's distance to the sample beyond
        the true surface's own points' distance to it, so a sample need not be denser
        on the contacts than the truth is.
    transport_weight : float
        Weight of the optimal-transport term under ``tune_sampler``
        (:func:`~.diffusion.transport_cost`): a one-to-one matching to the true
        surface, which a pile cannot satisfy.
    """

    n_points: int = 2048
    lam: float = 1.0
    scale: str = "rms-norm"
    max_contacts: int = 1024
    noise_max: float = 0.003
    normal_noise: float = 0.05
    rotate: bool = True
    truncate: bool = False
    warmup: float = 0.05
    final_lr: float = 1e-3
    grad_clip: float = 10.0
    save_every: int = 100
    log_every: int = 10
    val_every: int = 500
    val_samples: int = 32
    max_time: float | None = None
    device: str | None = None
    threads: int | None = None
    sampler_steps: int = 10
    sampler_eta: float = 0.0
    clip_x0: float = 8.0
    t_max: int | None = None
    sampler_prior: str | None = None
    ema_decay: float = 0.999
    cond_drop: float = 0.1
    loss_weight: str = "edm"
    snr_gamma: float = 5.0
    val_chamfer_samples: int = 8
    val_steps: int = 10
    distill: str | None = None
    distill_steps: int = 3
    tune_sampler: bool = False
    contact_weight: float = 1.0
    density_weight: float = 0.0
    contact_relative: bool = False
    transport_weight: float = 0.0


@dataclass
class TrainResult:
    """What a call to :func:`train` did.

    Attributes
    ----------
    step, total_steps : int
        Steps done so far (over all resumed calls) and planned.
    finished : bool
        Whether ``step == total_steps`` (False when ``max_time`` stopped it).
    loss : float
        Mean training loss over the last logging window (nan if no step ran).
    val_loss : float or None
        Last validation loss (of the EMA weights when there is an EMA).
    val_chamfer_mm : float or None
        Last validation mean Chamfer, mm.
    model_path, last_path, log_path : Path
    elapsed : float
        Seconds spent in this call.
    """

    step: int
    total_steps: int
    finished: bool
    loss: float
    val_loss: float | None
    model_path: Path
    last_path: Path
    log_path: Path
    elapsed: float
    history: list[dict[str, Any]] = field(default_factory=list, repr=False)
    val_chamfer_mm: float | None = None


class EMA:
    """Exponential moving average of a model's weights (a frozen copy of the model).

    Parameters
    ----------
    model : torch.nn.Module
        The model being trained; the average starts at its current weights.
    decay : float
        Upper bound of the per-update decay.
    updates : int
        Updates already done (a resumed average).
    """

    def __init__(self, model: Any, decay: float, updates: int = 0):
        self.model = copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.decay = float(decay)
        self.updates = int(updates)

    def update(self, model: Any) -> None:
        """Move the average towards ``model``'s current weights."""
        import torch

        self.updates += 1
        d = min(self.decay, (1 + self.updates) / (10 + self.updates))
        with torch.no_grad():
            for e, p in zip(self.model.parameters(), model.parameters(), strict=True):
                e.lerp_(p.detach(), 1.0 - d)


class ConcatSource:
    """Several sample sources as one: indices run through them in order.

    Parameters
    ----------
    sources : sequence of SampleSource
    """

    def __init__(self, sources: list[SampleSource]):
        self.sources = list(sources)
        self.offsets = np.cumsum([0] + [len(s) for s in self.sources])

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def get(self, index: int, rng: np.random.Generator):
        k = int(np.searchsorted(self.offsets, index, side="right")) - 1
        return self.sources[k].get(index - int(self.offsets[k]), rng)


def drop_condition(cp: Any, cn: Any, cb: Any, drop: np.ndarray) -> tuple[Any, Any, Any]:
    """Remove the contacts of the samples where ``drop`` (B,) bool is set.

    A sample without contacts is the unconditional case: no voxel has the contact flag,
    so the model needs no extra "null" parameters and old checkpoints stay loadable.
    """
    import torch

    if not drop.any():
        return cp, cn, cb
    keep = ~torch.as_tensor(drop, device=cb.device)[cb]
    return cp[keep], cn[keep], cb[keep]


def make_example(
    cloud: Any,
    gt_points: np.ndarray,
    rng: np.random.Generator,
    opts: TrainOptions,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """One augmented, normalised training example, or None when the cloud is unusable.

    Augmentations, in order: optional extra truncation (reverse chronological), contact
    subsampling, Gaussian noise on the contacts (and their normals), one random
    rotation of contacts, normals and target; then the normalisation fitted to the
    noisy contacts is applied to contacts and target alike.

    Returns
    -------
    x0 : (n_points, 3) float32
        Normalised target points.
    cond_points : (m, 3) float32
    cond_normals : (m, 3) float32
    scale : float
        Metres per normalised unit (what weighs the sample's error as the evaluation
        does, in metres).
    """
    if opts.truncate and len(cloud) > 2:
        cloud = cloud.truncate(float(rng.integers(0, 10)) / 10)
    try:
        pts, nrm = check_cloud(cloud)
    except InputError:
        return None
    if len(pts) > opts.max_contacts:
        keep = rng.choice(len(pts), opts.max_contacts, replace=False)
        pts, nrm = pts[keep], nrm[keep]
    if opts.noise_max > 0:
        pts = pts + rng.normal(size=pts.shape) * rng.uniform(0, opts.noise_max)
    if opts.normal_noise > 0:
        nrm = nrm + rng.normal(size=nrm.shape) * opts.normal_noise
        nrm = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-9)
    g = np.asarray(gt_points, np.float64)
    pick = rng.choice(len(g), opts.n_points, replace=len(g) < opts.n_points)
    g = g[pick]
    if opts.rotate:
        r = random_rotations(rng)
        pts, nrm, g = pts @ r.T, nrm @ r.T, g @ r.T
    try:
        mean, scale = normalization(pts, opts.lam, opts.scale)
    except InputError:
        return None
    x0 = (g - mean) / scale
    cp = (pts - mean) / scale
    if not (np.isfinite(x0).all() and np.isfinite(cp).all()):
        return None
    return x0.astype(np.float32), cp.astype(np.float32), nrm.astype(np.float32), float(scale)


def collate(examples: list[tuple], device: Any):
    """Stack examples (of :func:`make_example`): ``x0 (B, N, 3)``, contacts ``(M, 3)``,
    normals, batch ``(M,)``."""
    import torch

    x0 = torch.as_tensor(np.stack([e[0] for e in examples]), device=device)
    cp = torch.as_tensor(np.concatenate([e[1] for e in examples]), device=device)
    cn = torch.as_tensor(np.concatenate([e[2] for e in examples]), device=device)
    sizes = torch.as_tensor([len(e[1]) for e in examples], device=device)
    cb = torch.arange(len(examples), device=device).repeat_interleave(sizes)
    return x0, cp, cn, cb


def lr_at(step: int, total: int, lr: float, warmup: float, final: float) -> float:
    """One-cycle learning rate: linear warm-up from lr/25, then cosine down to final*lr."""
    w = max(1, round(total * warmup))
    if step < w:
        return lr * (0.04 + 0.96 * step / w)
    p = min(1.0, (step - w) / max(1, total - w))
    return lr * (final + (1 - final) * 0.5 * (1 + math.cos(math.pi * p)))


def _source(data: Any, split: str) -> SampleSource | None:
    if isinstance(data, (list, tuple)):
        parts = [_source(d, split) for d in data]
        if split == "train":
            return ConcatSource(parts)
        # Validation: the first dataset that has the split (a fixed, comparable set).
        return next((p for p in parts if p is not None and len(p) > 0), None)
    if isinstance(data, (str, Path)):
        if str(data) == "synthetic":
            return SyntheticSource()
        try:
            return DatasetSource(data, split)
        except InputError:
            if split == "train":
                raise
            return None
    return data if split == "train" else None


def _train_time(ck: Any) -> float:
    """Seconds of training a checkpoint's weights have had (recorded in its metadata)."""
    return float(_extra(ck).get("train_time", 0.0))


def _draw(source, index: int, rng: np.random.Generator, opts: TrainOptions):
    for attempt in range(20):
        cloud, gt, _ = source.get((index + attempt * 7919) % len(source), rng)
        ex = make_example(cloud, gt, rng, opts)
        if ex is not None:
            return ex
    raise InputError("20 training samples in a row had unusable contact clouds")


def _grow(ck: Any, config: Any, init: str | Path, device: Any, seed: int) -> Any:
    """A model of ``config`` holding ``ck``'s weights, when ``config`` only adds the code.

    The global contact code's projections start at zero, so the grown model predicts
    exactly what the checkpoint did; any other difference is another architecture.
    """
    import torch

    from .model import SPVDUNet

    old, new = json.loads(ck.config.to_json()), json.loads(config.to_json())
    if not (old.pop("global_dim", 0) == 0 and new.pop("global_dim", 0) > 0 and old == new):
        raise CheckpointError(f"{init} holds another architecture than the one asked for")
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = SPVDUNet(config).to(device)
    missing, unexpected = model.load_state_dict(ck.model.state_dict(), strict=False)
    if unexpected or any(not k.startswith("global_") for k in missing):
        raise CheckpointError(f"{init}: weights do not fit the grown architecture")
    return model


def tune_only_options(opts: TrainOptions) -> list[str]:
    """The fields of ``opts`` that only ``tune_sampler``'s loss reads, set off their defaults."""
    base = TrainOptions()
    names = ("contact_weight", "density_weight", "contact_relative", "transport_weight")
    return [n for n in names if getattr(opts, n) != getattr(base, n)]


def train(
    dataset_root: str | Path | SampleSource,
    out_dir: str | Path,
    *,
    steps: int | None = None,
    epochs: float | None = None,
    batch_size: int = 8,
    lr: float = 1e-3,
    seed: int = 0,
    resume: bool = True,
    progress: Callable[[dict[str, Any]], None] | None = None,
    log_file: str | Path | None = None,
    config: Any = None,
    options: TrainOptions | None = None,
    init: str | Path | None = None,
) -> TrainResult:
    """Train (or continue training) an SPVD completion model.

    Parameters
    ----------
    dataset_root : path, "synthetic", SampleSource or a list of them
        A ``tactilekit generate`` dataset directory (its 'train' split; its 'val' split,
        when present, gives the validation set), the string ``"synthetic"`` for
        :class:`SyntheticSource`, any source object, or a list of these trained on
        together (validation on the first one with a 'val' split).
    out_dir : path
        Where checkpoints and the log go.
    steps, epochs : int, float
        Run length: ``steps`` optimiser steps, or ``epochs`` passes over the source
        (``ceil(epochs * len(source) / batch_size)`` steps). One of them is required.
    batch_size : int
    lr : float
        Peak learning rate.
    seed : int
    resume : bool
        Continue from ``out_dir/last.safetensors`` when it exists; False starts over.
    progress : callable, optional
        Called after every logged step with a dict (step, total, loss, lr, time, ...).
    log_file : path, optional
        JSON-lines log; default ``out_dir/train.jsonl``. Appended to on resume.
    config : SPVDConfig, optional
        Architecture of a new run (default :class:`SPVDConfig`); a resumed run keeps
        its own and refuses a different one.
    options : TrainOptions, optional
    init : path, optional
        Start a new run from the weights of this checkpoint (fine-tuning): its
        architecture and normalisation; the optimiser starts afresh. Ignored when the
        run resumes from its own ``last.safetensors``.

    Returns
    -------
    TrainResult

    Raises
    ------
    InputError
        Bad arguments or dataset.
    CheckpointError
        ``last.safetensors`` is unreadable or holds another architecture.
    """
    from .completer import import_torch

    torch = import_torch()  # first: sets OMP_WAIT_POLICY if torch is not loaded yet

    from .checkpoint import load_checkpoint, save_checkpoint
    from .completer import DEFAULT_PRIOR_T
    from .diffusion import (
        WEIGHTINGS,
        Schedule,
        distillation_loss,
        loss_weights,
        sample,
        surface_loss,
        training_loss,
    )
    from .model import SPVDConfig, SPVDUNet

    opts = replace(options) if options is not None else TrainOptions()
    t_start = time.perf_counter()
    if opts.loss_weight not in WEIGHTINGS:
        raise InputError(
            f"unknown loss weighting {opts.loss_weight!r}; known: {', '.join(WEIGHTINGS)}"
        )
    if not 0.0 <= opts.cond_drop < 1.0:
        raise InputError(f"cond_drop must be in [0, 1), got {opts.cond_drop}")
    if not 0.0 <= opts.ema_decay < 1.0:
        raise InputError(f"ema_decay must be in [0, 1), got {opts.ema_decay}")
    if batch_size < 1:
        raise InputError(f"batch_size must be >= 1, got {batch_size}")
    if not lr > 0:
        raise InputError(f"lr must be positive, got {lr}")
    source = _source(dataset_root, "train")
    if source is None or len(source) == 0:
        raise InputError(f"no training samples in {dataset_root}")
    if steps is None and epochs is None:
        raise InputError("give the run length as steps or epochs")
    total = int(steps) if steps is not None else math.ceil(epochs * len(source) / batch_size)
    if total < 1:
        raise InputError(f"the run must have at least one step, got {total}")
    if opts.threads:
        torch.set_num_threads(int(opts.threads))
    device = torch.device(opts.device or ("cuda" if torch.cuda.is_available() else "cpu"))

    if opts.tune_sampler and opts.distill is not None:
        raise InputError("tune_sampler and distill are two objectives: choose one")
    for name in ("contact_weight", "density_weight", "transport_weight"):
        if getattr(opts, name) < 0:
            raise InputError(f"{name} must be >= 0, got {getattr(opts, name)}")
    ignored = tune_only_options(opts)
    if ignored and not opts.tune_sampler:
        # The CLI refuses these; the library warns first, as its users were promised.
        warnings.warn(
            f"TrainOptions {', '.join(ignored)} apply only to tune_sampler's loss and are"
            " ignored without it; from tactilekit 0.2 this is an InputError",
            FutureWarning,
            stacklevel=2,
        )
    teacher = None
    if opts.distill is not None:
        teacher = load_teacher(opts.distill, opts.distill_steps, device)
        if init is None:
            init = opts.distill
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    last_path, model_path = out / LAST, out / FINAL
    log_path = Path(log_file) if log_file is not None else out / LOG

    start = 0
    prior_time = 0.0
    opt_state = ema_state = None
    ema_updates = 0
    if resume and last_path.exists():
        ck = load_checkpoint(last_path, device=device, with_optimizer=True)
        if config is not None and config.to_json() != ck.config.to_json():
            raise CheckpointError(
                f"{last_path} holds a run with another architecture; pass resume=False or"
                " another out_dir"
            )
        model = ck.model
        start = ck.step
        opt_state, ema_state = ck.optimizer_state, ck.ema_state
        prior_time = _train_time(ck)
        ema_updates = int(_extra(ck).get("ema_updates", 0)) if ema_state is not None else 0
        opts.lam, opts.scale = ck.lam, ck.scale
    elif init is not None:
        ck = load_checkpoint(init, device=device)
        model = ck.model
        if config is not None and config.to_json() != ck.config.to_json():
            model = _grow(ck, config, init, device, seed)
        opts.lam, opts.scale = ck.lam, ck.scale
        # The time already spent on these weights counts towards the model's training.
        prior_time = _train_time(ck)
    else:
        with torch.random.fork_rng(devices=[]):  # the initial weights follow the seed
            torch.manual_seed(seed)
            model = SPVDUNet(config or SPVDConfig()).to(device)
    tuned = None  # the sampler tune_sampler trains through: the start's own
    if opts.tune_sampler:
        tuned_from = last_path if start else init
        if tuned_from is None:
            raise InputError("tune_sampler fine-tunes a checkpoint's sampler: give init")
        tuned = noise_sampler(tuned_from, "checkpoint", "tune", device)
        tuned_sampler = dict(ck.sampler)
    if teacher is not None and model.config.to_json() != teacher.config.to_json():
        raise CheckpointError(
            f"the student's architecture differs from the teacher's ({opts.distill})"
        )
    model.train()
    optimizer = torch.optim.Adam(model.parameters(), lr=lr)
    if opt_state is not None:
        try:
            optimizer.load_state_dict(opt_state)
        except (ValueError, KeyError) as exc:
            raise CheckpointError(f"{last_path}: optimizer state does not fit ({exc})") from None
    cfg = model.config
    schedule = Schedule(cfg.T, cfg.beta_start, cfg.beta_end)
    if opts.loss_weight == "edm" and cfg.sigma_data is None:
        raise InputError(
            "the 'edm' loss weighting needs a model with sigma_data (a preconditioned head)"
        )
    ema = None
    if opts.ema_decay > 0:
        # A run from before the EMA (or a fine-tune) starts the average at its weights.
        ema = EMA(model, opts.ema_decay, ema_updates)
        if ema_state is not None:
            try:
                ema.model.load_state_dict(ema_state, strict=True)
            except RuntimeError as exc:
                first = str(exc).strip().splitlines()[0]
                raise CheckpointError(f"{last_path}: EMA weights do not fit ({first})") from None
    shipped = ema.model if ema is not None else model

    # A fixed validation set with fixed t and noise: a low-variance number to compare.
    val = None
    if opts.val_every > 0 and opts.val_samples > 0:
        vsrc = _source(dataset_root, "val") or source
        vrng = np.random.default_rng([seed, 999_983])
        exs = [
            _draw(vsrc, int(vrng.integers(len(vsrc))), vrng, opts) for _ in range(opts.val_samples)
        ]
        t_hi = schedule.T - 1 if opts.t_max is None else min(opts.t_max, schedule.T - 1)
        vt = torch.linspace(0, t_hi, len(exs)).long()
        vn = torch.randn(
            (len(exs), opts.n_points, 3), generator=torch.Generator().manual_seed(seed)
        )
        # Raw (cloud, surface) pairs, not augmented: completed as a user's clouds are.
        crng = np.random.default_rng([seed, 999_979])
        n_c = min(opts.val_chamfer_samples, len(vsrc))
        if isinstance(vsrc, DatasetSource):  # every truncation level, spread over records
            from tactilekit.evaluation import sample_order

            picks = sample_order(vsrc.dataset, n_c)
        else:
            picks = np.linspace(0, len(vsrc) - 1, n_c).round().astype(int)
        clouds = []
        for i in picks:
            cloud, gt, _ = vsrc.get(int(i), crng)
            try:
                check_cloud(cloud)
            except InputError:
                continue
            clouds.append((cloud, np.asarray(gt, np.float64)))
        val = (exs, vt, vn, clouds)

    def val_loss_of(net: Any) -> tuple[float, float]:
        """The training objective and the plain epsilon MSE (comparable across
        weightings and with older runs) on the fixed set."""
        was_training = net.training
        net.eval()
        exs, vt, vn, _ = val
        w = loss_weights(schedule, vt, opts.loss_weight, opts.snr_gamma, cfg.sigma_data)
        per_sample = []
        with torch.no_grad():
            for i in range(0, len(exs), batch_size):
                x0, cp, cn, cb = collate(exs[i : i + batch_size], device)
                tt = vt[i : i + batch_size].to(device)
                noise = vn[i : i + batch_size].to(device)
                pred = net(schedule.q_sample(x0, tt, noise), tt, cp, cn, cb)
                per_sample.append(((pred - noise) ** 2).mean(dim=(1, 2)).double().cpu())
        net.train(was_training)
        mse = torch.cat(per_sample)
        return float((w * mse).mean()), float(mse.mean())

    def val_chamfer(comp: Any = None) -> float | None:
        """Mean Chamfer (mm) on the fixed clouds of ``comp``, by default the saved weights
        sampled from noise (a distilled student at its own steps, with the teacher's
        sampler)."""
        from tactilekit.geometry.metrics import chamfer_distance

        from .completer import SPVDCompleter

        if not val[3]:
            return None
        if comp is None:
            steps = opts.distill_steps if teacher is not None else opts.val_steps
            if tuned is not None:
                steps = tuned.steps
            comp = SPVDCompleter(model_path, steps=steps, device=str(device), eta=0.0, prior="none")
        d = []
        for k, (cloud, gt) in enumerate(val[3]):
            rng_k = np.random.default_rng([seed, 7, k])
            d.append(chamfer_distance(comp.complete(cloud, opts.n_points, rng=rng_k).points, gt))
        return 1000.0 * float(np.mean(d))

    def validate(step: int) -> dict[str, Any]:
        loss, loss_eps = val_loss_of(shipped)
        rec: dict[str, Any] = {"val_loss": loss, "val_loss_eps": loss_eps}
        if ema is not None:
            rec["val_loss_raw"] = val_loss_of(model)[0]
        save(step)  # the Chamfer is of the weights on disk, and they are kept if best
        tv = time.perf_counter()
        cd = val_chamfer()
        if cd is not None:
            rec["val_chamfer_mm"] = cd
            rec["val_chamfer_time_s"] = time.perf_counter() - tv
            best = _best_chamfer(log_path)
            if best is None or cd < best:
                _copy_atomic(model_path, out / BEST)
                rec["best"] = True
        return rec

    meta_extra = {
        "seed": seed,
        "batch_size": batch_size,
        "lr": lr,
        "total_steps": total,
        "options": {k: v for k, v in asdict(opts).items() if k != "device"},
        "init": None if init is None else str(init),
        "data": _describe(dataset_root, source),
    }
    sampler = {"steps": opts.sampler_steps, "eta": opts.sampler_eta, "clip_x0": opts.clip_x0}
    if teacher is not None:  # sampled as it was trained: the teacher's sampler, fewer steps
        sampler = {
            "steps": opts.distill_steps,
            "solver": teacher.solver,
            "eta": 0.0,
            "clip_x0": float(teacher.clip_x0),
            "guidance": 1.0,
            "prior": "none",
            "contact_sigma": teacher.contact_sigma,
            "contact_iterations": teacher.contact_iterations,
            "teacher_steps": teacher.steps,
            "spacing": teacher.spacing,
            "distilled_from": str(opts.distill),
        }
    if tuned is not None:  # trained through it, so sampled with it
        sampler = tuned_sampler
    if opts.sampler_prior is not None:
        sampler["prior"] = opts.sampler_prior
        sampler["prior_t"] = opts.t_max if opts.t_max is not None else DEFAULT_PRIOR_T
    history: list[dict[str, Any]] = []

    def save(step: int) -> None:
        meta_extra["train_time"] = prior_time + time.perf_counter() - t_start
        meta_extra["ema_updates"] = ema.updates if ema is not None else 0
        meta_extra["weights"] = "ema" if ema is not None else "train"
        kw = dict(lam=opts.lam, scale=opts.scale, step=step, sampler=sampler, extra=meta_extra)
        save_checkpoint(last_path, model, optimizer=optimizer, ema=ema.model if ema else None, **kw)
        save_checkpoint(model_path, shipped, **kw)

    def log(record: dict[str, Any]) -> None:
        history.append(record)
        with open(log_path, "a") as f:
            f.write(json.dumps(record) + "\n")
        if progress is not None:
            progress(dict(record, total=total))

    window: list[float] = []
    last_loss, val_loss, val_cd = float("nan"), None, None
    step = start
    if start < total:
        rec = {
            "event": "resume" if start else "start",
            "data": meta_extra["data"],
            "step": start,
            "time": prior_time,
            "wall": time.time(),
            "samples": start * batch_size,
        }
        if val is not None and start == 0:
            rec.update(validate(0))
            val_loss, val_cd = rec["val_loss"], rec.get("val_chamfer_mm")
            if teacher is not None:  # the target the student's Chamfer is read against
                rec["teacher_val_chamfer_mm"] = val_chamfer(teacher)
        log(rec)
    n_src = len(source)
    while step < total:
        if opts.max_time is not None and time.perf_counter() - t_start > opts.max_time:
            break
        rng = np.random.default_rng([seed, step])
        exs = []
        for b in range(batch_size):
            j = step * batch_size + b  # global sample counter -> epoch and position
            perm = np.random.default_rng([seed, 1, j // n_src]).permutation(n_src)
            exs.append(_draw(source, int(perm[j % n_src]), rng, opts))
        x0, cp, cn, cb = collate(exs, device)
        gen = torch.Generator().manual_seed(int(rng.integers(0, 2**62)))
        cur_lr = lr_at(step, total, lr, opts.warmup, opts.final_lr)
        for group in optimizer.param_groups:
            group["lr"] = cur_lr

        if opts.cond_drop > 0 and teacher is None and tuned is None:
            drop = np.random.default_rng([seed, 2, step]).random(batch_size) < opts.cond_drop
            cp, cn, cb = drop_condition(cp, cn, cb, drop)

        def denoise(x, t, cp=cp, cn=cn, cb=cb):
            return model(x, t, cp, cn, cb)

        if teacher is not None:

            def guide(x, t, cp=cp, cn=cn, cb=cb):
                return teacher.model(x, t, cp, cn, cb)

            loss = distillation_loss(
                denoise,
                guide,
                schedule,
                tuple(x0.shape),
                steps=opts.distill_steps,
                teacher_steps=teacher.steps,
                generator=gen,
                solver=teacher.solver,
                spacing=teacher.spacing,
                clip_x0=float(teacher.clip_x0),
                device=device,
            )
        elif tuned is not None:
            drawn = sample(
                denoise,
                schedule,
                tuple(x0.shape),
                steps=tuned.steps,
                generator=gen,
                device=device,
                clip_x0=float(tuned.clip_x0),
                solver=tuned.solver,
                spacing=tuned.spacing,
            )
            # Each sample's error weighed in metres, as the evaluation's mean is, but
            # the loss kept near one normalised unit.
            size = torch.as_tensor([e[3] for e in exs], dtype=drawn.dtype, device=device)
            loss = surface_loss(
                drawn,
                x0,
                cp,
                cb,
                opts.contact_weight,
                size / size.mean(),
                density_weight=opts.density_weight,
                contact_relative=opts.contact_relative,
                transport_weight=opts.transport_weight,
                generator=gen,
            )
        else:
            loss = training_loss(
                denoise,
                schedule,
                x0,
                generator=gen,
                t_max=opts.t_max,
                weighting=opts.loss_weight,
                gamma=opts.snr_gamma,
                sigma_data=cfg.sigma_data,
            )
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        gnorm = float(torch.nn.utils.clip_grad_norm_(model.parameters(), opts.grad_clip))
        loss_value = float(loss.detach())
        if not math.isfinite(loss_value):
            raise ExecutionError(f"training diverged at step {step} (loss {loss_value})")
        optimizer.step()
        if ema is not None:
            ema.update(model)
        step += 1
        window.append(loss_value)
        validating = val is not None and (step % opts.val_every == 0 or step == total)
        if step % opts.log_every == 0 or step == total or validating:
            last_loss = float(np.mean(window))
            window = []
            rec = {
                "step": step,
                "loss": last_loss,
                "lr": cur_lr,
                "time": prior_time + time.perf_counter() - t_start,
                "wall": time.time(),
                "samples": step * batch_size,
                "grad_norm": gnorm,
            }
            if validating:
                rec.update(validate(step))
                val_loss, val_cd = rec["val_loss"], rec.get("val_chamfer_mm", val_cd)
            log(rec)
        if (step % opts.save_every == 0 or step == total) and not validating:
            save(step)
    if step > start and (step % opts.save_every != 0 and step != total):
        save(step)  # stopped by max_time between saves
    if window:
        last_loss = float(np.mean(window))
    return TrainResult(
        step=step,
        total_steps=total,
        finished=step >= total,
        loss=last_loss,
        val_loss=val_loss,
        model_path=model_path,
        last_path=last_path,
        log_path=log_path,
        elapsed=time.perf_counter() - t_start,
        history=history,
        val_chamfer_mm=val_cd,
    )


def load_teacher(path: str | Path, steps: int, device: Any = "cpu") -> Any:
    """A distillation teacher for a student of ``steps`` steps: the completer of ``path``
    (its sampler resolved as it samples, its network frozen); refuse what a trajectory
    from noise cannot reproduce (a prior start, guidance, DDIM noise, no fewer steps).

    Raises
    ------
    InputError
        The teacher or the step count cannot be distilled.
    CheckpointError
        The file is not a readable SPVD checkpoint.
    """
    if not 1 <= int(steps) <= 100:
        raise InputError(f"distill_steps must be in 1..100, got {steps}")
    comp = noise_sampler(path, "teacher", "distill", device)
    if steps >= comp.steps:
        raise InputError(
            f"distill_steps ({steps}) must be fewer than the teacher's {comp.steps} steps"
        )
    comp.model.eval()
    for p in comp.model.parameters():
        p.requires_grad_(False)
    return comp


def noise_sampler(path: str | Path, role: str, action: str, device: Any = "cpu") -> Any:
    """The completer of ``path`` when its sampler is a deterministic trajectory from
    noise, one network call per step (what distillation and ``tune_sampler`` train
    through); ``role`` and ``action`` word the refusal ("teacher", "distill").

    Raises
    ------
    InputError
        The sampler starts from a prior, uses guidance or DDIM noise.
    CheckpointError
        The file is not a readable SPVD checkpoint.
    """
    from .completer import SPVDCompleter

    comp = SPVDCompleter(path, device=str(device))
    if comp.prior_name is not None:
        raise InputError(
            f"the {role} {path} samples from the prior {comp.prior_name!r}; {action}"
            " a noise-start checkpoint (e.g. spvd-noise's)"
        )
    if comp.guidance != 1.0 or comp.eta != 0.0:
        raise InputError(f"the {role} {path} samples with guidance or eta > 0")
    return comp


def _extra(ck: Any) -> dict[str, Any]:
    return json.loads(ck.metadata.get("extra", "{}"))


def _describe(data: Any, source: Any) -> Any:
    if isinstance(data, (list, tuple)):
        return [_describe(d, None) for d in data]
    return str(data) if isinstance(data, (str, Path)) else type(source or data).__name__


def _best_chamfer(log_path: Path) -> float | None:
    """The lowest validation Chamfer logged so far (the log survives resumes)."""
    if not log_path.exists():
        return None
    best = None
    for line in log_path.read_text().splitlines():
        try:
            cd = json.loads(line).get("val_chamfer_mm")
        except json.JSONDecodeError:
            continue  # a line cut short by a kill
        if cd is not None and (best is None or cd < best):
            best = cd
    return best


def _copy_atomic(src: Path, dst: Path) -> None:
    tmp = dst.with_name(f".{dst.name}.{os.getpid()}.tmp")
    shutil.copyfile(src, tmp)
    os.replace(tmp, dst)
