"""experiments/reproduce: a run cut by the time limit resumes in the next call; the table is written from the runs
that reached the budget; bad input is refused before anything trains."""

import json
import os
import time

import chex
import pytest

from experiments.reproduce import driver
from hidio_jax import config as config_lib
from hidio_jax.batched import BatchedRuns, run_slice
from hidio_jax.checkpoint import CheckpointError, read_meta, restore
from hidio_jax.eval_checkpoint import evaluate_checkpoint, load_policy

SMALL = ["--set", "loop.num_envs=4", "--set", "loop.rollout_length=10", "--set", "loop.updates_per_iteration=2",
         "--set", "sac.batch_size=32", "--set", "sac.hidden=32,32", "--set", "loop.warmup_steps=40",
         "--set", "loop.replay_size=2000", "--set", "loop.iterations_per_call=10", "--set", "loop.eval_every=800",
         "--set", "loop.eval_episodes=2", "--set", "loop.checkpoint_every=400",
         "--set", "loop.checkpoint_replay_max_mb=0"]


# The driver's machinery, not a paper task's physics: point_mass (envs_mjx.DEV_NAMES) compiles its programs in a
# fraction of Reacher's time; it has no paper budget (--steps is given) and no target.
TASK = "point_mass"


def test_cut_run_resumes_and_the_table_counts_finished_runs(tmp_path, capsys):
    out, res = str(tmp_path / "repro"), str(tmp_path / "results")
    args = ["--methods", "sac", "--seeds", "2", "--steps", "1200", "--out", out, "--results", res, *SMALL]
    runs = [driver.run_dir(out, "sac", s) for s in (0, 1)]
    # An attempt killed before its first checkpoint left a record: the fresh start sets it aside.
    stale = {"env_steps": 400, "wall_s": 5000.0, "total_wall_s": 5000.0, "eval_success_rate": 1.0}
    os.makedirs(runs[0])
    with open(os.path.join(runs[0], "metrics.jsonl"), "w") as f:
        f.write(json.dumps(stale) + "\n")
    # One chunk (400 steps), then it stops: 1 s is less than the first chunk's compile, and more than the driver
    # takes before it starts the group (1 ms could run out there on 2 busy cores, and nothing would train).
    assert driver.main(TASK, [*args, "--time-limit", "1"]) == 0
    printed = capsys.readouterr().out
    assert "unfinished (run again to resume): sac_s0, sac_s1" in printed
    # Its last line, after every checkpoint closed: what scripts/gpu/gpu_session.sh tells an exit-time abort by.
    assert printed.rstrip().splitlines()[-1] == driver.DONE_LINE
    assert [json.loads(line) for line in open(os.path.join(runs[0], "metrics_superseded.jsonl"))] == [stale]
    assert driver.read_metrics(runs[0])[0]["total_wall_s"] < 5000.0  # counted from 0, not from the stale record
    assert [driver.progress(r)[0] for r in runs] == [400, 400]
    assert not os.path.exists(os.path.join(res, "reproduction.json"))  # nothing finished, nothing claimed
    # Replays are kept out of checkpoints here (max 0 MiB), but for the time limit's stop: the resume goes on
    # from the replay it stopped with.
    assert read_meta(os.path.join(out, "sac"))["with_replay"]
    # What a command killed after logging a chunk past its last checkpoint leaves (a device's limit, a stall): the
    # resume trains that chunk again, so its record must neither stay in the curve nor add to the wall-clock.
    killed = {"env_steps": 800, "wall_s": 999.0, "total_wall_s": 999.0, "eval_success_rate": 1.0}
    for r in runs:
        with open(os.path.join(r, "metrics.jsonl"), "a") as f:
            f.write(json.dumps(killed) + "\n")

    assert driver.main(TASK, args) == 0
    printed = capsys.readouterr().out
    assert "resumed 2 runs from" in printed and "without their replay" not in printed
    assert not read_meta(os.path.join(out, "sac"))["with_replay"]  # the end's checkpoint: no stop, no replay
    rows = [driver.read_metrics(r) for r in runs]
    for r, metrics in zip(runs, rows, strict=True):
        steps, wall = driver.progress(r)
        assert steps == 1200 and [m["env_steps"] for m in metrics] == [400, 800, 1200]
        assert wall == pytest.approx(metrics[0]["wall_s"] + metrics[-1]["wall_s"], rel=1e-6)  # both commands
        aside = [json.loads(line) for line in open(os.path.join(r, "metrics_superseded.jsonl"))]
        assert aside == ([stale] if r == runs[0] else []) + [killed]
    assert rows[0][-1]["train_return"] != rows[1][-1]["train_return"]  # two seeds, not one run twice
    table = json.load(open(os.path.join(res, "reproduction.json")))
    r = table[TASK]["sac"]
    finals = [m[-1]["eval_success_rate"] for m in rows]
    assert r["seeds"] == 2 and r["env_steps"] == 1200 and r["success_mean"] == pytest.approx(sum(finals) / 2)
    assert r["target"] is None and r["card"] == "cpu"  # no paper target for it; the device config.json recorded
    assert json.load(open(os.path.join(runs[0], "config.json")))["device"] == "cpu"
    assert f"| {TASK} | sac (loop.num_envs=4, " in open(os.path.join(res, "REPRODUCTION.md")).read()  # its --set named
    assert os.path.isfile(os.path.join(out, "curves.png"))

    # Its checkpoint holds both runs: other runs are refused; one run's policy is taken out by its index and
    # evaluates as that run did at the end (the same eval key: the training's final evaluation).
    assert driver.main(TASK, [*args[:3], "1", "--steps", "1600", *args[6:]]) == 2
    refused = capsys.readouterr()
    assert "holds 2 batched run(s), not the 1 asked for" in refused.err and driver.DONE_LINE not in refused.out
    group = os.path.join(out, "sac")
    for bad in (None, 2):
        with pytest.raises(CheckpointError, match=r"holds 2 runs batched into one state; name one with a run index "
                                                  r"in 0..1" + ("" if bad is None else ", not 2")):
            evaluate_checkpoint(group, 2, run=bad)
    meta = read_meta(group)
    configs = [config_lib.from_dict(c) for c in meta["runs"]]
    family = BatchedRuns.build(configs)
    full, _ = restore(group, family.init(), configs[0], runs=meta["runs"])
    for r in (0, 1):
        ev = evaluate_checkpoint(group, 2, seed=0, run=r)
        assert ev["env_steps"] == 1200 and ev["seed_of_run"] == r and ev["run_index"] == r
        policy = load_policy(group, r)[4].actor_params
        chex.assert_trees_all_equal(policy, run_slice(full.agent, r).actor_params)


