"""On-device replay: a ring buffer laid out time-major per env, [rows, num_envs, ...] for every leaf.

Time-major per env means that the consecutive steps of one env are consecutive rows of one column, so a window
of L steps (HIDIO's option sub-trajectories) is L rows of a column: a cheap gather, never mixing envs. An insert
writes R rows in place (a ring write under donation, not a copy of the buffer), so its cost does not grow with
the capacity.

Row bookkeeping: `pos` is the next row to write and `size` the number of valid rows (<= rows). Logical index
i in [0, size) counts from the oldest valid row; its physical row is (pos - size + i) mod rows.
"""

from __future__ import annotations

from typing import Any

import flax.struct
import jax
import jax.numpy as jnp


@flax.struct.dataclass
class Replay:
    data: Any  # pytree; every leaf is [rows, num_envs, ...]
    pos: jax.Array  # int32 scalar
    size: jax.Array  # int32 scalar

    @property
    def rows(self) -> int:
        return jax.tree_util.tree_leaves(self.data)[0].shape[0]

    @property
    def num_envs(self) -> int:
        return jax.tree_util.tree_leaves(self.data)[0].shape[1]


def nbytes(tree) -> int:
    """Bytes held by a replay pytree (one buffer or several)."""
    return sum(x.size * x.dtype.itemsize for x in jax.tree_util.tree_leaves(tree))


def init(example, rows: int) -> Replay:
    """An empty buffer of `rows` time rows for a step pytree `example` whose leaves are [num_envs, ...]."""
    if rows < 1:
        raise ValueError(f"replay rows must be >= 1, got {rows}")
    data = jax.tree_util.tree_map(lambda x: jnp.zeros((rows, *x.shape), x.dtype), example)
    return Replay(data, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32))


def insert(replay: Replay, chunk) -> Replay:
    """Write a chunk whose leaves are [R, num_envs, ...] at the head, wrapping round, oldest rows overwritten."""
    r = jax.tree_util.tree_leaves(chunk)[0].shape[0]
    if r > replay.rows:
        raise ValueError(f"chunk of {r} rows does not fit a replay of {replay.rows} rows")
    idx = (replay.pos + jnp.arange(r)) % replay.rows
    data = jax.tree_util.tree_map(lambda buf, x: buf.at[idx].set(x.astype(buf.dtype)), replay.data, chunk)
    return Replay(data, (replay.pos + r) % replay.rows, jnp.minimum(replay.size + r, replay.rows))


def physical_row(replay: Replay, logical: jax.Array) -> jax.Array:
    return (replay.pos - replay.size + logical) % replay.rows


def sample_index(replay: Replay, key: jax.Array, batch: int, length=1) -> tuple[jax.Array, jax.Array]:
    """Uniform (logical end index, env) pairs whose window of `length` rows lies inside the valid data.

    The window of logical end i is rows i - length + 1 .. i: it never reaches past the write head (nothing newer
    than i exists in it) or behind the oldest valid row. Needs size >= length (the caller trains only then).
    `length` may be traced (a per-run option length), the draw is then the same as for that constant.
    """
    kt, ke = jax.random.split(key)
    lo = length - 1
    end = jax.random.randint(kt, (batch,), lo, jnp.maximum(replay.size, lo + 1))
    env = jax.random.randint(ke, (batch,), 0, replay.num_envs)
    return end, env


def gather(replay: Replay, end: jax.Array, env: jax.Array, length: int | None = None):
    """Leaves [B, ...] at (end, env), or windows [B, length, ...] whose last entry is the step at `end`."""
    if length is None:
        row = physical_row(replay, end)
        return jax.tree_util.tree_map(lambda x: x[row, env], replay.data)
    offsets = jnp.arange(length) - (length - 1)  # oldest first
    rows = physical_row(replay, end[:, None] + offsets[None])
    return jax.tree_util.tree_map(lambda x: x[rows, env[:, None]], replay.data)


def sample(replay: Replay, key: jax.Array, batch: int):
    """A uniform batch of single steps, leaves [B, ...]."""
    end, env = sample_index(replay, key, batch)
    return gather(replay, end, env)


def sample_windows(replay: Replay, key: jax.Array, batch: int, length: int, valid_length=None,
                   last_only: tuple[str, ...] = ()):
    """A uniform batch of windows of `length` consecutive steps of one env, leaves [B, length, ...].

    With `valid_length` (<= length, may be traced) the ends are drawn as for windows of that length: only the
    last valid_length rows of each window are sure to hold valid data, the older ones may be any row.
    The entries of a dict replay named in `last_only` come as windows of their last row alone, [B, 1, ...]: XLA
    gathers every row of a window even where a slice then keeps only the last (the same draw either way)."""
    end, env = sample_index(replay, key, batch, length if valid_length is None else valid_length)
    if not last_only:
        return gather(replay, end, env, length)
    unknown = sorted(set(last_only) - set(replay.data))
    if unknown:
        raise ValueError(f"last_only names {unknown}, not entries of the replay; valid: {sorted(replay.data)}")
    whole = {k: v for k, v in replay.data.items() if k not in last_only}
    last = {k: v for k, v in replay.data.items() if k in last_only}
    return {**gather(replay.replace(data=whole), end, env, length),
            **gather(replay.replace(data=last), end, env, 1)}


