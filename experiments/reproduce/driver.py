"""The paper's Section 4 on one task: HIDIO (three features), SAC and SAC+ActRepeat, several seeds, at the paper's
env-step budget, resumable across commands; then the curves and the reproduction table. Every run takes the
paper's settings at one GPU's scale (hidio_jax/config.py ONE_GPU: more envs, replay ratio 32), then --set.

The runs of one algorithm (HIDIO's three features x seeds; SAC's seeds; SAC+ActRepeat's seeds) train as one
program, vmapped (experiments/sweep.py `train_batched`), each logging to <out>/<algo>/runs/<method>_s<seed>,
their stacked state checkpointed under <out>/<algo>/checkpoints. A call trains the unfinished groups in order
until `time_limit_s` (a GPU command's wall-clock): the group it stops in is checkpointed and resumed by the next
call. Then it writes, from every run's metrics.jsonl:
  <out>/curves.png and curves.json: eval success and return per method, mean and std over the finished seeds;
  experiments/results/reproduction.json: {task: {method: {success_mean, success_std, seeds, env_steps,
      wall_clock_s, card}}}, the final deterministic evaluation of the runs that reached the budget;
  experiments/results/REPRODUCTION.md: that table beside the paper's figures, under a glance table (task x method),
      which also goes between the README's two markers (GLANCE_BEGIN, GLANCE_END).
The per-task scripts beside this file (pusher.py, reacher.py, goal_task.py, kick_ball.py) call `main`.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax

from experiments import curves
from experiments.bench.common import RESULTS
from hidio_jax import checkpoint as ckpt
from hidio_jax import config as config_lib
from hidio_jax.run_log import last_record, read_records, write_json_atomic, write_text_atomic

# method -> (algo, overrides)
METHODS = {
    "hidio_state_action": ("hidio", {"hidio.feature": "state_action"}),
    "hidio_action": ("hidio", {"hidio.feature": "action"}),
    "hidio_state_diff": ("hidio", {"hidio.feature": "state_diff"}),
    "sac": ("sac", {}),
    "sac_actrepeat": ("sac_actrepeat", {}),
    "hiro": ("hiro", {}),
    "hippo": ("hippo", {}),
}
# The paper's env-step budgets (Section 4) and what it reports (Figure 4, read off the curves).
BUDGET = {"reacher": 3_000_000, "pusher": 3_000_000, "goal_task": 5_000_000, "kick_ball": 5_000_000}
# The success rates the project sets out to reach (issue #8: at or above the paper's figures, mean over seeds).
TARGET = {"reacher": 0.95, "pusher": 0.95, "goal_task": 0.70, "kick_ball": 0.35}
PAPER = {"reacher": "HIDIO solves it; SAC, SAC+ActRepeat fail",
         "pusher": "HIDIO (StateAction, Action, StateDiff) nearly 100%; SAC, SAC+ActRepeat fail",
         "goal_task": "HIDIO 60-80%; SAC, SAC+ActRepeat fail",
         "kick_ball": "HIDIO 30-40%; SAC, SAC+ActRepeat fail"}
# The README's copy of the glance table sits between these two lines; summarize() rewrites it with the paper's table,
# the one written to this repository's own results folder (PAPER_RESULTS: fixed here, so that neither a test that
# points RESULTS elsewhere nor a variant's --out reaches the README).
PAPER_RESULTS = os.path.abspath(RESULTS)
README = os.path.join(os.path.dirname(os.path.dirname(PAPER_RESULTS)), "README.md")
GLANCE_BEGIN, GLANCE_END = "<!-- reproduction table: begin -->", "<!-- reproduction table: end -->"


def method_config(task: str, method: str, seed: int, steps: int, overrides: dict,
                  env_overrides: dict | None = None) -> config_lib.ExperimentConfig:
    """The paper's config of `task` at one GPU's scale (config.ONE_GPU), the method's own settings, then `overrides`
    (and `env_overrides`, typed fields of the task's config: a variant of the task, not the paper's)."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; valid: {list(METHODS)}")
    algo, own = METHODS[method]
    # One --set serves every method of a call: a baseline's own section (hiro.*, hippo.*) reaches its method alone.
    overrides = own_overrides(overrides, method)
    # point_mass (envs_mjx.DEV_NAMES), the tests' cheap task, has no one-GPU scale, budget or target of the paper's
    return config_lib.experiment_config(task, algo, {**config_lib.ONE_GPU.get(task, {}), **own, "loop.seed": seed,
                                                     "loop.total_steps": steps, **overrides}, env_overrides)


