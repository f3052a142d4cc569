"""Schedule, sampler and initialisation of the joint diffusion head."""

from __future__ import annotations

import math

import torch

from rig_lightning.model import RigAnything
from rig_lightning.model.diffusion import Schedule, cosine_alphas_cumprod, respaced_timesteps


def f(u: float) -> float:  # the cosine schedule's alpha_bar(u) before normalisation
    return math.cos((u + 0.008) / 1.008 * math.pi / 2) ** 2


def test_cosine_alphas_match_hand_computed_values():
    abar = cosine_alphas_cumprod(1000)
    assert abar.shape == (1000,) and abar.dtype == torch.float64
    # the product telescopes while no beta is clipped: alpha_bar_t = f((t + 1) / T) / f(0)
    for t in [0, 1, 10, 250, 499, 750, 900, 990]:
        assert abs(abar[t].item() - f((t + 1) / 1000) / f(0)) < 1e-9, t
    assert abs(abar[0].item() - (1 - 4.1284e-5)) < 1e-8  # beta_0 of improved DDPM
    assert abs(abar[499].item() - 0.49384) < 1e-5  # about half way at mid schedule
    # the last beta (1 - f(1)/f(0.999) = 1) is clipped to 0.999
    assert abs(abar[999].item() - abar[998].item() * 0.001) < 1e-12
    assert torch.all(abar[1:] < abar[:-1])


def test_fifty_respaced_steps():
    steps = respaced_timesteps(1000, 50)
    assert len(steps) == 50 and len(set(steps.tolist())) == 50
    assert steps[:6].tolist() == [0, 20, 41, 61, 82, 102]  # round(i * 999 / 49)
    assert steps[-2:].tolist() == [979, 999]
    assert torch.all(steps[1:] > steps[:-1])


def test_respaced_chain_coefficients():
    s = Schedule(1000, 50)
    abar = cosine_alphas_cumprod(1000)[s.steps]
    # consecutive respaced alphas multiply back to alpha_bar
    beta = 1 - abar / torch.cat([torch.ones(1, dtype=abar.dtype), abar[:-1]])
    torch.testing.assert_close(torch.cumprod(1 - beta, 0).float(), abar.float())
    # the last reverse step returns the predicted x0 with no noise
    assert s.post_c0[0] == 1 and s.post_ct[0] == 0 and s.post_std[0] == 0
    assert torch.all(s.post_std[1:] > 0)


def test_sampler_with_the_exact_denoiser_of_a_gaussian():
    """For data N(mu, sigma^2), E[eps | x_t] is known in closed form; sampling with it must
    give samples of mean mu and standard deviation ~sigma, and temperature 0 shrinks the spread.
    """
    s = Schedule(1000, 50)
    mu, sigma = torch.tensor([0.5, -1.0, 0.0]), 0.6
    abar = cosine_alphas_cumprod(1000).float()

    def eps(x, i):
        a = abar[s.steps[i]]
        return (1 - a).sqrt() * (x - a.sqrt() * mu) / (a * sigma**2 + 1 - a)

    g = torch.Generator().manual_seed(0)
    x = s.sample(eps, torch.randn(20000, 3, generator=g), 1.0, clip=10.0, generator=g)
    torch.testing.assert_close(x.mean(0), mu, atol=0.03, rtol=0)
    assert abs(x.std(0).mean().item() - sigma) < 0.05
    cold = s.sample(eps, torch.randn(20000, 3, generator=g), 0.0, clip=10.0, generator=g)
    assert cold.std(0).mean().item() < 0.5 * sigma


def test_velocity_target_and_its_sampler_agree_with_eps():
    """v = sqrt(abar) eps - sqrt(1 - abar) x0 gives back x0 and eps from x_t; sampling with the
    exact v-denoiser of a Gaussian (target "v") draws what the exact eps-denoiser draws with
    the same random numbers."""
    s = Schedule(1000, 50)
    x0, noise, t = torch.randn(5, 3), torch.randn(5, 3), torch.tensor([0, 10, 499, 900, 999])
    a, b = s.sqrt_abar[t, None], s.sqrt_1m_abar[t, None]
    x_t, v = s.add_noise(x0, t, noise), s.velocity(x0, t, noise)
    torch.testing.assert_close(a * x_t - b * v, x0, atol=1e-5, rtol=0)
    torch.testing.assert_close(b * x_t + a * v, noise, atol=1e-5, rtol=0)

    mu, sigma = torch.tensor([0.5, -1.0, 0.0]), 0.6
    abar = cosine_alphas_cumprod(1000).float()

    def eps(x, i):
        a = abar[s.steps[i]]
        return (1 - a).sqrt() * (x - a.sqrt() * mu) / (a * sigma**2 + 1 - a)

    def velocity(x, i):  # (eps - sqrt(1 - abar) x) / sqrt(abar), from x0 = (x - b eps) / a
        a = abar[s.steps[i]]
        return (eps(x, i) - (1 - a).sqrt() * x) / a.sqrt()

    start = torch.randn(2000, 3, generator=torch.Generator().manual_seed(0))
    from_eps = s.sample(eps, start, 1.0, clip=10.0, generator=torch.Generator().manual_seed(1))
    from_v = s.sample(velocity, start, 1.0, clip=10.0, generator=torch.Generator().manual_seed(1), target="v")
    torch.testing.assert_close(from_v, from_eps, atol=1e-3, rtol=0)


def test_head_predicts_zero_at_init_and_keeps_it_after_reinit():
    torch.manual_seed(0)
    model = RigAnything.from_preset("tiny")
    head = model.joint_head
    x, t = torch.randn(7, 3), torch.randint(0, 1000, (7,))
    context = torch.randn(7, model.config.width)

    def predicted():
        return head.denoise(x, head.modulations(head.embed_time(t) + head.cond_proj(context)))

    assert torch.count_nonzero(predicted()) == 0
    model._init_weights()
    assert torch.count_nonzero(predicted()) == 0
    # only AdaLN-Zero layers are zero: the rest was initialised normally
    assert head.inp.weight.abs().sum() > 0 and head.cond_proj.weight.abs().sum() > 0
    # the training loss of a zero predictor is E[noise^2] = 1
    loss = head.loss(context, torch.rand(7, 3) - 0.5)
    assert 0.5 < loss.item() < 1.5
