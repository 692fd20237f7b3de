"""The benchmarks' own logic, on the CPU: experiments/bench/profile.py's reading of a profiler trace (device events
picked out, busy time as the union of overlapping kernels, per-unit normalisation, a real trace of a scanned
program), experiments/bench/loop.py's headline, built from the rows of several commands, and wall_check's
corner geometry."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from experiments.bench import loop, profile


def _gpu_trace():
    meta = [{"ph": "M", "name": "process_name", "pid": 1, "args": {"name": "/device:GPU:0"}},
            {"ph": "M", "name": "process_name", "pid": 2, "args": {"name": "/host:CPU"}}]
    def kernel(ts, dur, name, op):
        return {"ph": "X", "pid": 1, "ts": ts, "dur": dur, "name": name, "args": {"hlo_op": op}}

    kernels = [  # the second kernel overlaps the first by 5 us (two streams); then a 10 us gap, then a gemm
        kernel(0.0, 10.0, "loop_add_fusion", "loop_add_fusion.3"),
        kernel(5.0, 10.0, "input_reduce_fusion", "input_reduce_fusion.7"),
        kernel(25.0, 15.0, "sm90_xmma_gemm_f32", "cublas-gemm.1"),
        kernel(40.0, 5.0, "gather_fusion", "gather.2")]
    host = [{"ph": "X", "pid": 2, "ts": 0.0, "dur": 100.0, "name": "PjitFunction", "args": {"hlo_op": "x"}}]
    return meta + kernels + host


def test_summary_of_a_gpu_trace_counts_device_kernels_and_their_union():
    events = profile.device_events(_gpu_trace())
    assert len(events) == 4  # the host's event is not device work
    s = profile.summarise(events, per=2, unit="update")
    assert s["span_us"] == pytest.approx(45.0 / 2)
    assert s["busy_us"] == pytest.approx((15.0 + 20.0) / 2)  # [0, 15] and [25, 45]
    assert s["idle_share"] == pytest.approx(10.0 / 45.0)
    assert s["kernels"] == 2.0
    assert s["kinds"]["gemm"] == {"us": 7.5, "kernels": 0.5}
    assert s["kinds"]["gather"]["kernels"] == 0.5 and s["kinds"]["fusion"]["kernels"] == 1.0
    assert s["top"][0]["op"] == "cublas-gemm" and s["top"][0]["mean_us"] == 15.0


def test_a_trace_without_device_events_is_refused():
    with pytest.raises(ValueError, match="no device events"):
        profile.summarise([], per=1, unit="update")


def test_a_real_trace_of_a_scanned_program_scales_with_its_length():
    def scanned(n):
        return jax.jit(lambda x: jax.lax.scan(lambda c, _: (jnp.tanh(c @ c) * 0.5, None), x, None, length=n)[0])

    x = jnp.ones((32, 32), jnp.float32)
    short, long = (profile.trace_call(scanned(n), lambda: (x,)) for n in (4, 16))
    assert short and all("dur" in e for e in short)
    assert len(long) > 2 * len(short)  # the body's ops, once per iteration
    s = profile.summarise(long, per=16, unit="iteration")
    assert s["kinds"]["gemm"]["kernels"] >= 1.0 and 0.0 <= s["idle_share"] < 1.0


def test_the_loop_headline_pairs_each_loop_with_brax_and_the_raw_env_at_its_settings():
    base = "pusher/2048envs/batch2048"
    rows = {f"{base}/raw/ratio0": {"env_steps_per_s": 600.0},
            f"{base}/sac/ratio64": {"env_steps_per_s": 90.0, "compile_s": 30.0, "mesh1_over_plain": 0.99},
            f"{base}/brax_sac/ratio64": {"env_steps_per_s": 60.0},
            f"{base}/hidio/ratio1": {"env_steps_per_s": 300.0, "replay_share": 0.05},
            "pusher/1024envs/batch2048/sac/ratio8": {"env_steps_per_s": 10.0}}  # another command's settings
    h = loop.headline({"card": "X", "date": "d", "jax": "j", "rows": rows})
    by = {(r["num_envs"], r["replay_ratio"]): r for r in h["rows"]}
    assert sorted(by) == [(1024, 8.0), (2048, 1.0), (2048, 64.0)]
    r64, r1 = by[(2048, 64.0)], by[(2048, 1.0)]
    assert r64["card"] == "X" and r64["task"] == "pusher" and r64["batch"] == 2048
    assert r64["sac_over_brax"] == pytest.approx(1.5) and r64["sac_over_raw"] == pytest.approx(0.15)
    assert r64["hidio_env_steps_per_s"] is None and "hidio_over_brax" not in r64
    assert r64["sac_mesh1_over_plain"] == 0.99 and r64["sac_compile_s"] == 30.0
    assert r1["hidio_over_raw"] == pytest.approx(0.5) and r1["hidio_replay_share"] == 0.05
    assert by[(1024, 8.0)]["raw_env_steps_per_s"] is None  # the raw env was measured at 2048 envs only


def test_env_set_rows_stay_apart_from_the_default_tasks_in_the_headline():
    rows = {"pusher/256envs/batch2048/sac/ratio32": {"env_steps_per_s": 100.0},
            "pusher[fixed_solver_loop=True]/256envs/batch2048/sac/ratio32": {"env_steps_per_s": 130.0},
            "pusher[fixed_solver_loop=True]/256envs/batch2048/brax_sac/ratio32": {"env_steps_per_s": 65.0}}
    h = loop.headline({"card": "X", "date": "d", "jax": "j", "rows": rows})["rows"]
    assert len(h) == 2
    plain = next(r for r in h if "env_overrides" not in r)
    scan = next(r for r in h if r.get("env_overrides") == "fixed_solver_loop=True")
    assert plain["task"] == scan["task"] == "pusher"
    assert plain["sac_env_steps_per_s"] == 100.0 and plain["brax_sac_env_steps_per_s"] is None
    assert scan["sac_over_brax"] == pytest.approx(2.0)


def test_set_rows_stay_apart_from_the_default_and_from_env_set_rows():
    """A `--set` variant's rows (here the reset drawn on every step) once overwrote the default loop's of the same
    env in the merged file: its key now names the overrides, and so does its headline row."""
    key = loop.variant_key("reacher", {"fixed_solver_loop": True}, {"loop.reset_every_step": "true"})
    assert key == "reacher[fixed_solver_loop=True]{loop.reset_every_step=true}"
    assert loop.variant_key("reacher", {}, {}) == "reacher"
    rows = {"reacher[fixed_solver_loop=True]/1024envs/batch1024/sac/ratio1": {"env_steps_per_s": 580.0},
            f"{key}/1024envs/batch1024/sac/ratio1": {"env_steps_per_s": 420.0},
            "reacher{loop.presample=false}/1024envs/batch1024/sac/ratio1": {"env_steps_per_s": 470.0},
            "reacher{loop.presample=false}/1024envs/batch1024/brax_sac/ratio1": {"env_steps_per_s": 410.0}}
    h = loop.headline({"card": "X", "date": "d", "jax": "j", "rows": rows})["rows"]
    assert len(h) == 3 and all(r["task"] == "reacher" for r in h)
    by = {(r.get("env_overrides"), r.get("overrides")): r for r in h}
    assert by[("fixed_solver_loop=True", None)]["sac_env_steps_per_s"] == 580.0
    assert by[("fixed_solver_loop=True", "loop.reset_every_step=true")]["sac_env_steps_per_s"] == 420.0
    assert by[(None, "loop.presample=false")]["sac_over_brax"] == pytest.approx(470.0 / 410.0)


def test_a_headline_row_names_the_code_of_each_row_it_combines():
    """Several commands build one merged file and its stamp names the last one's commit: each row keeps its own,
    and a headline row lists every commit its figures came from, so a ratio across two codes cannot pass as one."""
    base = "reacher/1024envs/batch1024"
    rows = {f"{base}/raw/ratio0": {"env_steps_per_s": 200.0, "commit": "aaa"},
            f"{base}/hidio/ratio1": {"env_steps_per_s": 110.0, "commit": "bbb"},
            f"{base}/brax_sac/ratio1": {"env_steps_per_s": 100.0, "commit": "aaa"},
            "pusher/1024envs/batch1024/sac/ratio1": {"env_steps_per_s": 50.0}}
    h = loop.headline({"card": "X", "date": "d", "jax": "j", "commit": "bbb", "rows": rows})["rows"]
    by = {r["task"]: r for r in h}
    assert by["reacher"]["commits"] == ["aaa", "bbb"] and by["reacher"]["hidio_over_brax"] == pytest.approx(1.1)
    assert by["pusher"]["commits"] == []


def test_rows_at_another_replay_size_stay_apart_and_name_it():
    """brax's insert rolls its whole buffer once full, so a loop's figure depends on the replay's size: rows
    measured with --replay N keep their own key and headline row, and rows of the default size say theirs."""
    base = "pusher/2048envs/batch2048"
    rows = {f"{base}/sac/ratio1": {"env_steps_per_s": 90.0}, f"{base}/brax_sac/ratio1": {"env_steps_per_s": 100.0},
            f"{base}/replay4000000/sac/ratio1": {"env_steps_per_s": 88.0},
            f"{base}/replay4000000/brax_sac/ratio1": {"env_steps_per_s": 55.0}}
    h = loop.headline({"card": "X", "date": "d", "jax": "j", "rows": rows})["rows"]
    by = {r["replay_size"]: r for r in h}
    assert sorted(by) == [loop.DEFAULT_REPLAY, 4000000]
    assert by[loop.DEFAULT_REPLAY]["sac_over_brax"] == pytest.approx(0.9)
    assert by[4000000]["sac_over_brax"] == pytest.approx(1.6) and by[4000000]["num_envs"] == 2048


def test_kernels_of_the_scanned_update_count_the_bodies_of_its_calls():
    """experiments/bench/learner.py's count: fusions one each, a call or an async call by its body's instructions,
    bookkeeping (tuples, parameters, async-done) not at all, conditionals apart."""
    from experiments.bench.learner import body_kernels

    hlo = """