def run_name(method: str, seed: int) -> str:
    return f"{method}_s{seed}"


def read_metrics(run_dir: str) -> list[dict]:
    return read_records(os.path.join(run_dir, "metrics.jsonl"))


def progress(run_dir: str) -> tuple[int, float]:
    """(env steps reached, training wall-clock over all the run's commands)."""
    last = last_record(run_dir)
    return int(last.get("env_steps", 0)), float(last.get("total_wall_s", last.get("wall_s", 0.0)))


def group_finished(group_dir: str, run_dirs: list[str], steps: int) -> bool:
    """Whether a group has nothing left to train: every run logged `steps` and, where the group has checkpoints,
    the latest is there too. A run logs a chunk before it checkpoints it, so a command killed between the two
    leaves the last record ahead of the checkpoint; the group then resumes from the checkpoint (rewinding that
    record), so that its final state is saved. Without checkpoints (a results folder copied off a machine) the
    records decide."""
    if not all(progress(d)[0] >= steps for d in run_dirs):
        return False
    saved = ckpt.saved_step(group_dir)
    return saved is None or saved >= steps


def run_dir(out: str, method: str, seed: int) -> str:
    """Runs of one algorithm train batched in one program, under out/<algo>/ (its checkpoints there too)."""
    return os.path.join(out, METHODS[method][0], "runs", run_name(method, seed))


def train_all(task: str, methods: list[str], seeds: list[int], out: str, steps: int, overrides: dict,
              time_limit_s: float | None, devices: int = 1, env_overrides: dict | None = None,
              started: float | None = None, finish_grace_s: float = 0.0) -> list[str]:
    """Trains the unfinished groups (one program per algorithm: its methods x seeds vmapped, experiments/sweep.py's
    train_batched; spread over `devices` where their number divides the group) until the time limit; returns the
    names of the runs still unfinished. The limit counts from `started` (a time.perf_counter() value), by default
    from this call; a group at it that can end within `finish_grace_s` more goes on to its end."""
    from experiments.sweep import train_batched

    t0 = time.perf_counter() if started is None else started
    unfinished = []
    for algo in dict.fromkeys(METHODS[m][0] for m in methods):
        members = [(m, s) for m in methods if METHODS[m][0] == algo for s in seeds]
        names = [run_name(m, s) for m, s in members]
        if group_finished(os.path.join(out, algo), [run_dir(out, m, s) for m, s in members], steps):
            continue
        left = None if time_limit_s is None else time_limit_s - (time.perf_counter() - t0)
        if left is not None and left <= 0:
            unfinished += names
            continue
        cfgs = [method_config(task, m, s, steps, overrides, env_overrides) for m, s in members]
        print(f"== {task} {algo}: {len(cfgs)} runs in one program ({', '.join(names)}), {steps} env steps each",
              flush=True)
        spread = devices if len(cfgs) % devices == 0 else 1
        if spread != devices:
            print(f"   {len(cfgs)} runs do not spread over {devices} devices: on one", flush=True)
        if not train_batched(cfgs, names, os.path.join(out, algo), progress=False, time_limit_s=left,
                             devices=spread, finish_grace_s=finish_grace_s)["finished"]:
            unfinished += names
    return unfinished


