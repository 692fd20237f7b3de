"""Config errors and defaults, SAC + ActRepeat semantics, and the CLI's refusal of bad values. (The CLI's end-to-end
run, with checkpoints and resume, is in test_checkpoint.py.)"""

import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_mjx
from hidio_jax import config as config_lib
from hidio_jax import train


def test_paper_defaults_and_replay_ratio():
    cfg = config_lib.experiment_config("kickball", "sac")
    assert cfg.env == "kick_ball" and cfg.sac.gamma == 0.995 and cfg.sac.batch_size == 1024
    assert cfg.loop.rollout_length == 100 and cfg.sac.target_update_period == 100
    assert cfg.replay_ratio == pytest.approx(100 * 1024 / (10 * 100))
    assert config_lib.experiment_config("pusher", "sac_actrepeat").loop.action_repeat == 3


@pytest.mark.parametrize("kwargs, match", [
    (dict(env="cartpole", algo="sac"), "unknown env"),
    (dict(env="pusher", algo="ppo"), "unknown algo"),
    (dict(env="pusher", algo="sac", overrides={"sac.batchsize": 3}), "unknown config key 'sac.batchsize'"),
    (dict(env="pusher", algo="sac", overrides={"sac.batch_size": "many"}), "cannot read 'many'"),
    (dict(env="pusher", algo="hidio", overrides={"hidio.option_length": 0}), "option_length"),
    (dict(env="pusher", algo="hidio", overrides={"hidio.option_dim": 0}), "option_dim"),
    (dict(env="pusher", algo="sac", overrides={"loop.replay_size": 10}), "replay_size"),
    (dict(env="pusher", algo="sac", env_overrides={"goal_radius": 1.0}), "unknown override"),
])
def test_bad_config_is_refused_with_the_valid_choices(kwargs, match):
    with pytest.raises(ValueError, match=match):
        config_lib.experiment_config(**kwargs)


def test_the_one_gpu_scale_sets_envs_and_rollout_and_flags_win(capsys):
    parse = train.build_parser().parse_args
    cfg = train.config_from_args(parse(["--env", "goaltask", "--scale", "one_gpu"]))
    assert (cfg.loop.num_envs, cfg.loop.rollout_length, cfg.replay_ratio) == (128, 25, 32)
    assert train.config_from_args(parse(["--env", "goaltask"])).loop.num_envs == 10  # the paper's, by default
    # GoalTask, whose paper rollout is 100: the scale's rollout stays while the flag's envs win
    cfg = train.config_from_args(parse(["--env", "goaltask", "--scale", "one_gpu", "--num-envs", "64"]))
    assert (cfg.loop.num_envs, cfg.loop.rollout_length) == (64, 25)
    with pytest.raises(SystemExit) as e:
        parse(["--scale", "huge"])
    assert e.value.code == 2 and "invalid choice: 'huge'" in capsys.readouterr().err


def test_config_round_trips_through_json():
    cfg = config_lib.experiment_config("reacher", "sac", {"sac.hidden": "64,64"}, {"episode_length": 20})
    back = config_lib.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert back == cfg and back.hash() == cfg.hash()


def test_action_repeat_holds_sums_and_stops_at_the_episode_end():
    # Episode of 10 env steps, repeat 3: agent steps make 3, 3, 3, then 1 env step, which ends the episode.
    env = envs_mjx.make("point_mass", episode_length=10)
    benv = envs_mjx.ActionRepeatBatchEnv(envs_mjx.AutoResetBatchEnv(env, 2), 3)
    step = jax.jit(benv.step)
    state = jax.jit(benv.reset)(jax.random.PRNGKey(0))
    action = jnp.full((2, 2), 0.5)
    rewards = []
    for _ in range(4):
        state = step(state, action)
        rewards.append(np.asarray(state.reward))
    steps = np.asarray(state.info["env_steps"])
    np.testing.assert_array_equal(steps, [1, 1])
    np.testing.assert_array_equal(np.asarray(state.done), [1, 1])
    np.testing.assert_array_equal(np.asarray(state.info["truncation"]), [1, 1])
    np.testing.assert_array_equal(np.asarray(state.info["final_length"]), [10, 10])
    np.testing.assert_allclose(np.sum(rewards, axis=0), np.asarray(state.info["final_return"]), rtol=1e-5)
    # The returned observation is the next episode's reset one (the mass starts at rest at the origin); the
    # true last observation is kept for bootstrapping.
    np.testing.assert_array_equal(np.asarray(state.obs)[:, :4], 0.0)
    assert np.all(np.abs(np.asarray(state.info["final_obs"])[:, :4]) > 0)