# --- a ring per env, for records that some steps make and others do not (HIDIO's option transitions) ----------
@flax.struct.dataclass
class EnvRing:
    """Leaves [rows, num_envs, ...]; env n writes its own records at its own head pos[n] and holds size[n].

    The ring wraps at `capacity` <= rows, a value rather than a shape, so that runs with different capacities
    share one program (the rows past it stay unused)."""

    data: Any
    pos: jax.Array  # int32 [num_envs]
    size: jax.Array  # int32 [num_envs]
    capacity: jax.Array  # int32 scalar

    @property
    def rows(self) -> int:
        return jax.tree_util.tree_leaves(self.data)[0].shape[0]


def init_env_ring(example, rows: int, capacity: int | None = None) -> EnvRing:
    capacity = rows if capacity is None else capacity
    if not 1 <= capacity <= rows:
        raise ValueError(f"ring capacity must be in [1, rows={rows}], got {capacity} (rows >= 1 too)")
    n = jax.tree_util.tree_leaves(example)[0].shape[0]
    data = jax.tree_util.tree_map(lambda x: jnp.zeros((rows, *x.shape), x.dtype), example)
    return EnvRing(data, jnp.zeros(n, jnp.int32), jnp.zeros(n, jnp.int32), jnp.asarray(capacity, jnp.int32))


def insert_masked(ring: EnvRing, chunk, valid: jax.Array) -> EnvRing:
    """Append, per env, the rows of a [R, num_envs, ...] chunk where valid [R, num_envs] is set, in time order.

    One scatter per leaf for the whole chunk, not a step at a time: record t of env n goes to its head plus the
    records it made before t in this chunk. Rows that record nothing go out of bounds and are dropped (no read of
    the old row, no select); of an env's records beyond `capacity` in one chunk only the last `capacity` are
    written, as appending them one by one would leave them."""
    ok = valid > 0
    made = jnp.cumsum(ok.astype(jnp.int32), axis=0)  # [R, N]: env n's records in this chunk up to row t
    total = made[-1]
    kept = ok & (made > total[None] - ring.capacity)
    at = jnp.where(kept, (ring.pos[None] + made - 1) % ring.capacity, ring.rows)
    envs = jnp.broadcast_to(jnp.arange(ok.shape[1])[None], ok.shape)
    data = jax.tree_util.tree_map(lambda buf, x: buf.at[at, envs].set(x.astype(buf.dtype), mode="drop"),
                                  ring.data, chunk)
    return ring.replace(data=data, pos=(ring.pos + total) % ring.capacity,
                        size=jnp.minimum(ring.size + total, ring.capacity))


def sample_env_ring(ring: EnvRing, key: jax.Array, batch: int):
    """Uniform over all held records: record i of the sum(size) held, counted env by env, is the env whose
    cumulative size first exceeds i, at logical row i - (records of the envs before it).

    The search is unrolled (log2(num_envs) steps of straight-line code that XLA fuses): jax.random.choice's
    default search is a while loop, 46 kernels of each iteration of HIDIO's Reacher loop at 1024 envs (a profile
    on one H200, 2026-12-23), a fifth of all the kernels it has beyond our SAC's."""
    cum = jnp.cumsum(ring.size)
    i = jax.random.randint(key, (batch,), 0, jnp.maximum(cum[-1], 1))
    env = jnp.minimum(jnp.searchsorted(cum, i, side="right", method="scan_unrolled"), ring.size.shape[0] - 1)
    size = jnp.maximum(ring.size[env], 1)
    logical = i - (cum[env] - ring.size[env])
    row = (ring.pos[env] - size + logical) % ring.capacity
    return jax.tree_util.tree_map(lambda x: x[row, env], ring.data)


def partition_specs(tree, num_envs: int):
    """The PartitionSpecs of a replay pytree (Replay / EnvRing members) with its env axis sharded
    (hidio_jax/parallel.py): data [rows, envs, ...] on axis 1, an EnvRing's per-env heads on axis 0, the rest
    (the shared head and size of a Replay, a ring's capacity) replicated."""
    from jax.sharding import PartitionSpec as P

    from hidio_jax.parallel import AXIS, sharded_along

    def one(r):
        if isinstance(r, Replay):
            return Replay(sharded_along(r.data, 1, num_envs), P(), P())
        if isinstance(r, EnvRing):
            return EnvRing(sharded_along(r.data, 1, num_envs), P(AXIS), P(AXIS), P())
        raise TypeError(f"not a replay member: {type(r).__name__}")

    return jax.tree_util.tree_map(one, tree, is_leaf=lambda x: isinstance(x, Replay | EnvRing))
