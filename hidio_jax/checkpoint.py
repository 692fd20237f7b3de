"""Checkpoints of the whole training state with orbax: params, targets, optimiser states, alphas, rng keys,
counters, env state and (optionally) the replay, with the config, its hash and the library versions.

Layout: <run>/checkpoints/<env_steps>/{state, replay?, meta}. orbax writes a step into a temporary directory and
renames it when complete, so a kill during a save leaves the previous step as the latest usable one; the last
`keep` steps are kept. Every failure a user can cause raises `CheckpointError` with what was wrong and what
would be right.
"""

from __future__ import annotations

import dataclasses
import json
import os
from typing import Any

import jax

from hidio_jax import config as config_lib
from hidio_jax.run_log import versions


class CheckpointError(RuntimeError):
    pass


def _ocp():
    import orbax.checkpoint as ocp

    return ocp


def _flat(tree) -> dict:
    """{path: leaf} without zero-size leaves (mjx.Data has some; orbax cannot store them): trees of any structure
    (None members included) go through orbax as flat dicts, and come back into the structure of a template."""
    leaves = jax.tree_util.tree_flatten_with_path(tree)[0]
    return {jax.tree_util.keystr(p): x for p, x in leaves if x.size > 0}


def _unflat(template, flat: dict):
    paths, treedef = jax.tree_util.tree_flatten_with_path(template)
    out = [flat[jax.tree_util.keystr(p)] if x.size > 0 else x for p, x in paths]
    return jax.tree_util.tree_unflatten(treedef, out)


def _abstract(tree) -> dict:
    """What to restore into: the template's shapes, dtypes and placement (a sharded state comes back sharded). A
    leaf that has no placement (a shape alone) goes to this process's default device, not to the devices it was
    saved from, which may not be here (a GPU's checkpoint evaluated on a CPU)."""
    here = jax.sharding.SingleDeviceSharding(jax.devices()[0])
    return {k: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=getattr(x, "sharding", None) or here)
            for k, x in _flat(tree).items()}


def checkpoint_dir(run_dir: str) -> str:
    return os.path.join(os.path.abspath(run_dir), "checkpoints")


def keeps_replay(loop: config_lib.LoopConfig, replay, stopping: bool = False) -> bool:
    """Whether a checkpoint holds the replay: when it is at most loop.checkpoint_replay_max_mb, and at a
    time-limit stop whatever its size (loop.checkpoint_replay_on_stop: a stop is a planned resume)."""
    from hidio_jax.replay import nbytes

    small = nbytes(replay) / 2**20 <= loop.checkpoint_replay_max_mb
    return small or (stopping and loop.checkpoint_replay_on_stop)


class Checkpointer:
    def __init__(self, run_dir: str, keep: int = 3):
        ocp = _ocp()
        if keep < 1:
            raise ValueError(f"checkpoints to keep must be >= 1, got {keep}")
        self.dir = checkpoint_dir(run_dir)
        self.manager = ocp.CheckpointManager(
            self.dir, options=ocp.CheckpointManagerOptions(max_to_keep=keep, create=True))

    def save(self, step: int, state, cfg: config_lib.ExperimentConfig, policy, with_replay: bool,
             extra_meta: dict | None = None) -> None:
        """Blocks until written: the next chunk donates (overwrites) the arrays being saved. extra_meta: e.g. the
        configs of runs batched into one state ("runs")."""
        ocp = _ocp()
        body = _flat(state.replace(replay=None))
        items = {"state": ocp.args.StandardSave(body),
                 "policy": ocp.args.StandardSave(_flat(policy)),
                 "meta": ocp.args.JsonSave({"config": cfg.to_dict(), "config_hash": cfg.hash(), "versions": versions(),
                                            "env_steps": int(step), "with_replay": bool(with_replay),
                                            "state_leaves": sorted(body), **(extra_meta or {}),
                                            **({"replay_leaves": sorted(_flat(state.replay))} if with_replay else {})})}
        if with_replay:
            items["replay"] = ocp.args.StandardSave(_flat(state.replay))
        self.manager.save(int(step), args=ocp.args.Composite(**items))
        self.manager.wait_until_finished()

    def close(self) -> None:
        self.manager.close()