%callee (p: f32[2]) -> f32[2] {
  %p = f32[2]{0} parameter(0)
  %a = f32[2]{0} fusion(f32[2]{0} %p), kind=kLoop, calls=%fused_a
  ROOT %b = f32[2]{0} fusion(f32[2]{0} %a), kind=kLoop, calls=%fused_b
}

%body (t: (s32[], f32[2])) -> (s32[], f32[2]) {
  %t = (s32[], f32[2]{0}) parameter(0)
  %i = s32[] get-tuple-element((s32[], f32[2]{0}) %t), index=0
  %x = f32[2]{0} get-tuple-element((s32[], f32[2]{0}) %t), index=1
  %c = f32[2]{0} call(f32[2]{0} %x), to_apply=%callee
  %s = ((f32[2]{0}), f32[2]{0}, s32[]) async-start(f32[2]{0} %c), calls=%callee
  %d = f32[2]{0} async-done(((f32[2]{0}), f32[2]{0}, s32[]) %s)
  %k = f32[2]{0} conditional(pred[] %q, f32[2]{0} %d, f32[2]{0} %d), true_computation=%callee, false_computation=%callee
  %n = s32[] add(s32[] %i, s32[] %one)
  ROOT %r = (s32[], f32[2]{0}) tuple(s32[] %n, f32[2]{0} %k)
}

