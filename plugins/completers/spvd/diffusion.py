"""Diffusion schedule, the DDPM training loss and the samplers (DDIM, DPM-Solver++).

Linear betas 1e-4 .. 0.02 over T = 1000 steps, epsilon prediction, MSE loss (SPVD's and
the paper's setting), optionally weighted per step (min-SNR-gamma or EDM-style, see
:func:`loss_weights`). The sampler runs any number of steps with DDIM (Song et al. 2021,
``eta = 0`` by default: deterministic given the initial noise) or the multistep
DPM-Solver++(2M) (Lu et al. 2022, data-prediction form), starts from Gaussian noise
clamped to +-3, draws several samples in one batch, given an unconditional denoiser
applies classifier-free guidance (Ho & Salimans 2021), and can correct each step's x0
estimate (``x0_fn``: how the completer makes the surface pass through the contacts).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import Tensor

#: model(x_t (B, N, 3), t (B,) int64) -> epsilon (B, N, 3); the condition is bound in.
Denoiser = Callable[[Tensor, Tensor], Tensor]
#: x0_fn(x0 (B, N, 3), t) -> corrected x0 (B, N, 3), applied to each step's estimate.
X0Correction = Callable[[Tensor, int], Tensor]
#: The solvers :func:`ddim_sample` runs.
SOLVERS = ("ddim", "dpm++2m")


class Schedule:
    """The linear beta schedule and its cumulative products.

    Parameters
    ----------
    steps : int
        T, the number of diffusion steps.
    beta_start, beta_end : float
        First and last beta.

    Attributes
    ----------
    betas, alphas_cumprod : (T,) float64
    """

    def __init__(self, steps: int = 1000, beta_start: float = 1e-4, beta_end: float = 0.02):
        if steps < 2:
            raise ValueError("a diffusion schedule needs at least 2 steps")
        self.T = steps
        self.betas = torch.linspace(beta_start, beta_end, steps, dtype=torch.float64)
        self.alphas_cumprod = torch.cumprod(1.0 - self.betas, 0)

    def q_sample(self, x0: Tensor, t: Tensor, noise: Tensor) -> Tensor:
        """``x_t = sqrt(abar_t) x0 + sqrt(1 - abar_t) noise`` for (B, N, 3) x0, (B,) t."""
        ab = self.alphas_cumprod.to(x0.device)[t].to(x0.dtype)[:, None, None]
        return ab.sqrt() * x0 + (1.0 - ab).sqrt() * noise


#: Per-step weightings of the epsilon MSE that :func:`loss_weights` knows.
WEIGHTINGS = ("eps", "min-snr", "edm")


def loss_weights(
    schedule: Schedule,
    t: Tensor,
    weighting: str = "eps",
    gamma: float = 5.0,
    sigma_data: float | None = None,
) -> Tensor:
    """Weight of the epsilon MSE at each step ``t`` (B,) int64 -> (B,) float64.

    - ``"eps"``: 1 (the plain DDPM loss).
    - ``"min-snr"``: ``min(SNR, gamma) / SNR`` (Hang et al. 2023): the x0 error weighted
      by ``min(SNR, gamma)``, so the nearly clean steps, whose tangential noise cannot be
      predicted, stop dominating.
    - ``"edm"``: ``1 / c_out(t)^2`` for the model's preconditioned head
      ``eps = c_skip x_t + c_out F`` (:class:`~.model.SPVDUNet`), i.e. a uniform MSE on
      the network's own output F, as EDM (Karras et al. 2022) trains it. The plain loss
      weights F by ``c_out^2``, 0.035 at t = 500 and 1e-5 at t = 999, so the noisy
      steps where a sampler started from noise decides the object's centre and extent
      are barely trained; this weighting trains them as much as the rest.
    """
    ab = schedule.alphas_cumprod.to(t.device)[t]
    if weighting == "eps":
        return torch.ones_like(ab)
    if weighting == "min-snr":
        snr = ab / (1.0 - ab)
        return snr.clamp(max=float(gamma)) / snr
    if weighting == "edm":
        if sigma_data is None:
            raise ValueError("the 'edm' weighting needs the model's sigma_data")
        s2 = float(sigma_data) ** 2
        return (ab * s2 + 1.0 - ab) / (ab * s2)
    raise ValueError(f"unknown loss weighting {weighting!r}; known: {', '.join(WEIGHTINGS)}")


def training_loss(
    denoise: Denoiser,
    schedule: Schedule,
    x0: Tensor,
    generator: torch.Generator | None = None,
    t_max: int | None = None,
    weighting: str = "eps",
    gamma: float = 5.0,
    sigma_data: float | None = None,
) -> Tensor:
    """DDPM loss: (weighted) MSE between the true and the predicted noise at uniform t.

    Parameters
    ----------
    denoise : callable
        ``denoise(x_t, t)`` with the condition already bound.
    x0 : (B, N, 3) float32
        Clean targets (normalised).
    generator : torch.Generator, optional
        Source of t and of the noise (CPU generator; values are moved to x0's device).
    t_max : int, optional
        Draw t from 0..t_max only: fine-tuning for sampling that starts from a prior
        noised to at most that step.
    weighting, gamma, sigma_data : str, float, float
        The per-step weight, see :func:`loss_weights`.

    Returns
    -------
    loss : () float32
    """
    b = x0.shape[0]
    hi = schedule.T if t_max is None else max(1, min(int(t_max) + 1, schedule.T))
    t = torch.randint(0, hi, (b,), generator=generator).to(x0.device)
    noise = torch.randn(x0.shape, generator=generator).to(x0.device, x0.dtype)
    pred = denoise(schedule.q_sample(x0, t, noise), t)
    per_sample = ((pred - noise) ** 2).mean(dim=(1, 2))
    if weighting == "eps":
        return per_sample.mean()
    w = loss_weights(schedule, t, weighting, gamma, sigma_data).to(per_sample.dtype)
    return (w * per_sample).mean()


#: Step spacings :func:`ddim_timesteps` knows.
SPACINGS = ("linear", "quadratic")


def ddim_timesteps(
    T: int, steps: int, start: int | None = None, spacing: str = "linear"
) -> list[int]:
    """The steps the sampler evaluates, from ``start`` (default T-1) down (no repeats).

    ``"linear"`` spaces ``steps`` of them evenly from ``start`` to 0, both ends included.
    ``"quadratic"`` takes ``start (1 - i / steps)^2`` for i = 0 .. steps - 1: closer
    together at low noise, where this schedule's log-SNR changes fastest (on the linear
    grid the last step, into t = 0, is 4-6x longer in log-SNR than the one before it),
    and without t = 0 itself ("trailing"): the last evaluation's x0 estimate is the
    sample, so no network call is spent at t = 0, where the estimate barely changes.
    Starting at T-1 matters with few steps: a "leading" grid that starts lower would
    begin from noise the model never saw at that level.
    """
    if spacing not in SPACINGS:
        raise ValueError(f"unknown step spacing {spacing!r}; known: {', '.join(SPACINGS)}")
    first = T - 1 if start is None else max(0, min(int(start), T - 1))
    steps = max(1, min(int(steps), first + 1))
    if steps == 1:
        return [first]
    if spacing == "linear":
        grid = torch.linspace(first, 0, steps).round().long().tolist()
    else:
        u = torch.linspace(1.0, 0.0, steps + 1, dtype=torch.float64)[:-1]
        grid = (first * u**2).round().long().tolist()
    out: list[int] = []
    for t in grid:
        if not out or t < out[-1]:
            out.append(int(t))
    return out


def ddim_sample(*args, **kwargs) -> Tensor:
    """:func:`sample` without autograd: what the completer runs (same arguments)."""
    with torch.no_grad():
        return sample(*args, **kwargs)


def sample(
    denoise: Denoiser,
    schedule: Schedule,
    shape: tuple[int, int, int],
    steps: int = 20,
    eta: float = 0.0,
    generator: torch.Generator | None = None,
    device: torch.device | str = "cpu",
    clip_x0: float | None = None,
    noise_clamp: float = 3.0,
    x_start: Tensor | None = None,
    t_start: int | None = None,
    guidance: float = 1.0,
    uncond: Denoiser | None = None,
    solver: str = "ddim",
    x0_fn: X0Correction | None = None,
    spacing: str = "linear",
) -> Tensor:
    """Sample point clouds with DDIM or DPM-Solver++(2M).

    Gradients flow through ``denoise`` when the caller has them enabled (distillation
    trains a student through its whole few-step trajectory); :func:`ddim_sample` is the
    same without them. Both solvers evaluate the network once per step (twice with
    guidance) on the same grid (:func:`ddim_timesteps`) and end on the last step's x0
    estimate.
    ``"dpm++2m"`` (Lu et al. 2022, Algorithm 2, data prediction) replaces DDIM's x0 in
    each update after the first by the second-order extrapolation
    ``(1 + 1/2r) x0_i - 1/2r x0_(i-1)``, ``r`` the ratio of successive log-SNR steps:
    the same cost per step, a smaller error with few steps (docs/completion.md).

    Parameters
    ----------
    denoise : callable
        ``denoise(x_t (B, N, 3), t (B,) int64) -> eps (B, N, 3)``.
    shape : (B, N, 3)
        B samples of N points, drawn together in one batch.
    steps : int
        Number of denoising steps (network evaluations).
    eta : float
        0 for deterministic DDIM, 1 for DDPM-like ancestral noise; ``"dpm++2m"`` is
        deterministic and needs 0.
    generator : torch.Generator, optional
        CPU generator for the initial (and, with eta > 0, the per-step) noise: the result
        depends only on it, not on the device.
    clip_x0 : float, optional
        Clamp each step's x0 prediction to +-clip_x0 (and re-derive epsilon from it, as
        diffusers does); keeps an untrained or unsure model's output bounded.
    noise_clamp : float
        The initial noise is clamped to +-noise_clamp (SPVD's choice).
    x_start : (B, N, 3) tensor, optional
        A first guess of x0 (SDEdit, Meng et al. 2022): it is noised to ``t_start`` and
        the ``steps`` steps run from there down to 0, so the sample keeps the guess's
        coarse shape and the model redraws the detail. None starts from pure noise.
    t_start : int, optional
        The step the guess is noised to; required with ``x_start``.
    guidance : float
        Classifier-free guidance scale w: ``eps = eps_u + w (eps_c - eps_u)``. 1 uses
        the conditional prediction alone (one network call per step); w > 1 follows the
        contacts more closely at the cost of a second call per step. Needs a model
        trained with condition dropout (``TrainOptions.cond_drop``).
    uncond : callable, optional
        ``uncond(x_t, t) -> eps``: the same model with the condition dropped; required
        when ``guidance != 1``.
    solver : str
        ``"ddim"`` or ``"dpm++2m"`` (:data:`SOLVERS`).
    spacing : str
        How the steps are spread between the start and 0 (:func:`ddim_timesteps`):
        ``"linear"`` or ``"quadratic"`` (better with few steps).
    x0_fn : callable, optional
        ``x0_fn(x0 (B, N, 3), t) -> x0``: corrects each step's x0 estimate (after the
        clamp) before the update uses it, and epsilon is re-derived from the result, so
        the next steps denoise from the corrected shape (a projection step, as in
        decomposed diffusion sampling); it may return ``x0`` unchanged for some ``t``.

    Returns
    -------
    x0 : (B, N, 3) float32
    """
    if guidance != 1.0 and uncond is None:
        raise ValueError("classifier-free guidance needs the unconditional denoiser")
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; known: {', '.join(SOLVERS)}")
    if solver != "ddim" and eta != 0.0:
        raise ValueError(f"the {solver} solver is deterministic: eta must be 0, got {eta}")
    ab_all = schedule.alphas_cumprod
    # One draw per sample, in order: sample k's noise does not depend on how many
    # samples were asked for (a single draw of (B, N, 3) would not be a prefix).
    x = torch.stack([torch.randn(shape[1:], generator=generator) for _ in range(shape[0])])
    x = x.clamp_(-noise_clamp, noise_clamp).to(device, torch.float32)
    if x_start is not None:
        if t_start is None:
            raise ValueError("x_start needs t_start")
        if tuple(x_start.shape) != tuple(shape):
            raise ValueError(f"x_start has shape {tuple(x_start.shape)}, expected {shape}")
        ts = ddim_timesteps(schedule.T, steps, start=t_start, spacing=spacing)
        ab0 = float(ab_all[ts[0]])
        x = ab0**0.5 * x_start.to(device, torch.float32) + (1.0 - ab0) ** 0.5 * x
    else:
        ts = ddim_timesteps(schedule.T, steps, spacing=spacing)
    # log-SNR / 2 of each grid step, for the second-order solver's step ratios.
    lam = [0.5 * math.log(float(ab_all[t]) / (1.0 - float(ab_all[t]))) for t in ts]
    x0_prev: Tensor | None = None
    for i, t in enumerate(ts):
        ab = float(ab_all[t])
        ab_prev = float(ab_all[ts[i + 1]]) if i + 1 < len(ts) else 1.0
        tt = torch.full((shape[0],), t, dtype=torch.long, device=device)
        eps = denoise(x, tt)
        if guidance != 1.0:
            eps_u = uncond(x, tt)
            eps = eps_u + guidance * (eps - eps_u)
        x0 = (x - (1.0 - ab) ** 0.5 * eps) / ab**0.5
        if clip_x0 is not None:
            x0 = x0.clamp(-clip_x0, clip_x0)
        if x0_fn is not None:
            x0 = x0_fn(x0, t)
        if i + 1 == len(ts):
            x = x0
            break
        # Second order except on the first update (no history) and on one into t = 0:
        # its log-SNR step is 4-6x the one before on the linear grid, so the
        # extrapolation would weigh the older estimate by -1/2r ~ -2 (DPM-Solver's
        # "lower order final"; measured: 10 steps got worse than 5 without it).
        if solver == "dpm++2m" and x0_prev is not None and ts[i + 1] > 0:
            r = (lam[i] - lam[i - 1]) / (lam[i + 1] - lam[i])
            x0_step = (1.0 + 0.5 / r) * x0 - (0.5 / r) * x0_prev
        else:
            x0_step = x0
        x0_prev = x0
        # DDIM's update with x0_step; for eta = 0 it is DPM-Solver++'s
        # x_t = (sigma_t / sigma_s) x_s + alpha_t (1 - exp(-h)) x0_step.
        eps = (x - ab**0.5 * x0_step) / (1.0 - ab) ** 0.5
        sigma = eta * ((1 - ab_prev) / (1 - ab) * (1 - ab / ab_prev)) ** 0.5
        x = ab_prev**0.5 * x0_step + max(0.0, 1 - ab_prev - sigma**2) ** 0.5 * eps
        if sigma > 0:
            z = torch.stack([torch.randn(shape[1:], generator=generator) for _ in range(shape[0])])
            x = x + sigma * z.to(device, x.dtype)
    return x


def distillation_loss(
    student: Denoiser,
    teacher: Denoiser,
    schedule: Schedule,
    shape: tuple[int, int, int],
    *,
    steps: int,
    teacher_steps: int,
    generator: torch.Generator,
    solver: str = "dpm++2m",
    spacing: str = "quadratic",
    clip_x0: float | None = None,
    device: torch.device | str = "cpu",
) -> Tensor:
    """Trajectory distillation: the student's ``steps``-step sample against the teacher's.

    Both samplers start from the same noise (a copy of ``generator``'s state) and run
    deterministically (eta 0); the loss is the mean squared distance between the two
    final samples, point by point (the same noise gives the same point order), and it
    is backpropagated through every step of the student's trajectory, so the student
    learns what its few steps must predict to land where the teacher's many land
    (direct distillation, Luhman & Luhman 2021, with the solver of the sampler it ships
    with rather than one jump).

    Parameters
    ----------
    student, teacher : callable
        ``denoise(x_t, t) -> eps`` with the condition bound; the teacher runs without
        gradients.
    shape : (B, N, 3)
    steps, teacher_steps : int
        Network evaluations of each sampler.
    generator : torch.Generator
        The initial noise; advanced as one draw of ``shape``.
    solver, spacing : str
        Both samplers' solver and step spacing (what the student's checkpoint must name
        to be sampled as trained).

    Returns
    -------
    loss : () float32
    """
    shared = torch.Generator().set_state(generator.get_state())
    with torch.no_grad():
        target = sample(
            teacher,
            schedule,
            shape,
            steps=teacher_steps,
            generator=shared,
            device=device,
            clip_x0=clip_x0,
            solver=solver,
            spacing=spacing,
        )
    out = sample(
        student,
        schedule,
        shape,
        steps=steps,
        generator=generator,
        device=device,
        clip_x0=clip_x0,
        solver=solver,
        spacing=spacing,
    )
    return ((out - target) ** 2).mean()


def surface_loss(
    samples: Tensor,
    targets: Tensor,
    contacts: Tensor | None = None,
    contact_batch: Tensor | None = None,
    contact_weight: float = 0.0,
    weights: Tensor | None = None,
    density_weight: float = 0.0,
    density_alpha: float = 20.0,
    contact_relative: bool = False,
    transport_weight: float = 0.0,
    transport_points: int = 256,
    generator: torch.Generator | None = None,
    eps: float = 1e-8,
) -> Tensor:
    """The sample's distance to the true surface: what a completion is judged by.

    The symmetric Chamfer distance of the evaluation (the mean of the two mean
    nearest-neighbour distances, not squared) between each sample and its target
    points, averaged over the batch, plus ``contact_weight`` times the mean distance
    from each contact to its nearest sampled point (the surface must pass through what
    was measured; nothing pulls the other points towards the contacts).

    Parameters
    ----------
    samples, targets : (B, N, 3) float32
        Normalised sample and true surface points.
    contacts : (M, 3) float32, optional
        Normalised contacts of all samples, ``contact_batch (M,) int64`` naming each
        one's sample.
    contact_weight : float
    weights : (B,) float32, optional
        Each sample's weight in the batch mean (default equal).
    density_weight, density_alpha : float
        Weight and sharpness (per normalised unit) of a density-aware Chamfer term
        (Wu et al. 2021): each point's closeness ``exp(-alpha d)`` to its nearest
        neighbour in the other set is shared among all the points that chose that
        neighbour, so piling many sampled points onto one measured patch earns no
        more than one point there, and a true point whose nearest sampled point also
        serves many others counts as poorly covered. The plain Chamfer rewards that
        piling (the points near the contacts are the surest).
    contact_relative : bool
        Count only each contact's distance to the sample beyond its distance to the
        nearest target point. A perfect sample of N points is no closer to a contact
        than the true surface's N points are; asking for more asks for extra points on
        every contact, the piling again.
    transport_weight, transport_points : float, int
        Weight of an optimal-transport term: the mean distance of a one-to-one matching
        (entropic, Sinkhorn) between ``transport_points`` random points of the sample
        and as many of the target. Every point must match a different true point, so a
        pile on the contacts leaves true points unmatched and costs its full distance.
    generator : torch.Generator, optional
        Draws the transport's subsets.
    eps : float
        Keeps the square root's gradient finite at zero distance.

    Returns
    -------
    loss : () float32
    """
    d = (torch.cdist(samples, targets) ** 2 + eps).sqrt()
    to_targets, to_samples = d.min(2), d.min(1)  # each sample point's, each true point's
    per = 0.5 * (to_targets.values.mean(1) + to_samples.values.mean(1))
    if density_weight > 0:
        dcd = 0.5 * (
            _shared_closeness(to_targets, d.shape[2], density_alpha)
            + _shared_closeness(to_samples, d.shape[1], density_alpha)
        )
        per = per + density_weight * dcd
    if transport_weight > 0:
        per = per + transport_weight * transport_cost(
            samples, targets, transport_points, generator=generator, eps=eps
        )
    if contact_weight > 0 and contacts is not None:
        to_contacts = []
        for b in range(samples.shape[0]):
            c = contacts[contact_batch == b]
            if len(c):
                dc = (torch.cdist(c[None], samples[b : b + 1])[0] ** 2 + eps).sqrt()
                near = dc.min(1).values
                if contact_relative:
                    floor = torch.cdist(c[None], targets[b : b + 1])[0].min(1).values
                    near = torch.relu(near - floor.detach())
                to_contacts.append(near.mean())
            else:  # a sample whose contacts were all dropped has nothing to pass through
                to_contacts.append(per.new_zeros(()))
        per = per + contact_weight * torch.stack(to_contacts)
    if weights is None:
        return per.mean()
    return (per * weights).mean()


def transport_cost(
    x: Tensor,
    y: Tensor,
    n: int = 256,
    blur: float = 0.01,
    decay: float = 0.5,
    iterations: int = 2,
    generator: torch.Generator | None = None,
    eps: float = 1e-8,
) -> Tensor:
    """Mean matched distance of an entropic optimal transport between equal subsets.

    ``n`` random points of each set (all of a smaller set) are matched one to one by
    Sinkhorn's iterations in the log domain with the temperature annealed from the
    sets' diameter down to ``blur`` (eps-scaling), so the plan is close to the
    earth mover's matching. The plan is solved without gradients and the cost is its
    sum over the differentiable distances: at the optimum that is the transport
    cost's gradient (the envelope theorem), without backpropagating the iterations.

    Parameters
    ----------
    x, y : (B, N, 3), (B, M, 3) float32
    n : int
    blur : float
        The last temperature, in the sets' units.
    decay, iterations : float, int
        The temperature's factor from one level to the next and the iterations at each
        (five times as many at the last).

    Returns
    -------
    cost : (B,) float32
        Per batch element, the mean distance of a point to its match.
    """
    k = min(n, x.shape[1], y.shape[1])

    def pick(m: int) -> Tensor:
        return torch.stack(
            [torch.randperm(m, generator=generator)[:k] for _ in range(x.shape[0])]
        ).to(x.device)

    xs = x.gather(1, pick(x.shape[1])[..., None].expand(-1, -1, 3))
    ys = y.gather(1, pick(y.shape[1])[..., None].expand(-1, -1, 3))
    c = (torch.cdist(xs, ys) ** 2 + eps).sqrt()
    with torch.no_grad():
        cd = c.detach()
        log_w = -math.log(k)
        f = torch.zeros_like(cd[:, :, 0])
        g = torch.zeros_like(cd[:, 0, :])
        temp = float(cd.max())
        while True:
            temp = max(temp * decay, blur)
            for _ in range(iterations if temp > blur else 5 * iterations):
                f = -temp * torch.logsumexp((g[:, None, :] - cd) / temp + log_w, dim=2)
                g = -temp * torch.logsumexp((f[:, :, None] - cd) / temp + log_w, dim=1)
            if temp <= blur:
                break
        plan = torch.exp((f[:, :, None] + g[:, None, :] - cd) / temp + 2 * log_w)
    return (plan * c).sum((1, 2))


def _shared_closeness(nn: torch.return_types.min, m: int, alpha: float) -> Tensor:
    """One side of the density-aware Chamfer distance, from ``nn``, the nearest
    neighbours (``min`` of a (B, N, M) distance matrix over the M points of the other
    set: values and indices, (B, N)); per batch element, the mean over the N points of
    ``1 - exp(-alpha d_nn) / n``, n the number of the N points sharing that neighbour."""
    counts = torch.zeros(nn.values.shape[0], m, dtype=nn.values.dtype, device=nn.values.device)
    counts.scatter_add_(1, nn.indices, torch.ones_like(nn.values))
    shared = counts.gather(1, nn.indices)
    return (1.0 - torch.exp(-alpha * nn.values) / shared).mean(1)