def _resolve(path: str) -> tuple[str, int | None]:
    """A run dir, its checkpoints/ dir or one step dir -> (checkpoints dir, step or None for the latest)."""
    path = os.path.abspath(path)
    if not os.path.exists(path):
        raise CheckpointError(f"no checkpoint at {path!r}: the path does not exist")
    if os.path.isdir(os.path.join(path, "checkpoints")):
        return os.path.join(path, "checkpoints"), None
    if os.path.basename(path) == "checkpoints":
        return path, None
    parent, name = os.path.split(path)
    if name.isdigit():
        return parent, int(name)
    raise CheckpointError(f"{path!r} is neither a run directory, its checkpoints/ directory, nor a step directory")


def latest_step(path: str) -> int | None:
    ckpt_dir, step = _resolve(path)
    if step is not None:
        return step
    steps = [int(d) for d in os.listdir(ckpt_dir) if d.isdigit() and os.path.isdir(os.path.join(ckpt_dir, d))]
    return max(steps) if steps else None


def saved_step(run_dir: str) -> int | None:
    """The latest checkpoint's step of a run (or group) directory; None where it has none yet."""
    return latest_step(run_dir) if os.path.isdir(checkpoint_dir(run_dir)) else None


def read_meta(path: str) -> dict:
    ckpt_dir, step = _resolve(path)
    step = step if step is not None else latest_step(path)
    if step is None:
        raise CheckpointError(f"no complete checkpoint under {ckpt_dir!r}")
    ocp = _ocp()
    try:
        with ocp.CheckpointManager(ckpt_dir) as mngr:
            out = mngr.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))
    except Exception as e:  # orbax raises many types for a damaged directory
        raise CheckpointError(f"checkpoint {ckpt_dir}/{step} is unreadable or incomplete ({type(e).__name__}: "
                              f"{e}); use an earlier step or start again") from None
    meta = {**out["meta"], "step": step, "dir": ckpt_dir}
    check_versions(meta)
    return meta


# Fields that do not change what a run computes (how far it goes, how often Python logs, evaluates or saves):
# a run resumed with other values of these is the same run.
RUN_LENGTH_FIELDS = {"total_steps", "log_every", "iterations_per_call", "eval_every", "eval_episodes",
                     "checkpoint_every", "checkpoint_keep", "checkpoint_replay_max_mb", "checkpoint_replay_on_stop"}


# Task fields that change how a step is computed, not what: the solver loop as a scan gives MJX's own loop's
# physics (tests/test_envs.py), so a run saved under one resumes under the other (the arms' default changed).
HOW_NOT_WHAT_ENV_FIELDS = {"fixed_solver_loop"}
# Loop fields of the same kind: resets drawn on every step and selected draw the episodes the conditional does
# (tests/test_envs.py), so that a run saved under one resumes under the other.
HOW_NOT_WHAT_LOOP_FIELDS = {"reset_every_step"}


def identity(cfg_dict: dict) -> dict:
    """What a run computes: env_config stands for env_overrides (the same physics whichever defaults it came from)."""
    out = {k: v for k, v in cfg_dict.items() if k != "env_overrides"}
    if isinstance(out.get("env_config"), dict):
        out["env_config"] = {k: v for k, v in out["env_config"].items() if k not in HOW_NOT_WHAT_ENV_FIELDS}
    ignored = RUN_LENGTH_FIELDS | HOW_NOT_WHAT_LOOP_FIELDS
    return {**out, "loop": {k: v for k, v in cfg_dict["loop"].items() if k not in ignored}}


def with_defaults(cfg_dict: dict) -> dict:
    """A saved config with the fields it lacks at their defaults: a run made before a field existed computed what
    its default computes (a new field's default is the old behaviour), so it resumes under this code. The task
    config is the exception, whose defaults did change: a save's own, or its day's (config.saved_env_config)."""
    out = dict(cfg_dict)
    sections = [(f.name, type(f.default)) for f in dataclasses.fields(config_lib.ExperimentConfig)
                if dataclasses.is_dataclass(f.default)]
    for name, cls in sections:  # sac, loop, hidio and each baseline's own section where its algo saved one
        if isinstance(out.get(name), dict):
            out[name] = {**dataclasses.asdict(cls()), **config_lib.without_removed_options(name, out[name])}
    if "env" in out:  # the task config: recorded by later saves; for earlier ones the defaults of their day
        out["env_config"] = config_lib.saved_env_config(out)
    return out