def test_a_group_logged_past_its_last_checkpoint_trains_again(tmp_path, monkeypatch):
    """A command killed after a run logged the budget's chunk but before the group saved it: the records alone say
    finished, the checkpoint does not, and the checkpoint wins, so that the group's final state gets saved."""
    import experiments.sweep

    trained = []
    monkeypatch.setattr(experiments.sweep, "train_batched",
                        lambda cfgs, names, out_dir, **kw: trained.append(names) or {"finished": True})
    out = str(tmp_path / "repro")
    for s in (0, 1):
        os.makedirs(driver.run_dir(out, "sac", s))
        with open(os.path.join(driver.run_dir(out, "sac", s), "metrics.jsonl"), "w") as f:
            f.write(json.dumps({"env_steps": 1200, "wall_s": 1.0}) + "\n")
    group = os.path.join(out, "sac", "checkpoints")

    def train(saved):
        trained.clear()
        for d in saved:
            os.makedirs(os.path.join(group, d))
        driver.train_all("reacher", ["sac"], [0, 1], out, 1200, {}, None)
        return trained

    assert train([]) == []  # no checkpoints (a results folder): the records decide
    assert train(["400", "800", "1200.orbax-checkpoint-tmp-7"]) == [["sac_s0", "sac_s1"]]  # a save cut short
    assert train(["1200"]) == []


