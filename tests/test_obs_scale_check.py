"""experiments/obs_scale_check.py's wrapper hands the agent the task's observation divided by the scale, at reset and
at every step, and leaves the physics alone."""

import json

import jax
import jax.numpy as jnp
import numpy as np

import envs_mjx
from experiments.obs_scale_check import ScaledObservation


def test_the_wrapped_task_divides_the_observation_and_nothing_else():
    env = envs_mjx.make("reacher")
    scale = np.linspace(1.0, 5.0, env.observation_size)
    wrapped = ScaledObservation(env, scale)
    key, action = jax.random.PRNGKey(0), jnp.full((env.action_size,), 0.5)

    def run(e):
        s0 = e.reset(key)
        return s0, e.step(s0, action)

    (r0, r1), (w0, w1) = jax.jit(lambda: (run(env), run(wrapped)))()  # one program: one compile
    for raw, scaled in ((r0, w0), (r1, w1)):
        np.testing.assert_allclose(scaled.obs, raw.obs / scale, rtol=1e-6)
        np.testing.assert_array_equal(scaled.pipeline_state.qpos, raw.pipeline_state.qpos)
        assert float(scaled.reward) == float(raw.reward)
    assert wrapped.observation_size == env.observation_size and wrapped.episode_length == env.episode_length


def test_a_rerun_keeps_the_variants_run_earlier_at_the_same_settings(tmp_path):
    from experiments.obs_scale_check import _earlier

    rows = [{"env_steps": 44800, "worker_entropy": 1.0}]
    old = {"task": "reacher", "steps": 460000, "scale": [1.0, 2.5], "date": "2026-12-13", "jax": "0.10.2",
           "device": "cpu", "commit": "9d97fea", "variants": {"raw": rows}}  # the first file's layout: bare rows
    path = tmp_path / "obs_scale_reacher_cpu.json"
    path.write_text(json.dumps(old))
    now = {"task": "reacher", "steps": 460000, "scale": [1.0, 2.5]}
    kept = _earlier(str(path), now)
    assert kept == {"raw": {"stamp": {"date": "2026-12-13", "jax": "0.10.2", "device": "cpu", "commit": "9d97fea"},
                            "rows": rows}}
    assert _earlier(str(path), {**now, "steps": 100}) == {}  # other settings: not the same experiment
    assert _earlier(str(path), {**now, "scale": [1.0, 3.0]}) == {}
    assert _earlier(str(path), {**now, "scale": [1.0, 2.5, 4.0]}) == {}  # another task's size: no broadcast
    assert _earlier(str(tmp_path / "missing.json"), now) == {}
