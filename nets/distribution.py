"""The action distributions: a Gaussian over every ant's action with one std per action
dimension, shared by all ants (the default), and the original's discrete buckets (`AntCategorical`).

rsl-rl's own GaussianDistribution keeps one std per entry of the flat (B, A * 3) action, which
ties a model to A. Here the std has shape (3,), so a model trained with 5 ants loads with 8,
and the ant mask takes inactive ants out of the log-probability, the entropy and the KL.
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
from rsl_rl.modules.distribution import Distribution

_LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)
MIN_STD = 1e-3
"""The std's default lower clamp (keeps the log-probability finite)."""


class AntGaussian(Distribution):
    """Diagonal Gaussian per ant; the team's log-probability is the sum over active ants.

    Args:
        output_dim: Action dimensions per ant (3: forward, strafe, turn).
        init_std: Initial standard deviation of every dimension.
        min_std: Lower clamp of the std (keeps the log-probability finite).
        max_std: Upper clamp of the std, or None. The world clips actions to [-1, 1], so a std
            far above 1 only makes them bang-bang, and with an entropy bonus nothing else stops
            it growing.
    """

    def __init__(self, output_dim: int, init_std: float = 1.0, min_std: float = MIN_STD,
                 max_std: float | None = None) -> None:
        super().__init__(output_dim)
        if not init_std > min_std > 0 or (max_std is not None and not max_std >= init_std):
            raise ValueError(f"AntGaussian needs max_std >= init_std > min_std > 0; got init_std={init_std}, "
                             f"min_std={min_std}, max_std={max_std}.")
        self.log_std = nn.Parameter(torch.full((output_dim,), math.log(init_std)))
        self.min_log_std = math.log(min_std)
        self.max_log_std = math.log(max_std) if max_std is not None else None
        self._mean = self._std = self._mask = None

    def clamped_std(self) -> torch.Tensor:
        """The std every ant acts with, log_std clamped to [min_std, max_std]. Shape: (3,)."""
        return self.log_std.clamp(self.min_log_std, self.max_log_std).exp()

    def update(self, mean: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        """Set the distribution for one batch.

        Args:
            mean: Action means. Shape: (..., A * act_dim).
            mask: Active ants. Shape: (..., A) bool or float; None means all active.
        """
        mean = mean.float()
        *lead, n = mean.shape
        self._mean = mean.view(*lead, n // self.output_dim, self.output_dim)  # (..., A, 3)
        self._std = self.clamped_std()
        self._mask = (torch.ones(self._mean.shape[:-1], device=mean.device) if mask is None
                      else mask.to(mean.dtype))  # (..., A)

    def sample(self) -> torch.Tensor:
        """Shape: (..., A * act_dim)."""
        x = self._mean + self._std * torch.randn_like(self._mean)
        return x.flatten(-2)

    def deterministic_output(self, mlp_output: torch.Tensor) -> torch.Tensor:
        return mlp_output

    def as_deterministic_output_module(self) -> nn.Module:
        return nn.Identity()

    @property
    def input_dim(self) -> int:
        return self.output_dim

    @property
    def mean(self) -> torch.Tensor:
        return self._mean.flatten(-2)

    @property
    def std(self) -> torch.Tensor:
        return self._std.expand_as(self._mean).flatten(-2)

    @property
    def entropy(self) -> torch.Tensor:
        """Entropy of the active ants' joint action. Shape: (...)."""
        per_ant = (0.5 + _LOG_SQRT_2PI + self._std.log()).sum()
        return per_ant * self._mask.sum(-1)

    @property
    def params(self) -> tuple[torch.Tensor, ...]:
        """(mean (..., A*3), std (..., A*3), mask (..., A) float): enough to rebuild it for the KL."""
        return self.mean, self.std, self._mask

    def _log_density(self, outputs: torch.Tensor) -> torch.Tensor:
        """Log-density of flat actions per ant and dimension. Shape: (..., A, 3)."""
        z = (outputs.float().view_as(self._mean) - self._mean) / self._std
        return -0.5 * z * z - self._std.log() - _LOG_SQRT_2PI

    def log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        """Log-density of flat actions, summed over dimensions and active ants. Shape: (...)."""
        return (self._log_density(outputs).sum(-1) * self._mask).sum(-1)

    def move_log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        """Log-density of the actions' move (forward, strafe), the turn left out, summed over
        the active ants. Shape: (...)."""
        return (self._log_density(outputs)[..., :2].sum(-1) * self._mask).sum(-1)

    def kl_divergence(self, old_params: tuple[torch.Tensor, ...], new_params: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """KL(old || new) summed over dimensions and the active ants (old mask). Shape: (...)."""
        mu0, s0, mask = old_params
        mu1, s1, _ = new_params
        kl = torch.log(s1 / s0) + (s0 * s0 + (mu0 - mu1) ** 2) / (2 * s1 * s1) - 0.5  # (..., A*3)
        kl = kl.view(*mask.shape, -1).sum(-1)  # (..., A)
        return (kl * mask).sum(-1)


class AntCategorical(Distribution):
    """The original's discrete action per ant, three independent categoricals shared by all ants:
    move amount (4 levels: 0, 1/3, 2/3 and all of `ant_force`), move angle (8 egocentric
    directions, 45 degrees apart, 0 = forward, counter-clockwise) and turn (5 levels of
    `ant_torque`: -1, -1/2, 0, 1/2, 1). Its grab bucket is disabled in its final code, so it is
    left out (`../shared/REFERENCE.md`, "Action per ant").

    Samples are the executed actions, (forward, strafe, turn) in [-1, 1] as the world takes them,
    so nothing else changes: `log_prob` reads the buckets back from them. A move of amount 0 is
    the same action at every angle, so its probability is the amount's alone (the probability of
    what the world executes); the entropy and the KL are those of the three categoricals, as a
    multi-categorical's. The team's log-probability, entropy and KL sum over the active ants.

    Speed: the log-probabilities are kept buckets-first, (17, ..., A), so a softmax or a sum over
    a bucket group reduces over the leading axis, vectorised across the samples, and a draw
    inverts each group's cumulative distribution with one uniform per ant (not one per bucket, as
    Gumbel-max would). With reductions over the short last axis (4, 8 or 5 long) and Gumbel-max
    draws the distribution alone took 14.6 ms per PPO minibatch pass of 4,096 worlds x 5 ants
    (update, draw, log-probability, entropy, backward and KL, one thread), as this does 9.9 and the
    Gaussian 2.2 (one-off timings in one process).

    Args:
        output_dim: Action dimensions per ant; must be 3 (forward, strafe, turn).
    """

    BUCKETS = (4, 8, 5)
    """Move amount, move angle, turn: the logits per ant, in this order."""
    LOGIT_FLOOR = -30.0
    """No bucket's logit is taken as more than 30 below its group's best (so no probability
    under about 1e-13, and no gradient to push one lower). `exp` of a number below about -87
    underflows, and the CPU's vectorised `exp` is then several times slower: as a trained
    policy sharpens, its rollouts and updates slowed down (a minibatch pass of the distribution
    at 4,096 x 5 with logits of spread 40 took 30 ms against 8 with spread 1, one-off)."""

    def __init__(self, output_dim: int) -> None:
        super().__init__(output_dim)
        if output_dim != 3:
            raise ValueError(f"AntCategorical acts on (forward, strafe, turn), 3 dimensions per ant; got {output_dim}.")
        self._lpt = self._p = None  # log-probabilities and probabilities, (17, ..., A)
        self._mask = None  # active ants, (..., A)

    @property
    def input_dim(self) -> int:
        return sum(self.BUCKETS)

    def _buckets_first(self, flat: torch.Tensor) -> torch.Tensor:
        """(..., A * 17) -> (17, ..., A), contiguous."""
        *lead, n = flat.shape
        return flat.float().view(*lead, n // self.input_dim, self.input_dim).movedim(-1, 0).contiguous()

    def _groups(self, xt: torch.Tensor) -> list[torch.Tensor]:
        return list(xt.split(self.BUCKETS, dim=0))

    def update(self, logits: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        """Set the distribution for one batch.

        Args:
            logits: Shape: (..., A * 17): per ant, 4 amount, 8 angle and 5 turn logits.
            mask: Active ants. Shape: (..., A) bool or float; None means all active.
        """
        groups = []
        for g in self._groups(self._buckets_first(logits)):
            # relative to the group's best: a shift, which the log-softmax ignores, so detaching it loses no gradient
            z = (g - g.detach().amax(0, keepdim=True)).clamp_min(self.LOGIT_FLOOR)
            groups.append(z - z.exp().sum(0, keepdim=True).log())
        self._lpt = torch.cat(groups, dim=0)
        self._p = self._lpt.exp()  # (17, ..., A), shared by sampling, the entropy and the moments
        self._mask = (torch.ones(self._lpt.shape[1:], device=logits.device) if mask is None
                      else mask.to(torch.float32))  # (..., A)

    @staticmethod
    def decode(amount: torch.Tensor, angle: torch.Tensor, turn: torch.Tensor) -> torch.Tensor:
        """Bucket indices (..., A) each to executed actions (..., A * 3)."""
        k = amount.float() / 3
        phi = angle.float() * (math.pi / 4)
        return torch.stack([k * torch.cos(phi), k * torch.sin(phi), turn.float() / 2 - 1], dim=-1).flatten(-2)

    @staticmethod
    def encode(actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Executed actions (..., A * 3) back to bucket indices (..., A) each (int64)."""
        x = actions.float().view(*actions.shape[:-1], -1, 3)
        f, s, t = x.unbind(-1)
        amount = torch.round(3 * torch.sqrt(f * f + s * s)).clamp(0, 3).long()
        angle = torch.round(torch.atan2(s, f) * (4 / math.pi)).long().remainder(8)
        turn = torch.round(2 * t + 2).clamp(0, 4).long()
        return amount, angle, turn

    def _mode_from(self, xt: torch.Tensor) -> torch.Tensor:
        return self.decode(*(_argmax0(g) for g in self._groups(xt)))

    def sample(self, generator: torch.Generator | None = None) -> torch.Tensor:
        """Executed actions drawn by inverting each categorical's cumulative distribution with one
        uniform per ant and group (noise from ``generator`` if given). Shape: (..., A * 3)."""
        p = self._p
        u = torch.rand((len(self.BUCKETS), *p.shape[1:]), generator=generator, device=p.device)
        picks = []
        for g, ug in zip(self._groups(p), u):  # bucket i where cdf(i - 1) <= u < cdf(i)
            cdf, n = g[0], torch.zeros_like(ug)
            for i in range(1, g.shape[0]):
                n = n + (cdf <= ug).float()
                if i < g.shape[0] - 1:
                    cdf = cdf + g[i]
            picks.append(n)
        return self.decode(*picks)

    def deterministic_output(self, mlp_output: torch.Tensor) -> torch.Tensor:
        """The most likely bucket of each categorical, as executed actions (..., A * 3)."""
        return self._mode_from(self._buckets_first(mlp_output))

    def as_deterministic_output_module(self) -> nn.Module:
        return _CategoricalMode(self)

    def _moments(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and std of the executed action per dimension, (..., A, 3) each."""
        pa, pg, pt = self._groups(self._p)
        dev, ones = pa.device, [1] * (pa.dim() - 1)

        def expect(p: torch.Tensor, values: torch.Tensor) -> torch.Tensor:
            return (p * values.view(-1, *ones)).sum(0)
        k, tv = torch.arange(4, device=dev) / 3, torch.arange(5, device=dev) / 2 - 1
        phi = torch.arange(8, device=dev) * (math.pi / 4)
        ek, ek2 = expect(pa, k), expect(pa, k * k)
        ec, es, ec2, es2 = (expect(pg, v) for v in (phi.cos(), phi.sin(), phi.cos() ** 2, phi.sin() ** 2))
        et, et2 = expect(pt, tv), expect(pt, tv * tv)
        mean = torch.stack([ek * ec, ek * es, et], dim=-1)
        second = torch.stack([ek2 * ec2, ek2 * es2, et2], dim=-1)
        return mean, (second - mean * mean).clamp_min(0.0).sqrt()

    @property
    def mean(self) -> torch.Tensor:
        """Expected executed action. Shape: (..., A * 3)."""
        return self._moments()[0].flatten(-2)

    @property
    def std(self) -> torch.Tensor:
        """Std of the executed action (what rsl-rl logs as the policy's std). Shape: (..., A * 3)."""
        return self._moments()[1].flatten(-2)

    @property
    def entropy(self) -> torch.Tensor:
        """Sum of the three categoricals' entropies over the active ants. Shape: (...)."""
        per_ant = -(self._p * self._lpt).sum(0)  # (..., A): the three groups' entropies added
        return (per_ant * self._mask).sum(-1)

    @property
    def params(self) -> tuple[torch.Tensor, ...]:
        """(log-probabilities (..., A * 17), mask (..., A) float): enough to rebuild it for the KL;
        batch-first, as rsl-rl's storage keeps them."""
        return self._lpt.movedim(0, -1).flatten(-2), self._mask

    def _log_prob_parts(self, outputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Per ant, the log-probability of the executed move (amount, and angle where the
        amount is not 0) and of the turn. Shapes: (..., A) each."""
        amount, angle, turn = self.encode(outputs)
        la, lg, lt = self._groups(self._lpt)
        pick = lambda lp, i: lp.gather(0, i.unsqueeze(0)).squeeze(0)  # noqa: E731
        return pick(la, amount) + torch.where(amount > 0, pick(lg, angle), 0.0), pick(lt, turn)

    def log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        """Log-probability of executed actions, summed over the active ants. Shape: (...)."""
        move, turn = self._log_prob_parts(outputs)
        return ((move + turn) * self._mask).sum(-1)

    def move_log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        """Log-probability of the actions' move (amount and angle), the turn left out, summed
        over the active ants. Shape: (...)."""
        return (self._log_prob_parts(outputs)[0] * self._mask).sum(-1)

    def kl_divergence(self, old_params: tuple[torch.Tensor, ...], new_params: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """KL(old || new) of the three categoricals, summed over the active ants (old mask). Shape: (...)."""
        lp0, mask = old_params
        lp1, _ = new_params
        kl = (lp0.exp() * (lp0 - lp1)).view(*mask.shape, -1).sum(-1)  # (..., A): the groups' KLs added
        return (kl * mask).sum(-1)


def _argmax0(g: torch.Tensor) -> torch.Tensor:
    """argmax over the leading (bucket) axis, the first on ties, as floats (..., A): a running
    maximum over the few buckets is pointwise work across the samples (`torch.argmax` over the
    leading axis took 2.6 ms at 4,096 worlds x 5 ants, one-off)."""
    best, idx = g[0], torch.zeros_like(g[0])
    for i in range(1, g.shape[0]):
        better = g[i] > best
        best, idx = torch.where(better, g[i], best), torch.where(better, float(i), idx)
    return idx


class _CategoricalMode(nn.Module):
    """Export-friendly: raw logits (..., A * 17) to the most likely executed actions (..., A * 3)."""

    def __init__(self, dist: AntCategorical) -> None:
        super().__init__()
        self.dist = dist

    def forward(self, logits: torch.Tensor) -> torch.Tensor:
        return self.dist.deterministic_output(logits)
