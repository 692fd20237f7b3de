"""Data parallel training over the devices of a 1-D mesh (axis `AXIS`): one code path for 1..N devices.

Each device keeps its own envs, its own columns of the replay (the env axis is sharded, so a window of one env
never leaves its device) and samples its own part of the batch (batch_size / devices); parameters and optimiser
states are replicated and gradients are averaged across the axis (`pmean`), so every device takes the same step
and the update equals one on the global batch (its mean over equal parts). The loop body runs under `shard_map`;
on one device there is no mesh and the helpers below are the identity, so that path is the code as written.
Multi-host: call `jax.distributed.initialize()` before anything else; `jax.devices()` is then every host's, and
`meet_processes()` before the first collective.
"""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

AXIS = "dev"


def check_devices(devices: int) -> None:
    available = jax.devices()
    if jax.process_count() > 1 and devices != len(available):
        # the mesh is jax.devices()[:devices]: fewer would leave some processes without a device of their own
        raise ValueError(f"loop.devices={devices}: with {jax.process_count()} processes (jax.distributed) the run "
                         f"spans every device; valid: {len(available)}")
    if not 1 <= devices <= len(available):
        raise ValueError(f"loop.devices={devices}: this process sees {len(available)} device(s) "
                         f"({available[0].platform}); valid: 1..{len(available)}")


def make_mesh(devices: int) -> Mesh:
    check_devices(devices)
    return Mesh(np.asarray(jax.devices()[:devices]), (AXIS,))


def meet_processes(timeout_s: int = 1800) -> None:
    """With several processes (jax.distributed): wait until all of them get here, then run one collective over
    every device, so that XLA:CPU's Gloo sets up its communicator while the processes are in step. Gloo gives up
    on that set-up when the processes reach their first collective more than 30 s apart (a key-value deadline that
    --xla_cpu_collective_timeout_seconds does not move; jax 0.10.2), and processes that compile the training step,
    import TensorBoard or write the run's files each at their own pace can be that far apart on a busy host. Once it
    is set up, later collectives (orbax's barriers among them) wait as long as they must. One process: nothing."""
    global _met
    if jax.process_count() == 1 or _met:
        return
    from orbax.checkpoint import multihost as ocp_multihost

    mesh = Mesh(np.asarray(jax.devices()), (AXIS,))
    ones = jax.make_array_from_process_local_data(NamedSharding(mesh, PartitionSpec(AXIS)),
                                                  np.ones(jax.local_device_count(), np.int32))
    # compiled before the barrier: no process compiles between it and the collective
    count = jax.jit(shard_map(lambda x: jax.lax.psum(x, AXIS), mesh, PartitionSpec(AXIS), PartitionSpec(AXIS)))
    count = count.lower(ones).compile()
    ocp_multihost.get_barrier_sync_fn()(key="hidio_jax_meet_processes", timeout_ms=timeout_s * 1000)
    counted = int(np.asarray(count(ones).addressable_shards[0].data)[0])
    if counted != jax.device_count():
        raise RuntimeError(f"meet_processes: a psum over the {jax.device_count()} devices gave {counted}")
    _met = True


_met = False  # this process's processes have met (their communicator is set up)


def pmean(tree, axis: str | None):
    return tree if axis is None else jax.lax.pmean(tree, axis)


def psum(tree, axis: str | None):
    return tree if axis is None else jax.lax.psum(tree, axis)


def local_key(key: jax.Array, axis: str | None) -> jax.Array:
    """A key of this device's own (its envs and samples differ from the others'); the key itself on one device."""
    return key if axis is None else jax.random.fold_in(key, jax.lax.axis_index(axis))


def sharded_along(tree, axis_pos: int, size: int):
    """The spec of a tree whose leaves hold the env axis (of global length `size`) at `axis_pos`; other leaves
    (scalars, counters) are replicated."""

    def spec(x):
        if x.ndim > axis_pos and x.shape[axis_pos] == size:
            return PartitionSpec(*([None] * axis_pos), AXIS)
        return PartitionSpec()

    return jax.tree_util.tree_map(spec, tree)


def replicated(tree):
    return jax.tree_util.tree_map(lambda _: PartitionSpec(), tree)


def place(tree, mesh: Mesh, specs):
    """Put a tree on the mesh as its specs say (from one device or the host)."""
    return jax.tree_util.tree_map(lambda x, s: jax.device_put(x, NamedSharding(mesh, s)), tree, specs)


def shardings(mesh: Mesh, specs):
    """The NamedShardings of a tree of specs: a jit's out_shardings. Declared, because jit hands zero-size outputs
    back replicated whatever the shard_map's out_specs say (jax 0.10.2; MJX's state has dozens, [envs, 0, ...]):
    a state out of a sharded chunk would then lower to another program than the one that went in, and every run on
    a mesh compiled its chunk twice."""
    return jax.tree_util.tree_map(lambda s: NamedSharding(mesh, s), specs,
                                  is_leaf=lambda s: isinstance(s, PartitionSpec))


def shard_map(fn, mesh: Mesh, in_specs, out_specs):
    """jax.shard_map without its replication (vma) check: MJX's solver has lax.cond branches whose outputs differ
    in it, and the loop's replicated outputs come out of psum / pmean by construction (tests/test_multidevice.py
    checks that the devices agree). jax.experimental.shard_map where jax has no jax.shard_map."""
    if hasattr(jax, "shard_map"):
        return jax.shard_map(fn, mesh=mesh, in_specs=in_specs, out_specs=out_specs, check_vma=False)
    from jax.experimental.shard_map import shard_map as legacy

    return legacy(fn, mesh=mesh, in_specs=in_specs, out_specs=out_specs, check_rep=False)