def test_the_time_limit_counts_from_the_commands_start(tmp_path, monkeypatch):
    """`python -m experiments.reproduce` passes its process's start: what the imports and jax's start-up took is
    spent from the limit (on a GPU machine 12-17 s, which a command's margin for the stop's checkpoint lost)."""
    import experiments.sweep

    limits = []
    monkeypatch.setattr(experiments.sweep, "train_batched",
                        lambda cfgs, names, out_dir, **kw: limits.append(kw["time_limit_s"]) or {"finished": False})
    out = str(tmp_path / "repro")
    now = time.perf_counter()
    assert driver.train_all("reacher", ["sac"], [0], out, 1200, {}, 100.0, started=now - 30.0) == ["sac_s0"]
    assert len(limits) == 1 and 69.0 < limits[0] <= 70.0
    # Spent before the driver started: nothing trains, the runs are reported unfinished.
    assert driver.train_all("reacher", ["sac"], [0], out, 1200, {}, 100.0, started=now - 200.0) == ["sac_s0"]
    assert len(limits) == 1
    # The command line's grace reaches the group (scripts/gpu/gpu_session.sh passes GRACE_S).
    graces = []
    monkeypatch.setattr(experiments.sweep, "train_batched",
                        lambda cfgs, names, out_dir, **kw: graces.append(kw["finish_grace_s"]) or {"finished": False})
    assert driver.main("reacher", ["--methods", "sac", "--seeds", "1", "--out", out, "--results", out,
                                   "--time-limit", "100", "--finish-grace", "12"]) == 0
    assert graces == [12.0]


def test_bad_input_is_refused_before_training(tmp_path, capsys):
    for bad, msg in ((["--methods", "sac,ppo"], "unknown method(s) ['ppo']"), (["--seeds", "0"], "--seeds must be"),
                     (["--set", "sac.nope=1"], "unknown config key 'sac.nope'")):
        with pytest.raises(SystemExit):
            driver.main("pusher", [*bad, "--out", str(tmp_path)])
        assert msg in capsys.readouterr().err
    with pytest.raises(SystemExit):  # a task the paper has no budget for needs one
        driver.main("point_mass", ["--methods", "sac", "--out", str(tmp_path)])
    assert "the paper has no budget for 'point_mass': give --steps" in capsys.readouterr().err
    assert not os.listdir(tmp_path)


def test_runs_take_the_one_gpu_scale_and_set_wins():
    for task, envs, rollout in (("pusher", 256, 25), ("kick_ball", 128, 25)):
        cfg = driver.method_config(task, "hidio_action", 1, 1000, {})
        assert (cfg.loop.num_envs, cfg.loop.rollout_length) == (envs, rollout)
        assert cfg.replay_ratio == 32 and cfg.hidio.feature == "action"
        assert cfg.loop.replay_size == config_lib.PAPER[task]["loop.replay_size"] and cfg.loop.seed == 1
    assert driver.method_config("pusher", "sac", 0, 1000, {"loop.num_envs": 20}).loop.num_envs == 20


def test_time_to_target_is_the_first_eval_whose_seed_mean_reaches_it(tmp_path):
    runs = []
    for i, (rates, walls) in enumerate((([0.5, 1.0, 1.0], [10, 20, 30]), ([0.9, 0.9, 0.8], [12, 22, 32]))):
        d = tmp_path / f"r{i}"
        d.mkdir()
        with open(d / "metrics.jsonl", "w") as f:
            f.write(json.dumps({"env_steps": 50, "wall_s": 5.0, "total_wall_s": 5.0}) + "\n")  # no eval: skipped
            for k, (rate, wall) in enumerate(zip(rates, walls, strict=True)):
                f.write(json.dumps({"env_steps": 100 * (k + 1), "eval_success_rate": rate, "eval_return_mean": 0.0,
                                    "wall_s": wall, "total_wall_s": wall}) + "\n")
        runs.append(str(d))
    # seed means 0.7, 0.95, 0.9: reached at the second evaluation, not again counted at the third
    assert driver.time_to_target(runs, 0.95) == {"env_steps_to_target": 200, "wall_clock_to_target_s": 21.0}
    assert driver.time_to_target(runs, 0.7) == {"env_steps_to_target": 100, "wall_clock_to_target_s": 11.0}
    assert driver.time_to_target(runs, 0.96) == {"env_steps_to_target": None, "wall_clock_to_target_s": None}


