"""Training loop for the SPVD completer: resumable, logged, safetensors checkpoints.

``train(dataset_root, out_dir, ...)`` reads a ``tactilekit generate`` dataset (or any
:class:`~.synthetic.SampleSource`, e.g. :class:`~.synthetic.SyntheticSource`), applies
the paper's augmentations per sample and optimises the DDPM loss with Adam, a one-cycle
learning rate (linear warm-up, cosine decay) and gradient-norm clipping at 10.

Every ``save_every`` steps it writes, atomically, ``out_dir/last.safetensors`` (weights
+ Adam state: what ``resume`` reads) and ``out_dir/model.safetensors`` (weights only:
what ``SPVDCompleter(checkpoint=...)`` reads), and appends JSON lines to
``out_dir/train.jsonl``. Randomness is a pure function of ``(seed, step)``, so a
resumed run draws the same batches it would have drawn without the interruption.
"""

from __future__ import annotations

import json
import math
import time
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
        Last validation loss.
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
    return x0.astype(np.float32), cp.astype(np.float32), nrm.astype(np.float32)


def collate(examples: list[tuple[np.ndarray, np.ndarray, np.ndarray]], device: Any):
    """Stack examples: ``x0 (B, N, 3)``, contacts ``(M, 3)``, normals, batch ``(M,)``."""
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


def _source(data: str | Path | SampleSource, split: str) -> SampleSource | None:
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
    return float(json.loads(ck.metadata.get("extra", "{}")).get("train_time", 0.0))


def _draw(source, index: int, rng: np.random.Generator, opts: TrainOptions):
    for attempt in range(20):
        cloud, gt, _ = source.get((index + attempt * 7919) % len(source), rng)
        ex = make_example(cloud, gt, rng, opts)
        if ex is not None:
            return ex
    raise InputError("20 training samples in a row had unusable contact clouds")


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
    dataset_root : path, "synthetic" or SampleSource
        A ``tactilekit generate`` dataset directory (its 'train' split; its 'val' split,
        when present, gives the validation loss), the string ``"synthetic"`` for
        :class:`SyntheticSource`, or any source object.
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
    from .diffusion import Schedule, training_loss
    from .model import SPVDConfig, SPVDUNet

    opts = replace(options) if options is not None else TrainOptions()
    t_start = time.perf_counter()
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

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    last_path, model_path = out / LAST, out / FINAL
    log_path = Path(log_file) if log_file is not None else out / LOG

    start = 0
    prior_time = 0.0
    opt_state = None
    if resume and last_path.exists():
        ck = load_checkpoint(last_path, device=device, with_optimizer=True)
        if config is not None and config.to_json() != ck.config.to_json():
            raise CheckpointError(
                f"{last_path} holds a run with another architecture; pass resume=False or"
                " another out_dir"
            )
        model = ck.model
        start = ck.step
        opt_state = ck.optimizer_state
        prior_time = _train_time(ck)
        opts.lam, opts.scale = ck.lam, ck.scale
    elif init is not None:
        ck = load_checkpoint(init, device=device)
        if config is not None and config.to_json() != ck.config.to_json():
            raise CheckpointError(f"{init} holds another architecture than the one asked for")
        model = ck.model
        opts.lam, opts.scale = ck.lam, ck.scale
        # The time already spent on these weights counts towards the model's training.
        prior_time = _train_time(ck)
    else:
        with torch.random.fork_rng(devices=[]):  # the initial weights follow the seed
            torch.manual_seed(seed)
            model = SPVDUNet(config or SPVDConfig()).to(device)
    model.train()
    optimizer = torch.optim.Adam(model.parameters(), lr=lr)
    if opt_state is not None:
        try:
            optimizer.load_state_dict(opt_state)
        except (ValueError, KeyError) as exc:
            raise CheckpointError(f"{last_path}: optimizer state does not fit ({exc})") from None
    cfg = model.config
    schedule = Schedule(cfg.T, cfg.beta_start, cfg.beta_end)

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
        val = (exs, vt, vn)

    def validate() -> float:
        model.eval()
        exs, vt, vn = val
        losses = []
        with torch.no_grad():
            for i in range(0, len(exs), batch_size):
                x0, cp, cn, cb = collate(exs[i : i + batch_size], device)
                tt = vt[i : i + batch_size].to(device)
                noise = vn[i : i + batch_size].to(device)
                pred = model(schedule.q_sample(x0, tt, noise), tt, cp, cn, cb)
                losses.append(float(((pred - noise) ** 2).mean()) * len(tt))
        model.train()
        return sum(losses) / len(exs)

    meta_extra = {
        "seed": seed,
        "batch_size": batch_size,
        "lr": lr,
        "total_steps": total,
        "options": {k: v for k, v in asdict(opts).items() if k != "device"},
        "init": None if init is None else str(init),
        "data": str(dataset_root)
        if isinstance(dataset_root, (str, Path))
        else type(source).__name__,
    }
    sampler = {"steps": opts.sampler_steps, "eta": opts.sampler_eta, "clip_x0": opts.clip_x0}
    if opts.sampler_prior is not None:
        sampler["prior"] = opts.sampler_prior
        sampler["prior_t"] = opts.t_max if opts.t_max is not None else DEFAULT_PRIOR_T
    history: list[dict[str, Any]] = []

    def save(step: int) -> None:
        meta_extra["train_time"] = prior_time + time.perf_counter() - t_start
        kw = dict(lam=opts.lam, scale=opts.scale, step=step, sampler=sampler, extra=meta_extra)
        save_checkpoint(last_path, model, optimizer=optimizer, **kw)
        save_checkpoint(model_path, model, **kw)

    def log(record: dict[str, Any]) -> None:
        history.append(record)
        with open(log_path, "a") as f:
            f.write(json.dumps(record) + "\n")
        if progress is not None:
            progress(dict(record, total=total))

    window: list[float] = []
    last_loss, val_loss = float("nan"), None
    step = start
    if start < total:
        rec = {"event": "resume" if start else "start", "step": start, "time": prior_time}
        if val is not None and start == 0:
            rec["val_loss"] = val_loss = validate()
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

        def denoise(x, t, cp=cp, cn=cn, cb=cb):
            return model(x, t, cp, cn, cb)

        loss = training_loss(denoise, schedule, x0, generator=gen, t_max=opts.t_max)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        gnorm = float(torch.nn.utils.clip_grad_norm_(model.parameters(), opts.grad_clip))
        loss_value = float(loss.detach())
        if not math.isfinite(loss_value):
            raise ExecutionError(f"training diverged at step {step} (loss {loss_value})")
        optimizer.step()
        step += 1
        window.append(loss_value)
        if step % opts.log_every == 0 or step == total:
            last_loss = float(np.mean(window))
            window = []
            rec = {
                "step": step,
                "loss": last_loss,
                "lr": cur_lr,
                "time": prior_time + time.perf_counter() - t_start,
                "grad_norm": gnorm,
            }
            if val is not None and (step % opts.val_every == 0 or step == total):
                val_loss = validate()
                rec["val_loss"] = val_loss
            log(rec)
        if step % opts.save_every == 0 or step == total:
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
    )
