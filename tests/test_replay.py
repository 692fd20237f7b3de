"""The time-major ring buffer: wrap-around, logical order, windows that never cross the write head or another env,
uniform sampling."""

import collections

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments.bench.common import count_primitives
from hidio_jax import replay as rb

N_ENVS = 2


def _chunk(t0, r):
    """Rows t0 .. t0+r-1; each entry holds (time, env) so that a gathered value says where it came from."""
    t = jnp.arange(t0, t0 + r)[:, None] * jnp.ones((1, N_ENVS), jnp.int32)
    env = jnp.ones((r, 1), jnp.int32) * jnp.arange(N_ENVS)[None]
    return {"t": t, "env": env, "x": jnp.stack([t, env], -1).astype(jnp.float32)}


def _filled(rows, inserts, r=2):
    buf = rb.init(jax.tree_util.tree_map(lambda x: x[0], _chunk(0, 1)), rows)
    for i in range(inserts):
        buf = rb.insert(buf, _chunk(i * r, r))
    return buf


def test_insert_wraps_round_and_overwrites_oldest():
    buf = _filled(rows=5, inserts=3)  # times 0..5 into 5 rows: time 0 overwritten by time 5
    assert int(buf.size) == 5 and int(buf.pos) == 1
    np.testing.assert_array_equal(buf.fields["t"][:, 0], [5, 1, 2, 3, 4])
    logical = rb.gather(buf, jnp.arange(5), jnp.zeros(5, jnp.int32))
    np.testing.assert_array_equal(logical["t"], [1, 2, 3, 4, 5])  # oldest first


def test_insert_larger_than_buffer_is_refused():
    buf = rb.init({"t": jnp.zeros(N_ENVS)}, 3)
    with pytest.raises(ValueError, match="does not fit"):
        rb.insert(buf, {"t": jnp.zeros((4, N_ENVS))})


@pytest.mark.parametrize("inserts", [2, 3, 7])  # partly full, just wrapped, wrapped several times
def test_windows_are_consecutive_steps_of_one_env(inserts):
    buf = _filled(rows=5, inserts=inserts)
    w = jax.jit(rb.sample_windows, static_argnums=(2, 3))(buf, jax.random.PRNGKey(inserts), 512, 3)
    t, env = np.asarray(w["t"]), np.asarray(w["env"])
    assert t.shape == (512, 3)
    np.testing.assert_array_equal(np.diff(t, axis=1), 1)  # crossing the head would jump from newest to oldest
    assert (env == env[:, :1]).all()  # never mixes envs
    newest = 2 * inserts - 1
    oldest = max(0, newest - int(buf.size) + 1)
    assert t.min() >= oldest and t.max() <= newest
    assert t[:, -1].min() == oldest + 2  # every valid end is reachable, and only those
    assert t[:, -1].max() == newest


def test_a_window_can_hold_some_entries_at_its_last_step_alone():
    buf = _filled(rows=5, inserts=7)
    part_buf = rb.init(jax.tree_util.tree_map(lambda x: x[0], _chunk(0, 1)), 5, end_only=("t",))
    for i in range(7):
        part_buf = rb.insert(part_buf, _chunk(i * 2, 2))
    key = jax.random.PRNGKey(3)
    full = rb.sample_windows(buf, key, 64, 3)
    # "t" changes along a window (an env's index does not), so only its last row passes
    part = jax.jit(rb.sample_windows, static_argnums=(2, 3))(part_buf, key, 64, 3)
    for name in ("env", "x"):  # the same draw
        np.testing.assert_array_equal(part[name], full[name])
    assert part["t"].shape == (64, 1)
    np.testing.assert_array_equal(part["t"], full["t"][:, -1:])
    with pytest.raises(ValueError, match=r"\['nope'\], not entries of the record; valid: \['env', 't', 'x'\]"):
        rb.init(jax.tree_util.tree_map(lambda x: x[0], _chunk(0, 1)), 5, end_only=("nope",))


def test_fields_are_packed_one_array_per_group_and_come_back_bit_for_bit():
    """Ints share the float32 array by bitcast (NaN bit patterns and extremes included), a 1-byte dtype has its
    own, the END entries theirs; a chunk written and read back is the chunk, in every field's shape."""
    rng = np.random.default_rng(1)
    r, n = 3, 2
    ints = rng.integers(-2**31, 2**31 - 1, (r, n, 2), dtype=np.int64).astype(np.int32)
    ints[0, 0] = [0x7FC00001, -1]  # a float32 NaN's bits, all bits set
    chunk = {"obs": rng.standard_normal((r, n, 2, 3)).astype(np.float32), "k": ints,
             "flag": rng.random((r, n)) < 0.5, "last": rng.standard_normal((r, n)).astype(np.float32)}
    buf = rb.init(jax.tree_util.tree_map(lambda x: x[0], chunk), rows=4, end_only=("last",))
    assert {k: (v.shape, v.dtype.name) for k, v in buf.data.items()} == {
        "full:float32": ((4, n, 8), "float32"), "full:bool": ((4, n, 1), "bool"), "end:float32": ((4, n, 1), "float32")}
    buf = jax.jit(rb.insert)(buf, jax.tree_util.tree_map(jnp.asarray, chunk))
    for k, v in chunk.items():
        got = np.asarray(buf.fields[k][:r])
        assert got.dtype == v.dtype and got.shape == v.shape
        np.testing.assert_array_equal(got.view(np.uint8), v.view(np.uint8))
    # Any leading axes: a group of runs' buffers [runs, rows, num_envs, ...] packs as each run's does.
    runs = jax.tree_util.tree_map(lambda x: jnp.stack([x, x[::-1]]), buf.fields)
    for name, x in buf.layout.pack(runs).items():
        np.testing.assert_array_equal(np.asarray(x[0]).view(np.uint8), np.asarray(buf.data[name]).view(np.uint8))
        np.testing.assert_array_equal(np.asarray(x[1]).view(np.uint8), np.asarray(buf.data[name][::-1]).view(np.uint8))