def test_train_cli_bad_value_exits_2_with_message(capsys):
    assert train.main(["--env", "pusher", "--algo", "sac", "--set", "loop.num_envs=0"]) == 2
    assert "num_envs must be > 0" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:  # cluster flags without --distributed: refused as bad input, before jax
        train.main(["--env", "pusher", "--process-id", "1"])
    assert e.value.code == 2 and "need --distributed" in capsys.readouterr().err


def test_run_log_writes_jsonl_tensorboard_and_the_curve(tmp_path):
    import os

    from hidio_jax.run_log import RunLog

    log = RunLog(str(tmp_path))
    for i in range(3):
        log.write({"env_steps": 100 * (i + 1), "critic_loss": 1.0 / (i + 1), "eval_success_rate": 0.1 * i,
                   "eval_return_mean": float(i)})
    assert log.plot("sac on reacher") == str(tmp_path / "curve.png")
    log.close()
    lines = (tmp_path / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(line)["env_steps"] for line in lines] == [100, 200, 300]
    assert os.path.getsize(tmp_path / "curve.png") > 1000 and os.listdir(tmp_path / "tb")


def test_a_resumed_run_log_keeps_the_earlier_evals_and_the_last_record_of_a_step(tmp_path):
    from hidio_jax.run_log import RunLog

    first = RunLog(str(tmp_path), tensorboard=False)
    for step, success in ((100, 0.1), (200, 0.2)):
        first.write({"env_steps": step, "eval_success_rate": success, "eval_return_mean": 1.0})
    first.close()
    # A resume from the checkpoint at 100 logs 200 again: its second record is the one that counts.
    again = RunLog(str(tmp_path), tensorboard=False)
    assert [e["env_steps"] for e in again.evals] == [100, 200]
    again.write({"env_steps": 200, "eval_success_rate": 0.5, "eval_return_mean": 2.0})
    assert again.plot("x") == str(tmp_path / "curve.png")
    again.close()
    assert [(e["env_steps"], e["eval_success_rate"]) for e in again.curve_points()] == [(100, 0.1), (200, 0.5)]