ENTRY %main () -> () {
  %w = (s32[], f32[2]{0}) while((s32[], f32[2]{0}) %init), condition=%cond, body=%body
}
"""
    assert body_kernels(hlo) == (2 + 2 + 1 + 1, 1)


def test_results_name_the_commit_they_measured(monkeypatch):
    import subprocess

    from experiments.bench import common

    monkeypatch.setenv("HIDIO_JAX_COMMIT", "abc1234")  # a GPU machine's copy has no git: the command names it
    assert common.stamp()["commit"] == "abc1234"
    monkeypatch.delenv("HIDIO_JAX_COMMIT")
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True,
                              cwd=common.RESULTS).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the commit comes from $HIDIO_JAX_COMMIT alone")
    assert common.commit() in (head, head + "+")


def test_wall_check_corners_and_bad_arguments(capsys):
    """The corner geometry the wall check measures with (no MJX: its rollouts are in test_envs), and its refusals."""
    from experiments.bench import wall_check

    # At the origin facing +x the rear corners are 5.3775 m inside the back wall; backed 6 m they are 0.6225 m past.
    np.testing.assert_allclose(wall_check.corner_penetration(np.array([[0.0, 0.0, 0.0], [-6.0, 0.0, 0.0]])),
                               [0.0, 6.3225 - 5.6], atol=1e-6)
    # Turned by 90 degrees at y = 5.5, the chassis' rear corners point at -y and its front at +y: 0.0225 m past the
    # side wall's inner face at 5.6; past x = 1.75, where the side wall ends, the arena is open.
    np.testing.assert_allclose(wall_check.corner_penetration(np.array([[0.0, 5.5, np.pi / 2], [3.0, 5.5, np.pi / 2]])),
                               [0.0225, 0.0], atol=1e-6)
    for bad, word in ((["--steps", "0"], "--steps"), (["--speed-batch", "-1"], "--speed-batch")):
        with pytest.raises(SystemExit):
            wall_check.main(bad)
        assert word in capsys.readouterr().err


def test_brax_peer_learner_is_brax_sac_step_with_its_polyak_target():
    """The learner bench's peer runs brax's own SAC step: after one update the critic has moved and the target is
    brax's Polyak average of the old target (= the initial critic) and the new critic, at tau 0.005."""
    from experiments.bench.learner import brax_sgd_scan

    run, (state, data, key) = brax_sgd_scan(obs_size=3, action_size=2, batch=8, updates=1, hidden=(16, 16))
    ((pi, _, q, _, target_q, log_alpha, _), _), metrics = jax.jit(run)(state, data, key)
    assert sorted(metrics) == ["actor_loss", "alpha", "alpha_loss", "critic_loss"] and metrics["alpha"].shape == (1,)
    q0 = state[2]
    moved = jax.tree_util.tree_map(lambda a, b: float(jnp.max(jnp.abs(a - b))), q, q0)
    assert max(jax.tree_util.tree_leaves(moved)) > 1e-6
    expect = jax.tree_util.tree_map(lambda t, n: 0.995 * t + 0.005 * n, q0, q)
    for got, want in zip(jax.tree_util.tree_leaves(target_q), jax.tree_util.tree_leaves(expect), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)
    assert float(log_alpha) != 0.0 and np.isfinite(float(log_alpha))


