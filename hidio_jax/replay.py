"""On-device replay: a ring buffer laid out time-major per env, [rows, num_envs, ...] for every field.

Time-major per env means that the consecutive steps of one env are consecutive rows of one column, so a window
of L steps (HIDIO's option sub-trajectories) is L rows of a column: a cheap gather, never mixing envs. An insert
writes R rows in place (a ring write under donation, not a copy of the buffer), so its cost does not grow with
the capacity.

The fields of a record are packed side by side into one array per group ([rows, num_envs, width]; `Layout`), so
an insert is one write and a sample one gather per group, not one per field: on a GPU each is a kernel, and
HIDIO's twelve fields made the replay 12% of its step (docs/notebook/benchmarks_history.md,
"The whole loop"). `fields`
gives the buffer back as the record's pytree.

Row bookkeeping: `pos` is the next row to write and `size` the number of valid rows (<= rows). Logical index
i in [0, size) counts from the oldest valid row; its physical row is (pos - size + i) mod rows.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

FULL, END = "full", "end"  # the parts of a window: every row, or its last row alone (`init`'s end_only)


@dataclasses.dataclass(frozen=True)
class Slot:
    group: str
    start: int
    stop: int
    shape: tuple[int, ...]  # the field's own shape, past the [rows, num_envs] (or [B, ...]) leading axes
    dtype: str


@dataclasses.dataclass(frozen=True)
class Layout:
    """Where each field of a record lies in the packed groups. A group holds the fields of one part (FULL or END)
    whose dtypes share a storage dtype: every 4-byte dtype is stored as float32 (int32 bit for bit, by bitcast),
    any other in a group of its own dtype. Static (hashable): it travels as pytree metadata, not as data."""

    treedef: Any
    slots: tuple[Slot, ...]
    groups: tuple[tuple[str, str, int], ...]  # (name, storage dtype, width)

    def pack(self, tree) -> dict:
        """The fields of `tree` (leaves [*leading axes, *field shape]: a chunk's [R, num_envs], a whole buffer's
        [rows, num_envs], a group's [runs, rows, num_envs]) side by side, {group: [*leading axes, width]}."""
        leaves = self.treedef.flatten_up_to(tree)
        parts: dict[str, list] = {name: [] for name, _, _ in self.groups}
        storage = {name: dt for name, dt, _ in self.groups}
        for slot, x in zip(self.slots, leaves, strict=True):
            x = jnp.asarray(x).astype(slot.dtype)
            x = x.reshape(*x.shape[:x.ndim - len(slot.shape)], slot.stop - slot.start)
            if x.dtype != storage[slot.group]:
                x = jax.lax.bitcast_convert_type(x, storage[slot.group])
            parts[slot.group].append(x)
        return {name: xs[0] if len(xs) == 1 else jnp.concatenate(xs, axis=-1) for name, xs in parts.items()}

    def unpack(self, packed: dict):
        """The record's pytree from packed groups [*lead, width] (any leading axes; groups may differ in them)."""
        out = []
        for slot in self.slots:
            x = packed[slot.group][..., slot.start:slot.stop]
            if x.dtype != slot.dtype:
                x = jax.lax.bitcast_convert_type(x, slot.dtype)
            out.append(x.reshape(*x.shape[:-1], *slot.shape))
        return jax.tree_util.tree_unflatten(self.treedef, out)


def layout_of(example, end_only: tuple[str, ...] = ()) -> Layout:
    """The layout of records like `example` (leaves [num_envs, ...]); the entries of a dict record named in
    `end_only` go to END groups, which `sample_windows` gathers at a window's last row alone."""
    if end_only:
        keys = sorted(example) if isinstance(example, dict) else []
        unknown = sorted(set(end_only) - set(keys))
        if unknown:
            raise ValueError(f"end_only names {unknown}, not entries of the record; valid: {keys}")
    paths, treedef = jax.tree_util.tree_flatten_with_path(example)
    slots, width, storage = [], {}, {}
    for path, x in paths:
        dt = jnp.dtype(x.dtype)
        kind = "float32" if dt.itemsize == 4 else dt.name
        top = getattr(path[0], "key", None) if path else None
        name = f"{END if top in end_only else FULL}:{kind}"
        size = int(np.prod(x.shape[1:], dtype=int))
        start = width.get(name, 0)
        slots.append(Slot(name, start, start + size, tuple(x.shape[1:]), dt.name))
        width[name], storage[name] = start + size, kind
    return Layout(treedef, tuple(slots), tuple((n, storage[n], w) for n, w in width.items()))


def _empty(layout: Layout, rows: int, num_envs: int) -> dict:
    return {name: jnp.zeros((rows, num_envs, w), dt) for name, dt, w in layout.groups}


@flax.struct.dataclass
class Replay:
    data: dict  # the packed groups, each [rows, num_envs, width]
    pos: jax.Array  # int32 scalar
    size: jax.Array  # int32 scalar
    layout: Layout = flax.struct.field(pytree_node=False, default=None)

    @property
    def rows(self) -> int:
        return jax.tree_util.tree_leaves(self.data)[0].shape[0]

    @property
    def num_envs(self) -> int:
        return jax.tree_util.tree_leaves(self.data)[0].shape[1]

    @property
    def fields(self):
        """The whole buffer as the record's pytree, leaves [rows, num_envs, ...]."""
        return self.layout.unpack(self.data)


def nbytes(tree) -> int:
    """Bytes held by a replay pytree (one buffer or several)."""
    return sum(x.size * x.dtype.itemsize for x in jax.tree_util.tree_leaves(tree))


def init(example, rows: int, end_only: tuple[str, ...] = ()) -> Replay:
    """An empty buffer of `rows` time rows for a step pytree `example` whose leaves are [num_envs, ...]; the
    entries named in `end_only` are those `sample_windows` gives at a window's last row alone."""
    if rows < 1:
        raise ValueError(f"replay rows must be >= 1, got {rows}")
    layout = layout_of(example, end_only)
    n = jax.tree_util.tree_leaves(example)[0].shape[0]
    return Replay(_empty(layout, rows, n), jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32), layout)