def test_the_table_names_each_groups_physics_step_and_refuses_a_mix(tmp_path):
    """A run's config.json gives its physics step: its recorded task config, or for a save from before that was
    recorded the defaults of its day (GoalTask 25 ms x 4; now 12.5 ms x 8)."""
    now = config_lib.experiment_config("goal_task", "sac").to_dict()
    before = {k: v for k, v in now.items() if k != "env_config"}
    for name, cfg in (("now", now), ("before", before)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "config.json").write_text(json.dumps(cfg))
    assert driver.physics([str(tmp_path / "now")]) == "12.5 ms x 8"
    assert driver.physics([str(tmp_path / "before")]) == "25 ms x 4"
    with pytest.raises(ValueError, match=r"mix physics steps \['12.5 ms x 8', '25 ms x 4'\]"):
        driver.physics([str(tmp_path / "now"), str(tmp_path / "before")])


def test_a_task_variant_is_trained_as_asked_and_its_table_kept_out_of_the_papers(tmp_path, monkeypatch, capsys):
    """--env-set changes the task of every run; the summary names the change and, unless --results says otherwise,
    goes to --out, not to experiments/results' paper table."""
    paper = tmp_path / "paper_results"
    monkeypatch.setattr(driver, "RESULTS", str(paper))
    cfg = driver.method_config("goal_task", "sac", 0, 100, {}, {"failure_distance": "goal"})
    assert dict(cfg.env_overrides) == {"failure_distance": "goal"}
    out = tmp_path / "repro"
    run = driver.run_dir(str(out), "sac", 0)
    os.makedirs(run)
    with open(os.path.join(run, "config.json"), "w") as f:
        json.dump({**cfg.to_dict(), "device": "cpu"}, f)
    with open(os.path.join(run, "metrics.jsonl"), "w") as f:
        f.write(json.dumps({"env_steps": 100, "eval_success_rate": 0.25, "eval_return_mean": 0.0, "eval_episodes": 4,
                            "wall_s": 3.0, "total_wall_s": 3.0}) + "\n")
    args = ["--methods", "sac", "--seeds", "1", "--steps", "100", "--out", str(out), "--summarize-only"]
    titles = []
    monkeypatch.setattr(driver.curves, "plot", lambda c, path, title: titles.append(title))
    assert driver.main("goal_task", [*args, "--env-set", "failure_distance=goal"]) == 0
    assert titles == ["goal_task (failure_distance=goal): mean and std over seeds"]
    assert not paper.exists()
    row = json.load(open(out / "reproduction.json"))["goal_task"]["sac"]
    assert row["env_overrides"] == {"failure_distance": "goal"} and row["success_mean"] == 0.25
    assert "| goal_task (failure_distance=goal) | sac |" in (out / "REPRODUCTION.md").read_text()
    # An ablation's --set is named with its row; another algorithm's own section is not its change.
    sets = ["--set", "sac.batch_size=64", "--set", "hippo.minibatches=8"]
    assert driver.main("goal_task", [*args, "--env-set", "failure_distance=goal", *sets]) == 0
    assert json.load(open(out / "reproduction.json"))["goal_task"]["sac"]["overrides"] == {"sac.batch_size": "64"}
    assert "| goal_task (failure_distance=goal) | sac (sac.batch_size=64) |" in (out / "REPRODUCTION.md").read_text()
    with pytest.raises(SystemExit):
        driver.main("goal_task", [*args, "--env-set", "failure_distanc=goal"])
    assert "unknown env override 'failure_distanc' for GoalTaskConfig; valid: [" in capsys.readouterr().err


