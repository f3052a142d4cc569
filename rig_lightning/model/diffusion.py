"""The next-joint diffusion head (MAR style): a small AdaLN MLP that denoises one 3-D joint.

Schedule: the cosine schedule of improved DDPM over `diffusion_steps` (1000) training steps.
The network predicts the noise (epsilon, as MAR) or the velocity v = sqrt(abar) eps -
sqrt(1 - abar) x0 (Salimans & Ho, 2022), the `diffusion_target` of the config. In terms of the
error on x0 the eps loss weighs a timestep by its SNR and the v loss by 1 + SNR: at high noise,
where the head can only guess x0 from the transformer's context, the eps loss sends the context
almost no gradient and the v loss behaves like the L2 regression (docs/learning_speed.md).
Sampling runs ancestral DDPM steps on `sampling_steps`
(50 in the paper preset, 20 in `small`) evenly respaced timesteps, with the posterior variance of the respaced chain; as in MAR the
temperature multiplies the standard deviation of the noise added at every step.

The head works in its own units: metric joint coordinates (in [-0.5, 0.5]) times `joint_scale`,
so that the target has roughly unit scale; `loss` takes and `sample` returns metric coordinates.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def cosine_alphas_cumprod(num_steps: int, s: float = 0.008, max_beta: float = 0.999) -> Tensor:
    """alpha_bar_t for t = 0..num_steps-1 (float64) of the improved-DDPM cosine schedule.

    f(u) = cos^2((u + s) / (1 + s) * pi / 2); beta_t = min(1 - f((t+1)/T) / f(t/T), max_beta);
    alpha_bar_t = prod_{i <= t} (1 - beta_i).
    """
    u = torch.arange(num_steps + 1, dtype=torch.float64) / num_steps
    f = torch.cos((u + s) / (1 + s) * math.pi / 2) ** 2
    betas = (1 - f[1:] / f[:-1]).clamp(max=max_beta)
    return torch.cumprod(1 - betas, dim=0)


def respaced_timesteps(num_steps: int, num_sampling: int) -> Tensor:
    """`num_sampling` evenly spaced timesteps from 0 to num_steps-1 (both ends included)."""
    return torch.linspace(0, num_steps - 1, num_sampling, dtype=torch.float64).round().long()


class Schedule(nn.Module):
    """Buffers of the training chain and of the respaced sampling chain (not saved in checkpoints:
    they follow from the config)."""

    def __init__(self, num_steps: int, num_sampling: int):
        super().__init__()
        abar = cosine_alphas_cumprod(num_steps)
        steps = respaced_timesteps(num_steps, num_sampling)
        abar_s = abar[steps]  # alpha_bar of the respaced chain
        abar_prev = torch.cat([abar_s.new_ones(1), abar_s[:-1]])
        beta_s = 1 - abar_s / abar_prev
        buffers = {
            "sqrt_abar": abar.sqrt(),
            "sqrt_1m_abar": (1 - abar).sqrt(),
            "steps": steps,
            # x0 = x_coef * x_t + prediction_coef * prediction on the respaced chain:
            # eps: x0 = (x_t - sqrt(1 - abar) eps) / sqrt(abar); v: x0 = sqrt(abar) x_t - sqrt(1 - abar) v
            "x0_from_eps": torch.stack([abar_s.rsqrt(), -(1 / abar_s - 1).sqrt()]),
            "x0_from_v": torch.stack([abar_s.sqrt(), -(1 - abar_s).sqrt()]),
            # posterior q(x_{i-1} | x_i, x0) of the respaced chain: mean = c0 * x0 + ct * x_t
            "post_c0": beta_s * abar_prev.sqrt() / (1 - abar_s),
            "post_ct": (1 - abar_prev) * (1 - beta_s).sqrt() / (1 - abar_s),
            "post_std": (beta_s * (1 - abar_prev) / (1 - abar_s)).sqrt(),  # 0 at the last step
        }
        for name, value in buffers.items():
            self.register_buffer(name, value if name == "steps" else value.float(), persistent=False)
        self.num_steps = num_steps

    def add_noise(self, x0: Tensor, t: Tensor, noise: Tensor) -> Tensor:
        """x_t = sqrt(alpha_bar_t) x0 + sqrt(1 - alpha_bar_t) noise, for (N, C) x0 and (N,) t."""
        return self.sqrt_abar[t, None] * x0 + self.sqrt_1m_abar[t, None] * noise

    def velocity(self, x0: Tensor, t: Tensor, noise: Tensor) -> Tensor:
        """v = sqrt(alpha_bar_t) noise - sqrt(1 - alpha_bar_t) x0, the v-prediction target."""
        return self.sqrt_abar[t, None] * noise - self.sqrt_1m_abar[t, None] * x0

    def sample(
        self,
        predict_fn,
        x: Tensor,
        temperature: float,
        clip: float,
        generator: torch.Generator | None,
        target: str = "eps",
    ) -> Tensor:
        """Ancestral sampling on the respaced chain from start noise x (N, C).

        predict_fn(x, i) predicts the `target` ("eps" or "v") of x at respaced step i (timestep
        `steps[i]`). Predicted x0 is clipped to [-clip, clip]. One (N, C) noise draw per step
        except the last, whose posterior variance is zero.
        """
        # python floats and in-place updates: the head is tiny, so a step's time is the fixed cost
        # of its few dozen tensor ops on a CPU, and every op saved counts
        x0_coefs = self.x0_from_eps if target == "eps" else self.x0_from_v
        coefs = zip(*(b.tolist() for b in (*x0_coefs, self.post_c0, self.post_ct, self.post_std)))
        for i, (x_coef, prediction_coef, c0, ct, std) in reversed(list(enumerate(coefs))):
            x0 = torch.add(x * x_coef, predict_fn(x, i), alpha=prediction_coef).clamp_(-clip, clip)
            x = torch.add(x0 * c0, x, alpha=ct)
            if i > 0:
                noise = torch.randn(x.shape, generator=generator, device=x.device, dtype=x.dtype)
                x.add_(noise, alpha=temperature * std)
        return x


def timestep_embedding(t: Tensor, dim: int, max_period: float = 10000.0) -> Tensor:
    """(N,) timesteps -> (N, dim) sinusoidal features (cos half, sin half)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, device=t.device) / half)
    angles = t.float()[:, None] * freqs[None]
    return torch.cat([angles.cos(), angles.sin()], dim=-1)