def insert(replay: Replay, chunk) -> Replay:
    """Write a chunk whose leaves are [R, num_envs, ...] at the head, wrapping round, oldest rows overwritten."""
    r = jax.tree_util.tree_leaves(chunk)[0].shape[0]
    if r > replay.rows:
        raise ValueError(f"chunk of {r} rows does not fit a replay of {replay.rows} rows")
    idx = (replay.pos + jnp.arange(r)) % replay.rows
    packed = replay.layout.pack(chunk)
    data = {name: buf.at[idx].set(packed[name]) for name, buf in replay.data.items()}
    return replay.replace(data=data, pos=(replay.pos + r) % replay.rows, size=jnp.minimum(replay.size + r, replay.rows))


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


def _gather_packed(replay: Replay, end: jax.Array, env: jax.Array, length: int | None, groups) -> dict:
    if length is None:
        row = physical_row(replay, end)
        return {g: replay.data[g][row, env] for g in groups}
    offsets = jnp.arange(length) - (length - 1)  # oldest first
    rows = physical_row(replay, end[:, None] + offsets[None])
    return {g: replay.data[g][rows, env[:, None]] for g in groups}


def gather(replay: Replay, end: jax.Array, env: jax.Array, length: int | None = None):
    """Leaves [B, ...] at (end, env), or windows [B, length, ...] whose last entry is the step at `end`."""
    return replay.layout.unpack(_gather_packed(replay, end, env, length, replay.data))


def sample(replay: Replay, key: jax.Array, batch: int):
    """A uniform batch of single steps, leaves [B, ...]."""
    end, env = sample_index(replay, key, batch)
    return gather(replay, end, env)


def sample_windows(replay: Replay, key: jax.Array, batch: int, length: int, valid_length=None):
    """A uniform batch of windows of `length` consecutive steps of one env, leaves [B, length, ...].

    With `valid_length` (<= length, may be traced) the ends are drawn as for windows of that length: only the
    last valid_length rows of each window are sure to hold valid data, the older ones may be any row.
    The entries `init` was given as end_only come as windows of their last row alone, [B, 1, ...]: XLA gathers
    every row of a window even where a slice then keeps only the last (the same draw either way)."""
    end, env = sample_index(replay, key, batch, length if valid_length is None else valid_length)
    full = [g for g in replay.data if g.startswith(FULL)]
    last = [g for g in replay.data if g.startswith(END)]
    return replay.layout.unpack({**_gather_packed(replay, end, env, length, full),
                                 **_gather_packed(replay, end, env, 1, last)})