def test_a_resume_moves_the_records_after_its_checkpoint_aside_and_counts_the_wall_clock_to_it(tmp_path):
    from hidio_jax.run_log import SUPERSEDED, RunLog, rewind

    log = RunLog(str(tmp_path), tensorboard=False)
    for step, wall in ((100, 10.0), (200, 20.0), (300, 30.0), (400, 40.0)):
        log.write({"env_steps": step, "total_wall_s": wall, "eval_success_rate": step / 1000, "eval_return_mean": 0.0})
    log.close()
    with open(tmp_path / "metrics.jsonl", "a") as f:
        f.write('{"env_steps": 500, "total_wa')  # the kill cut the last write short
    # The command was killed after logging 300, 400 and half of 500; its last checkpoint is at 200.
    assert rewind(str(tmp_path), 200) == 20.0
    steps = [json.loads(line)["env_steps"] for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert steps == [100, 200]
    aside = (tmp_path / SUPERSEDED).read_text().splitlines()
    assert [json.loads(line)["env_steps"] for line in aside[:2]] == [300, 400]
    assert aside[2] == '{"env_steps": 500, "total_wa'
    again = RunLog(str(tmp_path), tensorboard=False)
    assert [e["env_steps"] for e in again.evals] == [100, 200]
    again.close()
    # Nothing after the checkpoint: nothing moves, and no file of superseded records appears where there was none.
    assert rewind(str(tmp_path), 200) == 20.0 and len((tmp_path / SUPERSEDED).read_text().splitlines()) == 3
    other = tmp_path / "other"
    other.mkdir()
    assert rewind(str(other), 100) == 0.0 and not (other / SUPERSEDED).exists()
    # A damaged record before the checkpoint is no kill's doing: refused, naming the file and the line.
    (other / "metrics.jsonl").write_text('{"env_steps": 100}\nnot json\n{"env_steps": 300}\n')
    with pytest.raises(ValueError, match=r"metrics.jsonl: line 2 is not a JSON record"):
        rewind(str(other), 300)


def tensorboard_events(tb_dir) -> list[tuple[str, int, str]]:
    """(event file, step, what) of every event under a TensorBoard dir, read from the TFRecord files as written
    (8-byte length, 4-byte crc, the Event proto, 4-byte crc); `what` is the tag of a scalar, or the event kind
    ("session_log START" for a purge)."""
    import glob
    import struct

    from tensorboardX.proto import event_pb2

    out = []
    for path in sorted(glob.glob(os.path.join(str(tb_dir), "events.*"))):
        data, i = open(path, "rb").read(), 0
        while i < len(data):
            (n,) = struct.unpack("<Q", data[i:i + 8])
            event = event_pb2.Event()
            event.ParseFromString(data[i + 12:i + 12 + n])
            i += 12 + n + 4
            kind = event.WhichOneof("what")
            if kind == "summary":
                out += [(path, event.step, v.tag) for v in event.summary.value]
            elif kind == "session_log":
                status = event_pb2.SessionLog.SessionStatus.Name(event.session_log.status)
                out.append((path, event.step, f"session_log {status}"))
    return out


def test_a_resumed_run_log_has_tensorboard_hide_what_a_killed_command_logged_after_the_checkpoint(tmp_path):
    import time

    from hidio_jax.run_log import RunLog

    first = RunLog(str(tmp_path))
    for step in (100, 200, 300):
        first.write({"env_steps": step, "critic_loss": 1.0})
    first.close()
    time.sleep(1.1)  # tensorboardX names event files by the second: the resumed writer's must be another file
    again = RunLog(str(tmp_path), resume_step=200)
    again.write({"env_steps": 300, "critic_loss": 0.5})
    again.close()
    events = tensorboard_events(tmp_path / "tb")
    files = sorted({e[0] for e in events})
    assert len(files) == 2
    # TensorBoard drops every earlier event at or past a START's step: the first command's 300 goes, its 100 and
    # 200 stay.
    assert [(s, w) for f, s, w in events if f == files[1]] == [(201, "session_log START"), (300, "critic_loss")]
    assert not any(w.startswith("session_log") for f, s, w in events if f == files[0])


def test_a_short_run_takes_no_more_chunk_than_it_needs():
    """The chunk length comes from log_every unless the run is shorter: STEPS=4000 with 20 envs x 25 steps per
    iteration runs 8 iterations, not the 100 of log_every=50000 (which overshot to 50000 steps)."""
    cfg = config_lib.experiment_config("pusher", "sac", {"loop.total_steps": 4000})
    assert cfg.loop.scan_iterations == 8
    assert config_lib.experiment_config("pusher", "sac").loop.scan_iterations == 50_000 // 500
    assert config_lib.experiment_config("pusher", "sac", {"loop.total_steps": 4001}).loop.scan_iterations == 9
    assert config_lib.experiment_config("pusher", "sac", {"loop.total_steps": 4000, "loop.iterations_per_call": 3}
                                        ).loop.scan_iterations == 3


def test_the_compilation_cache_folder_follows_the_environment():
    from hidio_jax import compile_cache

    assert compile_cache.resolve({}, None) == compile_cache.DEFAULT
    assert compile_cache.resolve({"HIDIO_JAX_CACHE": "/x/cache"}, None) == "/x/cache"
    assert compile_cache.resolve({"HIDIO_JAX_CACHE": "0"}, None) is None
    assert compile_cache.resolve({"HIDIO_JAX_CACHE": ""}, None) is None
    assert compile_cache.resolve({"JAX_COMPILATION_CACHE_DIR": "/y"}, None) is None  # jax's own, left alone
    assert compile_cache.resolve({}, "/z") is None
    assert compile_cache.enable() is None  # this session's cache (tests/conftest.py) is already set


def test_importing_the_packages_starts_no_jax_backend():
    """A multi-process run calls jax.distributed.initialize after these imports, and jax refuses once a backend
    exists: a jax array built at import time (a module constant) would start one."""
    code = ("import envs_mjx, hidio_jax.train, experiments.sweep, experiments.reproduce.driver\n"
            "from jax._src import xla_bridge\n"
            "assert not xla_bridge.backends_are_initialized(), 'a backend was started at import'\n")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    done = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