def test_replay_fill_is_that_of_the_least_full_buffer():
    """The loop bench times past a full replay: fill is read over every buffer of an agent's replay pytree (HIDIO's
    step replay and its option ring), and the least full one decides."""
    from hidio_jax import replay as rb

    steps = rb.init({"x": jnp.zeros((2, 3))}, rows=4)
    ring = rb.init_env_ring({"u": jnp.zeros((2, 1))}, rows=4, capacity=2)
    assert loop.replay_fill(steps) == 0.0
    steps = rb.insert(steps, {"x": jnp.ones((4, 2, 3))})
    assert loop.replay_fill(steps) == 1.0
    # one option in env 0, two in env 1: the ring is half full where it is emptiest
    ring = rb.insert_masked(ring, {"u": jnp.ones((2, 2, 1))}, jnp.array([[1, 1], [0, 1]]))
    assert loop.replay_fill((steps, ring)) == 0.5
    ring = rb.insert_masked(ring, {"u": jnp.ones((1, 2, 1))}, jnp.array([[1, 1]]))
    assert loop.replay_fill((steps, ring)) == 1.0
    assert loop.replay_fill((rb.init({"x": jnp.zeros((2, 3))}, rows=4), ring)) == 0.0


def test_the_split_takes_the_scans_floor_off_each_replay_part_it_timed_alone():
    parts = {"insert_s": 0.10, "sample_s": 0.08, "learner_s": 0.9, "floor_s": 0.02}
    r = loop.split_row(step_s=2.0, collect_s=1.2, parts=parts)
    assert r["split_s"] == pytest.approx({"physics": 1.1, "insert": 0.10, "sample": 0.08, "updates": 0.82,
                                          "overhead": -0.1})
    assert r["replay_share"] == pytest.approx(0.09) and r["replay_share_net"] == pytest.approx(0.07)
    collect_only = loop.split_row(step_s=1.0, collect_s=1.0, parts={"insert_s": 0.05, "floor_s": 0.02})
    assert collect_only["replay_share_net"] == pytest.approx(0.03)  # no gathers timed: one floor, not two
    assert loop.split_row(1.0, 1.0, {"insert_s": 0.01, "floor_s": 0.02})["replay_share_net"] == 0.0


def test_the_env_bench_keys_an_env_set_variant_apart_from_the_task(tmp_path, monkeypatch, capsys):
    """`--env-set` steps every measurement of the command on that variant of the task, in rows of its own."""
    import json

    from experiments.bench import envs

    monkeypatch.setenv("OUT", str(tmp_path))
    envs.main(["--tasks", "point_mass", "--batches", "2", "--steps", "2", "--env-set", "n_substeps=3"])
    detail = json.load(open(tmp_path / "envs_cpu_detail.json"))
    assert list(detail["results"]) == ["point_mass[n_substeps=3]"]
    assert detail["results"]["point_mass[n_substeps=3]"]["2"]["substeps"] == 3
    with pytest.raises(SystemExit):
        envs.main(["--tasks", "point_mass", "--batches", "2", "--steps", "2", "--env-set", "nope=1"])
    assert "nope" in capsys.readouterr().err