# --- a ring per env, for records that some steps make and others do not (HIDIO's option transitions) ----------
@flax.struct.dataclass
class EnvRing:
    """Leaves [rows, num_envs, ...]; env n writes its own records at its own head pos[n] and holds size[n].

    The ring wraps at `capacity` <= rows, a value rather than a shape, so that runs with different capacities
    share one program (the rows past it stay unused)."""

    data: dict  # the packed groups, each [rows, num_envs, width]
    pos: jax.Array  # int32 [num_envs]
    size: jax.Array  # int32 [num_envs]
    capacity: jax.Array  # int32 scalar
    layout: Layout = flax.struct.field(pytree_node=False, default=None)

    @property
    def rows(self) -> int:
        return jax.tree_util.tree_leaves(self.data)[0].shape[0]

    @property
    def fields(self):
        """The whole ring as the record's pytree, leaves [rows, num_envs, ...]."""
        return self.layout.unpack(self.data)


def init_env_ring(example, rows: int, capacity: int | None = None) -> EnvRing:
    capacity = rows if capacity is None else capacity
    if not 1 <= capacity <= rows:
        raise ValueError(f"ring capacity must be in [1, rows={rows}], got {capacity} (rows >= 1 too)")
    n = jax.tree_util.tree_leaves(example)[0].shape[0]
    layout = layout_of(example)
    return EnvRing(_empty(layout, rows, n), jnp.zeros(n, jnp.int32), jnp.zeros(n, jnp.int32),
                   jnp.asarray(capacity, jnp.int32), layout)


def insert_masked(ring: EnvRing, chunk, valid: jax.Array) -> EnvRing:
    """Append, per env, the rows of a [R, num_envs, ...] chunk where valid [R, num_envs] is set, in time order.

    One scatter per group for the whole chunk, not a step at a time: record t of env n goes to its head plus the
    records it made before t in this chunk. Rows that record nothing go out of bounds and are dropped (no read of
    the old row, no select); of an env's records beyond `capacity` in one chunk only the last `capacity` are
    written, as appending them one by one would leave them."""
    ok = valid > 0
    made = jnp.cumsum(ok.astype(jnp.int32), axis=0)  # [R, N]: env n's records in this chunk up to row t
    total = made[-1]
    kept = ok & (made > total[None] - ring.capacity)
    at = jnp.where(kept, (ring.pos[None] + made - 1) % ring.capacity, ring.rows)
    envs = jnp.broadcast_to(jnp.arange(ok.shape[1])[None], ok.shape)
    packed = ring.layout.pack(chunk)
    data = {name: buf.at[at, envs].set(packed[name], mode="drop") for name, buf in ring.data.items()}
    return ring.replace(data=data, pos=(ring.pos + total) % ring.capacity,
                        size=jnp.minimum(ring.size + total, ring.capacity))


def sample_env_ring(ring: EnvRing, key: jax.Array, batch: int):
    """Uniform over all held records: record i of the sum(size) held, counted env by env, is the env whose
    cumulative size first exceeds i, at logical row i - (records of the envs before it).

    The search is unrolled (log2(num_envs) steps of straight-line code that XLA fuses): jax.random.choice's
    default search is a while loop, 46 kernels of each iteration of HIDIO's Reacher loop at 1024 envs (a profile
    on one H200), a fifth of all the kernels it has beyond our SAC's."""
    cum = jnp.cumsum(ring.size)
    i = jax.random.randint(key, (batch,), 0, jnp.maximum(cum[-1], 1))
    env = jnp.minimum(jnp.searchsorted(cum, i, side="right", method="scan_unrolled"), ring.size.shape[0] - 1)
    size = jnp.maximum(ring.size[env], 1)
    logical = i - (cum[env] - ring.size[env])
    row = (ring.pos[env] - size + logical) % ring.capacity
    return ring.layout.unpack({name: x[row, env] for name, x in ring.data.items()})


def is_buffer(x) -> bool:
    """Whether a node of a replay pytree is one of its buffers (the tree_map is_leaf of code that walks them)."""
    return isinstance(x, Replay | EnvRing)


def partition_specs(tree, num_envs: int):
    """The PartitionSpecs of a replay pytree (Replay / EnvRing members) with its env axis sharded
    (hidio_jax/parallel.py): data [rows, envs, ...] on axis 1, an EnvRing's per-env heads on axis 0, the rest
    (the shared head and size of a Replay, a ring's capacity) replicated."""
    from jax.sharding import PartitionSpec as P

    from hidio_jax.parallel import AXIS, sharded_along

    def one(r):
        if isinstance(r, Replay):
            return r.replace(data=sharded_along(r.data, 1, num_envs), pos=P(), size=P())
        if isinstance(r, EnvRing):
            return r.replace(data=sharded_along(r.data, 1, num_envs), pos=P(AXIS), size=P(AXIS), capacity=P())
        raise TypeError(f"not a replay member: {type(r).__name__}")

    return jax.tree_util.tree_map(one, tree, is_leaf=is_buffer)