def test_sampling_is_uniform_over_valid_steps_and_envs():
    buf = _filled(rows=5, inserts=4)  # valid times 3..7 (5 rows) x 2 envs = 10 cells
    s = jax.jit(rb.sample, static_argnums=2)(buf, jax.random.PRNGKey(0), 20000)
    counts = collections.Counter(zip(np.asarray(s["t"]).tolist(), np.asarray(s["env"]).tolist(), strict=True))
    assert set(counts) == {(t, e) for t in range(3, 8) for e in range(N_ENVS)}
    # Expected 2000 per cell, binomial std about 42: a 7-sigma band.
    assert all(1700 < c < 2300 for c in counts.values()), counts


def test_env_ring_keeps_each_envs_records_in_order_and_samples_them_uniformly():
    """Per-env rings of different fill (one empty, one wrapped round): every sample is a held record, each held
    record about equally often, whatever its env holds."""
    n, capacity = 4, 3
    ring = rb.init_env_ring({"t": jnp.zeros(n, jnp.int32), "env": jnp.zeros(n, jnp.int32)}, rows=5,
                            capacity=capacity)
    t = jnp.arange(6)[:, None] * jnp.ones((1, n), jnp.int32)
    valid = jnp.asarray([[1, 1, 0, 1], [0, 1, 0, 1], [0, 0, 0, 1], [0, 1, 0, 1], [0, 0, 0, 1], [0, 0, 0, 0]])
    ring = rb.insert_masked(ring, {"t": t, "env": jnp.ones((6, 1), jnp.int32) * jnp.arange(n)[None]}, valid)
    np.testing.assert_array_equal(ring.size, [1, 3, 0, 3])  # env 3 wrote 5 into a ring of 3: times 2, 3, 4 held
    held = {(0, 0), (1, 0), (1, 1), (1, 3), (3, 2), (3, 3), (3, 4)}  # (env, time)
    s = jax.jit(rb.sample_env_ring, static_argnums=2)(ring, jax.random.PRNGKey(0), 14000)
    counts = collections.Counter(zip(np.asarray(s["env"]).tolist(), np.asarray(s["t"]).tolist(), strict=True))
    assert set(counts) == held
    # Expected 2000 per record, binomial std about 40: a 7-sigma band.
    assert all(1720 < c < 2280 for c in counts.values()), counts


def test_env_ring_insert_matches_appending_each_record_in_turn():
    """Chunks with random masks, some holding more records of an env than the ring's capacity, against a plain
    per-env ring written one record at a time."""
    n, rows, capacity, r = 3, 6, 4, 7
    rng = np.random.default_rng(0)
    ring = rb.init_env_ring({"v": jnp.zeros((n, 2), jnp.float32)}, rows=rows, capacity=capacity)
    insert = jax.jit(rb.insert_masked)
    ref, pos, size = np.zeros((rows, n, 2), np.float32), np.zeros(n, int), np.zeros(n, int)
    for _ in range(5):
        valid = (rng.random((r, n)) < [0.2, 0.6, 1.0]).astype(np.float32)
        v = rng.standard_normal((r, n, 2)).astype(np.float32)
        ring = insert(ring, {"v": jnp.asarray(v)}, jnp.asarray(valid))
        for t in range(r):
            for e in range(n):
                if valid[t, e]:
                    ref[pos[e], e] = v[t, e]
                    pos[e], size[e] = (pos[e] + 1) % capacity, min(size[e] + 1, capacity)
        np.testing.assert_array_equal(ring.pos, pos)
        np.testing.assert_array_equal(ring.size, size)
        np.testing.assert_array_equal(ring.fields["v"], ref)


def test_an_insert_is_one_write_and_a_sample_one_gather_per_group():
    """The point of packing: on a GPU each scatter and gather is a kernel, and SAC's record has five fields."""
    n = 4
    record = {"obs": jnp.zeros((n, 3)), "action": jnp.zeros((n, 2)), "reward": jnp.zeros(n),
              "next_obs": jnp.zeros((n, 3)), "k": jnp.zeros(n, jnp.int32)}
    buf = rb.init(record, rows=8)
    chunk = jax.tree_util.tree_map(lambda x: jnp.stack([x, x]), record)
    assert count_primitives(jax.make_jaxpr(rb.insert)(buf, chunk), "scatter") == 1
    assert count_primitives(jax.make_jaxpr(lambda b, k: rb.sample(b, k, 16))(buf, jax.random.PRNGKey(0)), "gather") == 1
    ring = rb.init_env_ring(record, rows=8)
    valid = jnp.ones((2, n))
    assert count_primitives(jax.make_jaxpr(rb.insert_masked)(ring, chunk, valid), "scatter") == 1
    windows = rb.init(record, rows=8, end_only=("next_obs", "k"))
    sampled = jax.make_jaxpr(lambda b, k: rb.sample_windows(b, k, 16, 3))(windows, jax.random.PRNGKey(0))
    assert count_primitives(sampled, "gather") == 2  # the window's rows, and its last row's END group