def test_the_readme_shows_the_glance_table_of_reproduction_json():
    """The README's table is the one experiments/results/reproduction.json gives (summarize rewrites both; a
    results change committed without its README fails here)."""
    text = open(driver.README).read()
    start, end = text.index(driver.GLANCE_BEGIN) + len(driver.GLANCE_BEGIN), text.index(driver.GLANCE_END)
    table = json.load(open(os.path.join(driver.RESULTS, "reproduction.json")))
    assert text[start:end] == "\n" + driver.glance(table)


def glance_cells(table: dict, task: str = "reacher") -> dict:
    """The glance table's row of `task`, as header -> cell."""
    header, _, *rows = [[c.strip() for c in row.strip("|").split("|")] for row in driver.glance(table).splitlines()]
    line = next(r for r in rows if r[0].split(" (")[0] == task)
    return dict(zip(header, line, strict=True))


def test_the_glance_table_bolds_hidio_at_its_target_and_says_what_was_not_run(tmp_path):
    row = {"success_std": 0.01, "wall_clock_s": 600.0, "card": "H100", "physics": "10 ms x 2",
           "normalize_observations": True, "target": 0.95}
    table = {"reacher": {"hidio_action": {**row, "success_mean": 0.96},
                         "hidio_state_diff": {**row, "success_mean": 0.94, "wall_clock_s": 660.0},
                         "sac": {**row, "success_mean": 0.97, "wall_clock_s": 60.0}}}
    cell = glance_cells(table)
    assert cell["hidio_action"] == "**0.96 +- 0.01**" and cell["hidio_state_diff"] == "0.94 +- 0.01"
    assert cell["sac"] == "0.97 +- 0.01"  # a baseline is never bolded: the target is HIDIO's
    assert cell["hidio_state_action"] == cell["sac_actrepeat"] == cell["hiro"] == cell["hippo"] == "not run"
    # every paper task has its row, a task no run reached the budget of all "not run"
    kick = glance_cells(table, "kick_ball")
    assert [kick[m] for m in driver.METHODS] == ["not run"] * 7 and kick["budget"] == "5M"
    assert cell["budget"] == "3M" and cell["setting"] == "10 ms x 2, normalised"
    assert cell["HIDIO group: wall-clock, card"] == "11.0 min, H100"  # the group's slowest member
    table["reacher"]["sac"] = {**table["reacher"]["sac"], "physics": "5 ms x 4", "normalize_observations": False}
    assert glance_cells(table)["setting"] == (
        "10 ms x 2, normalised (hidio_action, hidio_state_diff); 5 ms x 4, raw (sac)")
    # The README's block is rewritten between its markers, the rest kept; a file without them is left alone.
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{driver.GLANCE_BEGIN}\nold table\n{driver.GLANCE_END}\nrest\n")
    assert driver.update_readme(table, str(readme))
    assert readme.read_text() == f"intro\n{driver.GLANCE_BEGIN}\n{driver.glance(table)}{driver.GLANCE_END}\nrest\n"
    readme.write_text("no markers\n")
    assert not driver.update_readme(table, str(readme)) and readme.read_text() == "no markers\n"


def test_a_baselines_own_settings_reach_its_method_alone():
    # One --set serves every method of a call; hiro.* set for the SAC runs would be refused (never dropped unsaved).
    sets = {"hiro.batch_size": 32, "sac.batch_size": 16}
    assert driver.method_config(TASK, "sac", 0, 1000, sets).sac.batch_size == 16
    hiro = driver.method_config(TASK, "hiro", 0, 1000, sets)
    assert hiro.hiro.batch_size == 32 and hiro.sac.batch_size == 16