def normalized(run_dirs: list[str]) -> bool:
    """Whether the runs read normalised observations (sac.normalize_observations; a config from before the field
    existed: raw)."""
    flags = {bool(json.load(open(os.path.join(d, "config.json")))["sac"].get("normalize_observations", False))
             for d in run_dirs}
    if len(flags) > 1:
        raise ValueError(f"runs {run_dirs} mix raw and normalised observations; summarise them apart")
    return flags.pop()


def physics(run_dirs: list[str]) -> str:
    """The runs' physics step, "<timestep> ms x <substeps>", from the task config their config.json recorded (or,
    saved before it was recorded, the defaults of its day: hidio_jax.config.saved_env_config)."""
    steps = set()
    for d in run_dirs:
        e = config_lib.saved_env_config(json.load(open(os.path.join(d, "config.json"))))
        steps.add(f"{e['timestep'] * 1000:.3g} ms x {e['n_substeps']}")
    if len(steps) > 1:
        raise ValueError(f"runs {run_dirs} mix physics steps {sorted(steps)}; summarise them apart")
    return steps.pop()


def task_variant(run_dirs: list[str]) -> dict:
    """The task changes (--env-set) the runs trained with, from their config.json; {} for the paper's task."""
    # config.json holds them as sorted [name, value] pairs (ExperimentConfig.env_overrides): as JSON, comparable
    variants = {json.dumps(json.load(open(os.path.join(d, "config.json"))).get("env_overrides") or [])
                for d in run_dirs}
    if len(variants) > 1:
        raise ValueError(f"runs {run_dirs} mix task variants {sorted(variants)}; summarise them apart")
    return dict(json.loads(variants.pop()))


def task_label(task: str, env_overrides: dict) -> str:
    """The task's name as tables and plots show it: a variant names its changes, so it never reads as the paper's."""
    variant = ", ".join(f"{k}={v}" for k, v in env_overrides.items())
    return f"{task} ({variant})" if variant else task


def trained_on(run_dirs: list[str]) -> str | None:
    """The device the runs' group trained on, from their config.json (experiments/sweep.py writes it)."""
    for d in run_dirs:
        path = os.path.join(d, "config.json")
        device = json.load(open(path)).get("device") if os.path.isfile(path) else None
        if device:
            return device
    return None


def summarize(task: str, methods: list[str], seeds: list[int], out: str, steps: int,
              results_dir: str = RESULTS, card: str | None = None, overrides: dict | None = None) -> dict:
    """Curves of every method's seeds and this task's row of reproduction.json / REPRODUCTION.md. The card is
    `card`, else the one the runs recorded, else this process's device. `overrides` (the call's --set) are
    recorded with each method's row, those of its own algorithm, so that an ablation's table names its change."""
    row, per_method = {}, {}
    for method in methods:
        dirs = [run_dir(out, method, s) for s in seeds]
        done = [d for d in dirs if progress(d)[0] >= steps]
        started = [d for d in dirs if read_metrics(d)]
        if started:
            per_method[method] = [os.path.join(d, "metrics.jsonl") for d in (done or started)]
        if not done:
            continue
        on = card or trained_on(done) or jax.devices()[0].device_kind
        finals = [curves.load_evals(os.path.join(d, "metrics.jsonl"))[-1] for d in done]
        success = [f["eval_success_rate"] for f in finals]
        mean = sum(success) / len(success)
        row[method] = {"success_mean": mean,
                       "success_std": (sum((x - mean) ** 2 for x in success) / len(success)) ** 0.5,
                       "seeds": len(done), "env_steps": int(min(f["env_steps"] for f in finals)),
                       "wall_clock_s": sum(progress(d)[1] for d in done) / len(done),
                       "eval_episodes": int(finals[0].get("eval_episodes", 0)), "card": on,
                       "normalize_observations": normalized(done), "physics": physics(done),
                       **({"overrides": own} if (own := own_overrides(overrides or {}, method)) else {}),
                       **({"env_overrides": v} if (v := task_variant(done)) else {}),
                       "target": TARGET.get(task),
                       **(time_to_target(done, TARGET[task]) if task in TARGET else {})}
    if per_method:
        c = {m: curves.method_curve(p) for m, p in per_method.items()}
        label = task_label(task, task_variant([os.path.dirname(p) for ps in per_method.values() for p in ps]))
        curves.plot(c, os.path.join(out, "curves.png"), f"{label}: mean and std over seeds")
        write_json_atomic(os.path.join(out, "curves.json"), c)
    path = os.path.join(results_dir, "reproduction.json")
    table = json.load(open(path)) if os.path.isfile(path) else {}
    if row:
        table[task] = {**table.get(task, {}), **row}
        os.makedirs(results_dir, exist_ok=True)
        write_json_atomic(path, table)
        write_text_atomic(os.path.join(results_dir, "REPRODUCTION.md"), markdown(table))
        if os.path.abspath(results_dir) == PAPER_RESULTS:
            update_readme(table)
    return row


