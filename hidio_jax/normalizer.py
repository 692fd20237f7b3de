"""Running per-dim statistics of the observation, and the normalisation they give (sac.normalize_observations).

    stats = init(obs_size)
    stats = update(stats, rollout_obs)          # [..., obs]; every collected observation, warm-up included
    x = normalize(stats, obs)                   # (obs - mean) / std, clipped

Why: a network's first layer sees each dim at its own scale. Reacher's raw observation reaches |x| ~ 60 (its
rolls wind up), and HIDIO's worker then ignores its option, whose embedding is |u| <= 1 (docs/algorithm.md: the
raw-observation runs discovered no options on Reacher). brax's SAC has the same switch (`normalize_observations`).

The agents keep the raw observation everywhere it is stored (the replay, the option transitions' s_{h,0}) and
normalise where a network reads it, with the statistics of the moment, so that stale samples are read at today's
scale. The statistics merge batch moments exactly (Chan et al.'s parallel update), over the devices too, so that
a run on several devices keeps the statistics of the same run on one.
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp

from hidio_jax.parallel import psum

# A dim that never moves keeps std at this floor rather than dividing by ~0; outputs are clipped to +-CLIP, so one
# outlier cannot saturate the first layer before the statistics have seen its like.
STD_MIN = 1e-3
CLIP = 10.0


@flax.struct.dataclass
class ObsStats:
    count: jax.Array  # float32 scalar: observations seen (exact to 2^24; past that the merge weights round)
    mean: jax.Array  # [obs]
    m2: jax.Array  # [obs]: sum of squared deviations from the mean


def init(size: int) -> ObsStats:
    return ObsStats(jnp.zeros((), jnp.float32), jnp.zeros(size, jnp.float32), jnp.zeros(size, jnp.float32))


def update(stats: ObsStats | None, x: jax.Array, axis_name: str | None = None) -> ObsStats | None:
    """The statistics with the batch x [..., obs] added (summed over `axis_name`'s devices where given); None
    (normalisation off) stays None."""
    if stats is None:
        return None
    x = x.reshape(-1, x.shape[-1]).astype(jnp.float32)
    n_b = psum(jnp.asarray(x.shape[0], jnp.float32), axis_name)
    mean_b = psum(jnp.sum(x, 0), axis_name) / n_b
    m2_b = psum(jnp.sum(jnp.square(x - mean_b), 0), axis_name)
    n = stats.count + n_b
    delta = mean_b - stats.mean
    return ObsStats(n, stats.mean + delta * (n_b / n), stats.m2 + m2_b + jnp.square(delta) * (stats.count * n_b / n))


def std(stats: ObsStats) -> jax.Array:
    """The population std per dim, floored at STD_MIN (1 before any observation)."""
    var = jnp.where(stats.count > 0, stats.m2 / jnp.maximum(stats.count, 1.0), 1.0)
    return jnp.maximum(jnp.sqrt(var), STD_MIN)


def normalize(stats: ObsStats | None, x: jax.Array) -> jax.Array:
    """(x - mean) / std, clipped to +-CLIP, over the last axis; x itself where stats is None (normalisation off)
    or has seen nothing yet."""
    if stats is None:
        return x
    return jnp.where(stats.count > 0, jnp.clip((x - stats.mean) / std(stats), -CLIP, CLIP), x)


def normalize_transitions(stats: ObsStats | None, batch: dict) -> dict:
    """A replay batch with its "obs" and "next_obs" normalised, the rest as it is."""
    return {**batch, "obs": normalize(stats, batch["obs"]), "next_obs": normalize(stats, batch["next_obs"])}


def in_policy(stats: ObsStats | None) -> dict:
    """The policy params' entry for the statistics: {"obs_norm": stats}, or nothing with them off."""
    return {} if stats is None else {"obs_norm": stats}