def config_differences(saved: dict, requested: dict) -> list[tuple[str, Any, Any]]:
    norm = lambda d: json.loads(json.dumps(identity(with_defaults(d))))  # noqa: E731  (tuples, lists alike)
    return _diff(norm(saved), norm(requested))


def check_versions(meta: dict) -> None:
    """Refuse a checkpoint written by a newer orbax-checkpoint than this one (its format may be unreadable here),
    or by another major version of jax or flax (their pytree layouts may differ)."""
    saved, here = meta.get("versions") or {}, versions()

    def mm(v):
        return tuple(int(x) for x in str(v).split(".")[:2]) if v else None

    problems = []
    if mm(saved.get("orbax-checkpoint")) and mm(saved["orbax-checkpoint"]) > mm(here["orbax-checkpoint"]):
        problems.append(f"orbax-checkpoint {saved['orbax-checkpoint']} (here {here['orbax-checkpoint']})")
    for name in ("jax", "flax"):
        if mm(saved.get(name)) and mm(here.get(name)) and mm(saved[name])[0] != mm(here[name])[0]:
            problems.append(f"{name} {saved[name]} (here {here[name]})")
    if problems:
        raise CheckpointError(f"checkpoint {meta['dir']}/{meta['step']} was written with incompatible libraries: "
                              + ", ".join(problems) + "; restore it with those versions")


def check_compatible(meta: dict, cfg: config_lib.ExperimentConfig) -> None:
    """Refuse a checkpoint made by another env, algorithm, feature or network shape, naming the differences."""
    diffs = config_differences(meta["config"], cfg.to_dict())
    if diffs:
        raise CheckpointError(f"checkpoint {meta['dir']}/{meta['step']} was made with another config: "
                              + "; ".join(f"{k}: checkpoint {a!r}, requested {b!r}" for k, a, b in diffs[:12]))


def _diff(a: Any, b: Any, prefix: str = "") -> list:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _diff(a.get(k), b.get(k), f"{prefix}{k}.")
        return out
    return [] if a == b else [(prefix[:-1], a, b)]


def restore(path: str, template, cfg: config_lib.ExperimentConfig, runs: list[dict] | None = None):
    """The training state at `path` (latest step of a run dir, or one step dir), shaped like `template`.
    runs: the configs of runs batched into the state, which must be the saved ones, in order."""
    meta = read_meta(path)
    check_compatible(meta, cfg)
    if runs is not None or "runs" in meta:
        saved = meta.get("runs") or []
        if len(saved) != len(runs or []):
            raise CheckpointError(f"checkpoint {meta['dir']}/{meta['step']} holds {len(saved)} batched run(s), "
                                  f"not the {len(runs or [])} asked for")
        for i, (a, b) in enumerate(zip(saved, runs, strict=True)):
            diff = config_differences(a, b)
            if diff:
                key, was, now = diff[0]
                raise CheckpointError(f"checkpoint {meta['dir']}/{meta['step']}: batched run {i} differs in {key} "
                                      f"(saved {was!r}, asked {now!r})")
    ocp = _ocp()
    body = template.replace(replay=None)
    check_layout(meta, _flat(body))
    items = {"state": ocp.args.StandardRestore(_abstract(body))}
    # A checkpoint may travel without the replay it was saved with (a GPU group's resume pack leaves it behind:
    # scripts/gpu/README.md); it then resumes from an empty replay, as one saved without it does.
    meta = {**meta, "with_replay": meta["with_replay"] and os.path.isdir(os.path.join(meta["dir"], str(meta["step"]),
                                                                                       "replay"))}
    if meta["with_replay"]:
        check_layout(meta, _flat(template.replay), "replay_leaves", "replay")
        items["replay"] = ocp.args.StandardRestore(_abstract(template.replay))
    try:
        with ocp.CheckpointManager(meta["dir"]) as mngr:
            out = mngr.restore(meta["step"], args=ocp.args.Composite(**items))
    except Exception as e:
        raise CheckpointError(f"checkpoint {meta['dir']}/{meta['step']} could not be restored "
                              f"({type(e).__name__}: {_clip(str(e))})") from None
    replay = _unflat(template.replay, out["replay"]) if meta["with_replay"] else template.replay
    return _unflat(body, out["state"]).replace(replay=replay), meta