def own_overrides(overrides: dict, method: str) -> dict:
    """The --set overrides that reach `method`: another algorithm's own section (hiro.*, hippo.*) does not."""
    foreign = config_lib.foreign_keys(overrides, METHODS[method][0])
    return {k: v for k, v in overrides.items() if k not in foreign}


def glance(table: dict) -> str:
    """One row per paper task (and per other task in `table`), one column per method and paper baseline: the final
    success (mean +- std over seeds), bold where HIDIO reaches the target, 'not run' where no run of it reached the
    budget; then the settings (physics step, observation; each with its methods where they differ) and the HIDIO
    group's wall-clock (its 3 features x seeds in one program) and card."""
    columns = tuple(METHODS)
    lines = ["| task | budget | the paper | " + " | ".join(columns) + " | setting | HIDIO group: wall-clock, card |",
             "|---|---|---|" + "---|" * len(columns) + "---|---|"]
    tasks = list(BUDGET) + [t for t in table if t not in BUDGET]
    for task in tasks:
        rows = table.get(task, {})
        cells = []
        for method in columns:
            r = rows.get(method)
            if r is None:
                cells.append("not run")
                continue
            cell = f"{r['success_mean']:.2f} +- {r['success_std']:.2f}"
            hidio = METHODS.get(method, ("",))[0] == "hidio"
            target = r.get("target", TARGET.get(task))
            met = hidio and target is not None and r["success_mean"] >= target
            cells.append(f"**{cell}**" if met else cell)
        settings: dict[str, list[str]] = {}
        for method, r in rows.items():
            key = f"{r.get('physics', '?')}, {'normalised' if r.get('normalize_observations') else 'raw'}"
            settings.setdefault(key, []).append(method)
        # Methods run under different settings are named with theirs, so that a row never reads as like for like.
        setting = "-" if not settings else next(iter(settings)) if len(settings) == 1 else "; ".join(
            f"{s} ({', '.join(ms)})" for s, ms in settings.items())
        hidio = [r for m, r in rows.items() if METHODS.get(m, ("",))[0] == "hidio"]
        group = (f"{max(r['wall_clock_s'] for r in hidio) / 60:.1f} min, "
                 f"{', '.join(dict.fromkeys(r['card'] for r in hidio))}") if hidio else "-"
        budget = f"{BUDGET[task] / 1e6:.0f}M" if task in BUDGET else "?"
        labels = dict.fromkeys(task_label(task, r.get("env_overrides", {})) for r in rows.values()) or [task]
        lines.append(f"| {', '.join(labels)} | {budget} | {PAPER.get(task, '')} | " + " | ".join(cells) +
                     f" | {setting} | {group} |")
    return "\n".join(lines) + "\n"


def update_readme(table: dict, path: str = README) -> bool:
    """Put the glance table of `table` between the README's markers; False (nothing written) where it has none."""
    if not os.path.isfile(path):
        return False
    text = open(path).read()
    start, end = text.find(GLANCE_BEGIN), text.find(GLANCE_END)
    if start < 0 or end < start:
        return False
    write_text_atomic(path, text[:start + len(GLANCE_BEGIN)] + "\n" + glance(table) + text[end:])
    return True


