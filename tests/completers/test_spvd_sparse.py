"""The sparse building blocks of the SPVD completer against dense references."""

import numpy as np
import pytest
import torch
from tactilekit_plugins.completers.spvd.diffusion import (
    Schedule,
    ddim_sample,
    ddim_timesteps,
    training_loss,
)
from tactilekit_plugins.completers.spvd.model import (
    OFFSETS3,
    DownConv,
    Level,
    SparseGroupNorm,
    SPVDConfig,
    SPVDUNet,
    SubMConv3d,
    UpConv,
    devoxelize,
    gather_rows,
    pack_keys,
    trilinear_weights,
    unpack_keys,
    voxelize,
)

G = 6  # dense reference grid edge (even, so k2 s2 tiles it exactly)


def random_level(rng, n_batch=2, fill=0.35, grid=G):
    """A random voxel set in [0, grid)^3 per sample, as a Level and a dense mask."""
    mask = rng.random((n_batch, grid, grid, grid)) < fill
    b, x, y, z = np.nonzero(mask)
    keys = pack_keys(torch.as_tensor(b), torch.as_tensor(np.stack([x, y, z], 1)))
    keys, _ = torch.sort(keys)
    return Level(keys, n_batch), mask


def to_dense(level, feats, n_batch, grid=G):
    dense = torch.zeros(n_batch, feats.shape[1], grid, grid, grid, dtype=feats.dtype)
    c = level.coords
    dense[level.batch, :, c[:, 0], c[:, 1], c[:, 2]] = feats
    return dense


def at_sites(dense, level):
    c = level.coords
    return dense[level.batch, :, c[:, 0], c[:, 1], c[:, 2]]


def test_keys_round_trip_negative_coordinates_and_batches():
    rng = np.random.default_rng(0)
    coords = torch.as_tensor(rng.integers(-1000, 1000, size=(500, 3)))
    batch = torch.as_tensor(rng.integers(0, 300, size=500))
    b, c = unpack_keys(pack_keys(batch, coords))
    assert torch.equal(b, batch) and torch.equal(c, coords)
    # keys order by batch first: every sample's voxels are one contiguous run
    keys, _ = torch.sort(pack_keys(batch, coords))
    assert torch.all(torch.diff(unpack_keys(keys)[0]) >= 0)


def test_neighbour_map_matches_brute_force():
    level, _ = random_level(np.random.default_rng(1))
    table = {
        (int(b), *map(int, c)): i
        for i, (b, c) in enumerate(zip(level.batch, level.coords, strict=True))
    }
    nbr = level.neighbours()
    v = len(level)
    for i in range(v):
        b, c = int(level.batch[i]), level.coords[i].tolist()
        for k, off in enumerate(OFFSETS3.tolist()):
            want = table.get((b, c[0] + off[0], c[1] + off[1], c[2] + off[2]), v)
            assert int(nbr[i, k]) == want


@pytest.mark.parametrize("mode", ["batched", "pairs"])
def test_submanifold_conv_equals_dense_conv3d(mode):
    rng = np.random.default_rng(2)
    level, _ = random_level(rng)
    torch.manual_seed(0)
    conv = SubMConv3d(5, 7, mode=mode).double()
    x = torch.randn(len(level), 5, dtype=torch.float64)
    dense_w = conv.weight.detach().reshape(3, 3, 3, 5, 7).permute(4, 3, 0, 1, 2)
    ref = torch.nn.functional.conv3d(to_dense(level, x, 2), dense_w, conv.bias.detach(), padding=1)
    got = conv(x, level)
    assert torch.allclose(got, at_sites(ref, level), atol=1e-10)


def test_batched_and_pairs_agree_in_backward():
    level, _ = random_level(np.random.default_rng(3))
    torch.manual_seed(0)
    a = SubMConv3d(4, 6, mode="batched").double()
    b = SubMConv3d(4, 6, mode="pairs").double()
    b.load_state_dict(a.state_dict())
    x = torch.randn(len(level), 4, dtype=torch.float64, requires_grad=True)
    ga = torch.autograd.grad(a(x, level).square().sum(), [x, a.weight])
    gb = torch.autograd.grad(b(x, level).square().sum(), [x, b.weight])
    for u, v in zip(ga, gb, strict=True):
        assert torch.allclose(u, v, atol=1e-9)