def _clip(text: str, limit: int = 600) -> str:
    """orbax's structure errors list every key of the tree (hundreds here): their first lines say what is wrong."""
    return text if len(text) <= limit else text[:limit] + f" ... ({len(text) - limit} more characters)"


_OTHER_CODE = "Resume it with the code that wrote it; its policy still evaluates (hidio_jax.eval_checkpoint)"


def check_layout(meta: dict, flat_template: dict, key: str = "state_leaves", what: str = "training state") -> None:
    """Refuse, before reading any array, a checkpoint whose training state (or replay) has other leaves than this
    code's (a save from before a field was added, e.g. a task metric), naming a few of them; or one that does not
    list them (written by older code)."""
    saved = meta.get(key)
    if saved is None:
        raise CheckpointError(f"checkpoint {meta['dir']}/{meta['step']} does not list its {what}'s leaves: it was "
                              f"written by older code. {_OTHER_CODE}")
    missing, extra = sorted(set(flat_template) - set(saved)), sorted(set(saved) - set(flat_template))
    if missing or extra:
        show = lambda keys: ", ".join(keys[:4]) + (f" and {len(keys) - 4} more" if len(keys) > 4 else "")  # noqa: E731
        raise CheckpointError(
            f"checkpoint {meta['dir']}/{meta['step']} holds a {what} laid out by other code: "
            + "; ".join(part for part in (missing and f"this code has {show(missing)}, which it lacks",
                                          extra and f"it has {show(extra)}, which this code lacks") if part)
            + f". {_OTHER_CODE}")


def restore_policy(path: str, template, run: int | None = None):
    """Only the policy (the actors' params) of a checkpoint, shaped like `template`; and its metadata.
    run: which of the runs batched into a group checkpoint (a sweep's, a reproduction's); its policy alone."""
    meta = read_meta(path)
    runs = len(meta.get("runs") or [])
    if runs or run is not None:
        if not runs:
            raise CheckpointError(f"checkpoint {meta['dir']}/{meta['step']} holds one run: no run index applies")
        if run is None or not 0 <= run < runs:
            bad = "" if run is None else f", not {run}"
            raise CheckpointError(f"checkpoint {meta['dir']}/{meta['step']} holds {runs} runs batched into one state; "
                                  f"name one with a run index in 0..{runs - 1}{bad}")
        stacked, _ = _restore_policy_as(meta, jax.tree_util.tree_map(
            lambda x: jax.ShapeDtypeStruct((runs, *x.shape), x.dtype), template))
        return jax.tree_util.tree_map(lambda x: x[run], stacked), meta
    return _restore_policy_as(meta, template)


def _restore_policy_as(meta: dict, template):
    ocp = _ocp()
    try:
        with ocp.CheckpointManager(meta["dir"]) as mngr:
            out = mngr.restore(meta["step"],
                               args=ocp.args.Composite(policy=ocp.args.StandardRestore(_abstract(template))))
    except Exception as e:
        raise CheckpointError(f"the policy of checkpoint {meta['dir']}/{meta['step']} could not be restored "
                              f"({type(e).__name__}: {e})") from None
    return _unflat(template, out["policy"]), meta


def checkpoint_cli(prog: str, doc: str, count: str, default: int, out_help: str, argv=None):
    """The argument parser that every checkpoint-reading command shares: --ckpt, a count (--episodes, --options),
    --seed, --out. Exits with status 2, naming the value, when the count is below 1."""
    import argparse
    import sys

    p = argparse.ArgumentParser(prog=prog, description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ckpt", required=True, help="a run directory (its latest checkpoint) or one step directory")
    p.add_argument(f"--{count}", type=int, default=default)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help=out_help)
    p.add_argument("--run-index", type=int, default=None, metavar="I",
                   help="for a group checkpoint (a sweep's or a reproduction's runs batched into one state): which run")
    args = p.parse_args(argv)
    if getattr(args, count) < 1:
        print(f"error: --{count} must be >= 1, got {getattr(args, count)}", file=sys.stderr)
        raise SystemExit(2)
    return args


def run_dir_of(checkpoint: str) -> str:
    """<run>/checkpoints/<step> -> <run>."""
    return os.path.dirname(os.path.dirname(checkpoint.rstrip("/")))


def or_exit(fn, *args):
    """fn(*args), or a one-line error and SystemExit(2) on a CheckpointError (never a crash trace)."""
    import sys

    try:
        return fn(*args)
    except CheckpointError as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