def time_to_target(run_dirs: list[str], target: float) -> dict:
    """The first evaluation at which the mean success over these runs reached `target`: its env steps and the
    runs' mean training wall-clock then (None, None: never)."""
    c = curves.method_curve([os.path.join(d, "metrics.jsonl") for d in run_dirs])
    hit = next((s for s, m in zip(c["env_steps"], c["eval_success_rate"]["mean"], strict=True) if m >= target), None)
    if hit is None:
        return {"env_steps_to_target": None, "wall_clock_to_target_s": None}
    walls = [next(float(r.get("total_wall_s", r["wall_s"])) for r in reversed(read_metrics(d)) if r["env_steps"] == hit)
             for d in run_dirs]
    return {"env_steps_to_target": int(hit), "wall_clock_to_target_s": sum(walls) / len(walls)}


def markdown(table: dict) -> str:
    lines = ["# Reproduction of the paper's Section 4", "",
             "Final deterministic evaluation at the paper's budget, mean +- std over the seeds that reached it",
             "(written by `python -m experiments.reproduce.<task>`; runs and curves in its --out directory).", "",
             "Settings: the paper's (docs/algorithm.md) at one GPU's scale, `hidio_jax/config.py` ONE_GPU: 256 envs",
             "for Pusher and Reacher, 128 envs x 25 steps per iteration for GoalTask and KickBall, so a replay ratio",
             "of 32 (the reference's: 410 and 102). 'obs': whether the networks read the observation normalised by",
             "running statistics (sac.normalize_observations, `hidio_jax/config.py` TUNED) or raw, as the reference",
             "does. 'physics': the physics step the runs trained with (docs/tasks.md). A method's config changes",
             "(--set), where a row has them, follow its name.", "",
             "HIRO and HiPPO, the paper's hierarchical baselines (docs/baselines.md): 'not run' until their groups",
             "have run.", "",
             "A method's seeds train batched with the other methods of its algorithm, so its wall-clock is the",
             "group's: the time to the budget of all of them at once.", "",
             "Target: the mean success over seeds the project sets out to reach (the paper's figure); 'reached' is the",
             "first evaluation where it did, in env steps and the group's training wall-clock (compile included).", "",
             "A variant of a task (--env-set, e.g. GoalTask's failure_distance=goal) is never a row here: its table is",
             "written to its own --out directory, and its task column names the change (docs/reproduction.md).", "",
             "At a glance (bold: HIDIO at or above the target; the full rows below):", "", glance(table),
             "| task | method | obs | physics | success | seeds | env steps | wall-clock | target | reached | card | "
             "the paper |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for task, methods in table.items():
        for method, r in methods.items():
            hit = r.get("env_steps_to_target")
            reached = "no" if hit is None else f"{hit / 1e6:.2f}M, {r['wall_clock_to_target_s'] / 60:.1f} min"
            obs = "normalised" if r.get("normalize_observations") else "raw"
            label = task_label(task, r.get("env_overrides", {}))
            changed = ", ".join(f"{k}={v}" for k, v in r.get("overrides", {}).items())
            name = f"{method} ({changed})" if changed else method
            lines.append(f"| {label} | {name} | {obs} | {r.get('physics', '?')} | "
                         f"{r['success_mean']:.2f} +- {r['success_std']:.2f} | "
                         f"{r['seeds']} | "
                         f"{r['env_steps'] / 1e6:.2f}M | {r['wall_clock_s'] / 60:.1f} min | "
                         f"{target_cell(r.get('target', TARGET.get(task)))} | {reached} | {r['card']} | "
                         f"{PAPER.get(task, '')} |")
    return "\n".join(lines) + "\n"


def target_cell(target: float | None) -> str:
    return "-" if target is None else f"{target:.2f}"


DONE_LINE = "reproduce: all written"


def main(task: str, argv=None, started: float | None = None) -> int:
    p = argparse.ArgumentParser(prog=f"python -m experiments.reproduce.{task}", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--methods", default=",".join(METHODS), help=f"comma-separated, of {list(METHODS)}")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--steps", type=float, default=BUDGET.get(task),
                   help="env steps per run (default: the paper's; needed for a task it has no budget for)")
    p.add_argument("--out", default=os.path.join("runs", f"reproduce_{task}"))
    p.add_argument("--time-limit", type=float, default=None, metavar="SECONDS",
                   help="stop (checkpointed) once this wall-clock, counted from the command's start, is spent; "
                        "a later call resumes")
    p.add_argument("--finish-grace", type=float, default=0.0, metavar="SECONDS",
                   help="with --time-limit: a group that can end within this much past the limit goes on to its "
                        "end instead of stopping (scripts/gpu/gpu_session.sh gives it GRACE_S of its margin)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config overrides for all runs")
    p.add_argument("--env-set", action="append", default=[], metavar="KEY=VALUE",
                   help="a variant of the task for all runs (typed fields of its config, e.g. "
                        "failure_distance=goal on goal_task)")
    p.add_argument("--results", default=None,
                   help=f"where reproduction.json and REPRODUCTION.md go (default {RESULTS}; with --env-set, --out: "
                        "a variant's table never lands in the paper's)")
    p.add_argument("--devices", type=int, default=1, help="spread each group's runs over this many local devices")
    p.add_argument("--summarize-only", action="store_true")
    p.add_argument("--card", default=None, help="the card the runs trained on, for runs that did not record it")
    args = p.parse_args(argv)
    from hidio_jax import compile_cache
    from hidio_jax.train import check_finish_grace, parse_sets

    compile_cache.enable()  # the next command of a reproduction loads its groups' programs
    try:
        methods = [m for m in args.methods.split(",") if m]
        bad = [m for m in methods if m not in METHODS]
        if bad:
            raise ValueError(f"unknown method(s) {bad}; valid: {list(METHODS)}")
        if args.seeds < 1:
            raise ValueError(f"--seeds must be >= 1, got {args.seeds}")
        if args.devices < 1:
            raise ValueError(f"--devices must be >= 1, got {args.devices}")
        check_finish_grace(args.finish_grace, args.time_limit)
        if args.steps is None:
            raise ValueError(f"the paper has no budget for {task!r}: give --steps")
        steps, seeds = int(args.steps), list(range(args.seeds))
        overrides = parse_sets(args.set, "--set")
        env_overrides = config_lib.typed_env_overrides(task, parse_sets(args.env_set, "--env-set"))
        for m in methods:  # every config is checked before anything trains
            method_config(task, m, 0, steps, overrides, env_overrides).validate()
    except ValueError as e:
        p.error(str(e))
    from hidio_jax.checkpoint import CheckpointError

    try:
        unfinished = [] if args.summarize_only else train_all(task, methods, seeds, args.out, steps, overrides,
                                                              args.time_limit, args.devices, env_overrides,
                                                              started, args.finish_grace)
    except CheckpointError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    results = args.results or (args.out if env_overrides else RESULTS)
    row = summarize(task, methods, seeds, args.out, steps, results, args.card, overrides)
    for method, r in row.items():
        print(f"{task} {method:20s} success {r['success_mean']:.3f} +- {r['success_std']:.3f} over {r['seeds']} "
              f"seeds at {r['env_steps']} env steps, {r['wall_clock_s']:.0f}s per run")
    if unfinished:
        print(f"unfinished (run again to resume): {', '.join(unfinished)}")
    # scripts/gpu/gpu_session.sh reads this line: a watchdog abort after it came while jax tore down at exit, with
    # every checkpoint closed and the table written, not in a stalled chunk.
    print(DONE_LINE, flush=True)
    return 0