def test_down_conv_equals_dense_stride2_conv():
    level, _ = random_level(np.random.default_rng(4))
    coarse = level.coarser()
    torch.manual_seed(0)
    down = DownConv(3, 4).double()
    x = torch.randn(len(level), 3, dtype=torch.float64)
    w = down.weight.detach().reshape(2, 2, 2, 3, 4).permute(4, 3, 0, 1, 2)
    ref = torch.nn.functional.conv3d(to_dense(level, x, 2), w, down.bias.detach(), stride=2)
    assert torch.allclose(down(x, level, coarse), at_sites(ref, coarse), atol=1e-10)
    # parents are exactly the occupied 2x2x2 blocks
    assert len(coarse) == len(torch.unique(pack_keys(level.batch, level.coords // 2)))


def test_up_conv_equals_dense_transposed_conv():
    level, _ = random_level(np.random.default_rng(5))
    coarse = level.coarser()
    torch.manual_seed(0)
    up = UpConv(4, 3).double()
    x = torch.randn(len(coarse), 4, dtype=torch.float64)
    w = up.weight.detach().reshape(2, 2, 2, 4, 3).permute(3, 4, 0, 1, 2)
    ref = torch.nn.functional.conv_transpose3d(
        to_dense(coarse, x, 2, G // 2), w, up.bias.detach(), stride=2
    )
    assert torch.allclose(up(x, coarse, level), at_sites(ref, level), atol=1e-10)


def test_devoxelisation_weights_sum_to_one_and_are_exact_for_linear_fields():
    g = torch.Generator().manual_seed(0)
    pts = torch.rand(400, 3, generator=g, dtype=torch.float64) * 2 - 1
    batch = torch.zeros(400, dtype=torch.long)
    vs = 0.25
    level, _ = voxelize(pts, batch, vs, 1)
    idx, w = trilinear_weights(pts, batch, level, vs)
    assert torch.allclose(w.sum(1), torch.ones(400, dtype=torch.float64))
    assert (w >= 0).all() and (w[idx == len(level)] == 0).all()
    # a dense block of voxels: trilinear interpolation reproduces a linear field exactly
    c = torch.stack(torch.meshgrid(*[torch.arange(-6, 6)] * 3, indexing="ij"), -1).reshape(-1, 3)
    full = Level(torch.sort(pack_keys(torch.zeros(len(c), dtype=torch.long), c))[0], 1)
    centres = (full.coords.double() + 0.5) * vs
    a = torch.tensor([[0.3], [-1.2], [2.0]], dtype=torch.float64)
    field = centres @ a + 0.7
    inner = pts * 0.8  # keep all 8 corners inside the block
    idx, w = trilinear_weights(inner, batch, full, vs)
    assert (idx < len(full)).all()
    assert torch.allclose(devoxelize(field, idx, w), inner @ a + 0.7, atol=1e-12)


def test_gather_rows_gradient_matches_indexing():
    x = torch.randn(10, 3, dtype=torch.float64, requires_grad=True)
    idx = torch.tensor([[0, 3, 3], [9, 0, 1]])
    (g1,) = torch.autograd.grad((gather_rows(x, idx) ** 3).sum(), x)
    (g2,) = torch.autograd.grad((x[idx] ** 3).sum(), x)
    assert torch.allclose(g1, g2)


def test_group_norm_is_per_sample():
    level, _ = random_level(np.random.default_rng(6), n_batch=3)
    norm = SparseGroupNorm(8, 4)
    x = torch.randn(len(level), 8)
    whole = norm(x, level.batch, 3)
    for b in range(3):
        sel = level.batch == b
        assert torch.allclose(whole[sel], norm(x[sel], level.batch[sel], 1), atol=1e-5)


def tiny_net(seed=0):
    torch.manual_seed(seed)
    return SPVDUNet(SPVDConfig(widths=(8, 16, 16), groups=4, time_dim=16, voxel_size=0.2))


def conditioning(n_batch, m=40, seed=0):
    g = torch.Generator().manual_seed(seed)
    cp = torch.randn(m, 3, generator=g)
    cn = cp / cp.norm(dim=1, keepdim=True)
    return (
        cp.repeat(n_batch, 1),
        cn.repeat(n_batch, 1),
        torch.arange(n_batch).repeat_interleave(m),
    )


def test_network_samples_are_independent_of_their_batch():
    net = tiny_net().eval()
    x = torch.randn(3, 100, 3, generator=torch.Generator().manual_seed(1))
    t = torch.tensor([999, 500, 3])
    cp, cn, cb = conditioning(3)
    with torch.no_grad():
        together = net(x, t, cp, cn, cb)
        one = conditioning(1)
        for i in range(3):
            alone = net(x[i : i + 1], t[i : i + 1], *one)
            assert torch.allclose(together[i], alone[0], atol=1e-5)
    assert together.shape == (3, 100, 3) and torch.isfinite(together).all()


def test_network_uses_the_condition_and_the_normals():
    net = tiny_net().eval()
    x = torch.randn(1, 100, 3, generator=torch.Generator().manual_seed(1))
    t = torch.tensor([100])
    cp, cn, cb = conditioning(1)
    with torch.no_grad():
        base = net(x, t, cp, cn, cb)
        assert not torch.allclose(base, net(x, t, cp, -cn, cb))
        assert not torch.allclose(base, net(x, t, cp + 0.5, cn, cb))


def test_ddim_recovers_a_point_mass_with_the_oracle_denoiser():
    sched = Schedule()
    target = torch.tensor([0.5, -1.0, 2.0])
    ab = sched.alphas_cumprod.float()
    first = []

    def oracle(x, t):
        if not first:
            first.append(x.clone())
        a = ab[t][:, None, None]
        return (x - a.sqrt() * target) / (1 - a).sqrt()

    for steps in (1, 5, 50):
        first.clear()
        out = ddim_sample(oracle, sched, (2, 64, 3), steps=steps)
        assert torch.allclose(out, target.expand(2, 64, 3), atol=1e-3)
        assert first[0].abs().max() <= 3.0  # initial noise is clamped
    assert ddim_timesteps(1000, 10)[0] == 999 and ddim_timesteps(1000, 10)[-1] == 0
    assert len(set(ddim_timesteps(1000, 1000))) == 1000


def test_training_loss_is_zero_for_the_true_noise():
    sched = Schedule()
    x0 = torch.randn(2, 50, 3)
    ab = sched.alphas_cumprod.float()
    seen = {}

    def cheat(xt, t):  # recover the noise from x_t exactly: loss must be ~0
        seen["t"] = t
        a = ab[t][:, None, None]
        return (xt - a.sqrt() * x0) / (1 - a).sqrt()

    loss = training_loss(cheat, sched, x0, torch.Generator().manual_seed(0))
    assert float(loss) < 1e-6 and seen["t"].shape == (2,)


def test_ddim_from_a_guess_starts_at_t_start_near_the_guess():
    sched = Schedule()
    guess = torch.randn(2, 64, 3)
    seen = []

    def zero(x, t):  # a denoiser that sees no noise: the sample stays where it starts
        seen.append(int(t[0]))
        return torch.zeros_like(x)

    out = ddim_sample(zero, sched, (2, 64, 3), steps=4, x_start=guess, t_start=100)
    assert seen[0] == 100 and seen[-1] == 0 and len(seen) == 4
    ab = float(sched.alphas_cumprod[100])
    # x_t = sqrt(ab) guess + sqrt(1 - ab) noise and eps = 0 everywhere: x0 = x_t / sqrt(ab)
    err = (out - guess).std() / ((1 - ab) / ab) ** 0.5
    assert 0.8 < float(err) < 1.2
    with pytest.raises(ValueError, match="t_start"):
        ddim_sample(zero, sched, (2, 64, 3), x_start=guess)
    with pytest.raises(ValueError, match="shape"):
        ddim_sample(zero, sched, (1, 64, 3), x_start=guess, t_start=10)
    assert ddim_timesteps(1000, 5, start=200) == [200, 150, 100, 50, 0]


def test_training_loss_keeps_to_t_max():
    sched = Schedule()
    seen = []

    def record(xt, t):
        seen.append(t)
        return torch.zeros_like(xt)

    g = torch.Generator().manual_seed(0)
    for _ in range(20):
        training_loss(record, sched, torch.randn(8, 10, 3), g, t_max=10)
    t = torch.cat(seen)
    assert int(t.max()) <= 10 and int(t.min()) >= 0 and len(set(t.tolist())) > 5
