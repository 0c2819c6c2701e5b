"""SPVD checkpoints: safetensors only (no pickle), with the architecture in the metadata.

A checkpoint is one ``.safetensors`` file:

- tensors ``model.<name>``: the network's state dict (float32);
- tensors ``optim.<param index>.<field>``: Adam's state, only in training checkpoints
  (``last.safetensors``), so a run can resume;
- tensors ``ema.<name>``: the exponential moving average of the weights, only in
  training checkpoints (older ones lack it: training then starts the average anew);
- metadata (string -> string): ``format`` = ``tactilekit-spvd``, ``schema_version``,
  ``config`` (the :class:`SPVDConfig` as JSON), ``normalization`` (JSON: lambda and
  the scale definition), ``diffusion`` (JSON: T and the beta range), ``sampler``
  (JSON: default DDIM steps and x0 clip), ``step`` (training step), ``optim_groups``
  (JSON of the optimizer's param groups, training checkpoints only), and
  ``tactilekit_version``.

Loading checks each of these and raises :class:`CheckpointError` with one line saying
what is wrong: missing file, not a safetensors file (corrupt, truncated), another
format, another schema version, another architecture, or weights that do not fit it.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from tactilekit.errors import CheckpointError

from .model import ARCH, ARCH_VERSION, SPVDConfig, SPVDUNet
from .preprocess import SCALES

FORMAT = "tactilekit-spvd"
SCHEMA_VERSION = 1


@dataclass
class Checkpoint:
    """A loaded checkpoint.

    Attributes
    ----------
    model : SPVDUNet
        In eval mode, on the requested device.
    config : SPVDConfig
    lam : float
        The normalisation lambda the model was trained with.
    scale : str
        The normalisation's scale definition (``"rms-norm"`` or ``"std-norm"``).
    step : int
        Training steps done.
    sampler : dict
        Default sampler settings (``steps``, ``clip_x0``).
    diffusion : dict
        ``T``, ``beta_start``, ``beta_end``.
    optimizer_state : dict or None
        An ``optimizer.load_state_dict`` argument, when the file holds one and it was
        asked for.
    ema_state : dict or None
        The EMA weights (a ``load_state_dict`` argument), when the file holds them and
        the optimizer state was asked for.
    metadata : dict
        The raw metadata strings.
    """

    model: SPVDUNet
    config: SPVDConfig
    lam: float
    step: int
    scale: str = "rms-norm"
    sampler: dict[str, Any] = field(default_factory=dict)
    diffusion: dict[str, Any] = field(default_factory=dict)
    optimizer_state: dict[str, Any] | None = None
    ema_state: dict[str, torch.Tensor] | None = None
    metadata: dict[str, str] = field(default_factory=dict)


def save_checkpoint(
    path: str | Path,
    model: SPVDUNet,
    *,
    lam: float,
    scale: str = "rms-norm",
    step: int = 0,
    optimizer: torch.optim.Optimizer | None = None,
    sampler: dict[str, Any] | None = None,
    extra: dict[str, Any] | None = None,
    ema: torch.nn.Module | None = None,
) -> Path:
    """Write ``model`` (and optionally the optimizer state and EMA weights) atomically.

    The file is written next to its destination and moved into place with
    ``os.replace``, so a run killed mid-write leaves the previous checkpoint intact.

    Returns
    -------
    path : Path
    """
    from safetensors.torch import save_file

    from tactilekit import __version__

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cfg = model.config
    tensors = {
        f"model.{k}": v.detach().to("cpu", torch.float32).contiguous().clone()
        for k, v in model.state_dict().items()
    }
    meta = {
        "format": FORMAT,
        "schema_version": str(SCHEMA_VERSION),
        "config": model.config.to_json(),
        "normalization": json.dumps({"lambda": float(lam), "scale": scale}),
        "diffusion": json.dumps(
            {"T": cfg.T, "beta_start": cfg.beta_start, "beta_end": cfg.beta_end}
        ),
        "sampler": json.dumps(sampler or {}),
        "step": str(int(step)),
        "tactilekit_version": __version__,
        "extra": json.dumps(extra or {}),
    }
    if optimizer is not None:
        state = optimizer.state_dict()
        for idx, st in state["state"].items():
            for name, value in st.items():
                t = value if torch.is_tensor(value) else torch.tensor(value)
                tensors[f"optim.{idx}.{name}"] = t.detach().to("cpu").contiguous().clone()
        meta["optim_groups"] = json.dumps(state["param_groups"])
    if ema is not None:
        for k, v in ema.state_dict().items():
            tensors[f"ema.{k}"] = v.detach().to("cpu", torch.float32).contiguous().clone()
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        save_file(tensors, str(tmp), metadata=meta)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def _meta_json(meta: dict[str, str], key: str, path: Path) -> Any:
    try:
        return json.loads(meta[key])
    except (KeyError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{path}: metadata {key!r} is missing or not JSON ({exc})") from None


def load_checkpoint(
    path: str | Path,
    device: str | torch.device = "cpu",
    with_optimizer: bool = False,
) -> Checkpoint:
    """Read and check a checkpoint; build the model it describes.

    Raises
    ------
    CheckpointError
        Missing, unreadable, truncated, another format, schema version or architecture,
        or weights that do not match the stored configuration.
    """
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no SPVD checkpoint at {path}")
    try:
        with safe_open(str(path), framework="pt", device="cpu") as f:
            meta = dict(f.metadata() or {})
            tensors = {k: f.get_tensor(k) for k in f.keys()}
    except Exception as exc:  # safetensors raises its own error types, or OSError
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CheckpointError(
            f"{path} is not a readable safetensors checkpoint (corrupt or truncated?): {first}"
        ) from None
    if meta.get("format") != FORMAT:
        raise CheckpointError(
            f"{path} is not a tactilekit SPVD checkpoint (format {meta.get('format')!r})"
        )
    if meta.get("schema_version") != str(SCHEMA_VERSION):
        raise CheckpointError(
            f"{path} has checkpoint schema version {meta.get('schema_version')!r}; this"
            f" tactilekit reads version {SCHEMA_VERSION}"
        )
    try:
        config = SPVDConfig.from_json(meta["config"])
    except Exception as exc:
        raise CheckpointError(f"{path}: unreadable architecture config ({exc})") from None
    if config.arch != ARCH or config.arch_version != ARCH_VERSION:
        raise CheckpointError(
            f"{path} holds architecture {config.arch!r} v{config.arch_version}; this"
            f" tactilekit builds {ARCH!r} v{ARCH_VERSION}"
        )
    norm = _meta_json(meta, "normalization", path)
    if norm.get("scale") not in SCALES or not float(norm.get("lambda", 0)) > 0:
        raise CheckpointError(f"{path}: unknown normalisation {norm}")
    try:
        model = SPVDUNet(config)
    except Exception as exc:
        raise CheckpointError(f"{path}: cannot build the stored architecture ({exc})") from None
    weights = {k[6:]: v for k, v in tensors.items() if k.startswith("model.")}
    try:
        model.load_state_dict(weights, strict=True)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()
        detail = " ".join(s.strip() for s in first[:3])
        raise CheckpointError(
            f"{path}: weights do not fit the stored architecture: {detail}"
        ) from None
    model.to(device).eval()

    opt_state = None
    if with_optimizer and "optim_groups" in meta:
        groups = _meta_json(meta, "optim_groups", path)
        state: dict[int, dict[str, torch.Tensor]] = {}
        for k, v in tensors.items():
            if k.startswith("optim."):
                _, idx, name = k.split(".", 2)
                state.setdefault(int(idx), {})[name] = v
        opt_state = {"state": state, "param_groups": groups}
    ema_state = None
    if with_optimizer and any(k.startswith("ema.") for k in tensors):
        ema_state = {k[4:]: v for k, v in tensors.items() if k.startswith("ema.")}
    try:
        step = int(meta.get("step", "0"))
    except ValueError:
        raise CheckpointError(f"{path}: metadata 'step' is not an integer") from None
    return Checkpoint(
        model=model,
        config=config,
        lam=float(norm["lambda"]),
        step=step,
        scale=norm["scale"],
        sampler=_meta_json(meta, "sampler", path),
        diffusion=_meta_json(meta, "diffusion", path),
        optimizer_state=opt_state,
        ema_state=ema_state,
        metadata=meta,
    )