class DiffusionJointHead(nn.Module):
    """eps_theta(j_t | t, Z) or v_theta: AdaLN residual MLP conditioned on time and context.

    c = TimeMLP(sinusoid(t)) + Linear(Z); each residual block is
    h + gate * MLP(LN(h) * (1 + scale) + shift) with (shift, scale, gate) from Linear(SiLU(c)),
    and the output layer is Linear(LN(h) * (1 + scale) + shift) (MLP: Linear, SiLU, Linear). All modulations come from one
    linear layer (`modulation`) since they share their input. `modulation` and `out` start at
    zero (AdaLN-Zero), so the head predicts 0 (eps or v) at init; `RigAnything._init_weights`
    keeps it.
    """

    def __init__(
        self,
        context_width: int,
        width: int,
        depth: int,
        joint_scale: float,
        num_steps: int,
        num_sampling: int,
        batch_mul: int,
        target: str = "eps",
    ):
        super().__init__()  # target: "eps" or "v" (RigAnythingConfig checks it)
        self.width, self.depth, self.target = width, depth, target
        self.joint_scale, self.batch_mul = joint_scale, batch_mul
        self.schedule = Schedule(num_steps, num_sampling)
        self.time_mlp = nn.Sequential(nn.Linear(width, width), nn.SiLU(), nn.Linear(width, width))
        self.cond_proj = nn.Linear(context_width, width)
        self.inp = nn.Linear(3, width)
        self.blocks = nn.ModuleList(
            nn.Sequential(nn.Linear(width, width), nn.SiLU(), nn.Linear(width, width)) for _ in range(depth)
        )
        self.modulation = nn.Linear(width, (3 * depth + 2) * width)
        self.out = nn.Linear(width, 3)
        # AdaLN scales act as (1 + scale): the ones are added to the modulation vector at once
        one = torch.zeros(3 * depth + 2, width)
        one[[3 * i + 1 for i in range(depth)] + [3 * depth + 1]] = 1
        self.register_buffer("scale_one", one.flatten(), persistent=False)

    def zero_init_layers(self) -> list[nn.Linear]:
        """The layers AdaLN-Zero starts at zero."""
        return [self.modulation, self.out]

    def embed_time(self, t: Tensor) -> Tensor:
        features = timestep_embedding(t, self.width).to(self.cond_proj.weight.dtype)
        return self.time_mlp(features)  # (N, w)

    def modulations(self, c: Tensor) -> Tensor:
        """AdaLN parameters (..., (3 * depth + 2) * w) of all layers for conditions c (..., w):
        (shift, 1 + scale, gate) per block, then (shift, 1 + scale) of the output layer."""
        return self.modulation(F.silu(c)) + self.scale_one

    def denoise(self, x: Tensor, mods: Tensor) -> Tensor:
        """Predicted eps or v (N, 3) for noisy joints x (N, 3) under modulations `mods`."""
        # F.linear on the layers' weights instead of module calls (each block's Sequential is
        # Linear, SiLU, Linear): sampling runs this `sampling_steps` times per joint, and on a CPU
        # the module call overhead was a large share of its time
        mods = mods.chunk(3 * self.depth + 2, dim=-1)
        h = F.linear(x, self.inp.weight, self.inp.bias)  # (N, w)
        for i, (fc1, _, fc2) in enumerate(self.blocks):
            shift, scale, gate = mods[3 * i : 3 * i + 3]
            hidden = F.silu(F.linear(_modulate(h, shift, scale), fc1.weight, fc1.bias))
            h = torch.addcmul(h, gate, F.linear(hidden, fc2.weight, fc2.bias))  # h + gate * block
        return F.linear(_modulate(h, mods[-2], mods[-1]), self.out.weight, self.out.bias)

    def loss(self, context: Tensor, joints: Tensor) -> Tensor:
        """Mean eps- (or v-) MSE for (N, d) contexts and (N, 3) metric targets, with `batch_mul`
        noise draws (timestep and noise) per target."""
        cond = self.cond_proj(context).repeat(self.batch_mul, 1)  # (N * m, w)
        x0 = (joints * self.joint_scale).repeat(self.batch_mul, 1)  # (N * m, 3)
        t = torch.randint(0, self.schedule.num_steps, (x0.shape[0],), device=x0.device)
        noise = torch.randn_like(x0)
        x_t = self.schedule.add_noise(x0, t, noise)
        predicted = self.denoise(x_t, self.modulations(self.embed_time(t) + cond))
        target = noise if self.target == "eps" else self.schedule.velocity(x0, t, noise)
        return F.mse_loss(predicted.float(), target.float())

    @torch.no_grad()
    def sample(
        self, context: Tensor, temperature: float = 1.0, generator: torch.Generator | None = None
    ) -> Tensor:
        """Draw one joint (N, 3), metric coordinates, per (N, d) context.

        Random numbers, in order: the start noise (N, 3), then one (N, 3) draw per step except
        the last. Predicted x0 is clipped to +-1 metric unit (twice the model frame's box; an
        offset from a point of the box to an inner joint is shorter).
        """
        s = self.schedule
        cond = self.cond_proj(context)  # (N, w)
        time = self.embed_time(s.steps)  # (S, w): the respaced timesteps, embedded once
        # the modulations do not depend on x: compute those of all S steps in one matmul
        # instead of S matrix-vector products (the largest weight of the head)
        mods = self.modulations(cond[:, None] + time[None]).unbind(1)  # S x (N, (3 * depth + 2) * w)
        x = torch.randn(context.shape[0], 3, generator=generator, device=context.device, dtype=context.dtype)

        def predict(x, i):
            return self.denoise(x, mods[i])

        x = s.sample(predict, x, temperature, clip=self.joint_scale, generator=generator, target=self.target)
        return x / self.joint_scale


def _modulate(h: Tensor, shift: Tensor, scale: Tensor) -> Tensor:
    """LayerNorm without affine parameters, then the AdaLN affine transform (scale holds 1 + s)."""
    return torch.addcmul(shift, F.layer_norm(h, h.shape[-1:], eps=1e-6), scale)
