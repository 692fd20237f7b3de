"""Reward terms, success and termination at hand-placed states (no rollout: the task functions alone)."""

import functools
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs_mjx


@functools.cache
def _resets(name: str):
    """256 reset states of the task: one compile of its reset per task for every test here (MJX's reset is a
    forward pass, tens of seconds to compile on 2 cores)."""
    return jax.jit(jax.vmap(envs_mjx.make(name).reset))(jax.random.split(jax.random.PRNGKey(1), 256))


def _reset(name: str):
    """The first of them, through the host (slicing on the device would compile a program per leaf)."""
    return jax.tree_util.tree_map(lambda x: jnp.asarray(np.asarray(x)[0]), _resets(name))


def _task(env, state, data, action):
    obs, reward, done, success, terms, _ = env._task_step(state, data, jnp.asarray(action, jnp.float32))
    return float(reward), float(done), float(success), {k: float(v) for k, v in terms.items()}


@pytest.fixture(scope="module")
def reacher():
    return envs_mjx.make("reacher"), _reset("reacher")


def test_reacher_radius_and_torque_penalty(reacher):
    env, s = reacher
    data = s.pipeline_state
    ee = data.site_xpos[env._ee]
    for offset, inside in ((0.24, True), (0.26, False)):
        d = data.replace(mocap_pos=data.mocap_pos.at[env._goal].set(ee + jnp.array([0.0, offset, 0.0])))
        r, done, succ, terms = _task(env, s, d, np.zeros(7))
        assert (succ, r, done) == ((1.0, 1.0, 0.0) if inside else (0.0, 0.0, 0.0))
    a = np.full(7, 0.5)
    _, _, _, terms = _task(env, s, data, a)
    assert terms["reward_action"] == pytest.approx(-1e-4 * np.sum((20 * a) ** 2), rel=1e-5)  # -0.07


def test_pusher_radius_is_3d():
    base = envs_mjx.make("pusher")
    s = _reset("pusher")
    puck = np.asarray(base.puck_pos(s.pipeline_state))
    for offset, inside in (((0.0, 0.0, 0.24), True), ((0.2, 0.0, 0.2), False)):
        env = envs_mjx.make("pusher", goal=tuple(float(x) for x in puck + np.array(offset)))
        r, _, succ, terms = _task(env, s, s.pipeline_state, np.ones(7))
        assert succ == float(inside)
        assert terms["reward_action"] == pytest.approx(-1e-3 * 7 * 4, rel=1e-5)
        assert r == pytest.approx(float(inside) - 0.028, abs=1e-6)


def _goal_task_state(env, goal_xy, distractors=((4.0, 4.0),) * 5, init_distance=None):
    s = _reset("goal_task")
    data = s.pipeline_state
    xy = jnp.asarray([goal_xy, *distractors], jnp.float32)
    qpos, mocap = env.place(data.qpos, data.mocap_pos, ("goal", *env.distractor_bodies), xy)
    info = dict(s.info)
    info["init_distance"] = jnp.float32(np.linalg.norm(goal_xy) if init_distance is None else init_distance)
    return s.replace(info=info), data.replace(qpos=qpos, mocap_pos=mocap)


def test_goal_task_success_needs_distance_and_heading():
    env = envs_mjx.make("goal_task")
    zero = np.zeros(2)
    # The robot is at the origin facing +x.
    for goal, expect in (((0.45, 0.0), 1.0), ((0.3, 0.25), 1.0), ((0.0, 0.45), 0.0), ((-0.45, 0.0), 0.0),
                         ((0.55, 0.0), 0.0)):
        s, d = _goal_task_state(env, goal)
        r, done, succ, _ = _task(env, s, d, zero)
        assert (succ, done, r) == (expect, expect, expect), goal


def test_goal_task_failure_distractor_and_action_penalties():
    env = envs_mjx.make("goal_task")
    s, d = _goal_task_state(env, (3.0, 0.0), init_distance=0.9)  # 3.0 > 0.9 + 2: too far
    r, done, succ, terms = _task(env, s, d, np.zeros(2))
    assert (r, done, succ) == (-1.0, 1.0, 0.0)
    near = ((0.3, 0.0), (0.0, -0.45), (4.0, 4.0), (4.0, -4.0), (-4.0, 4.0))  # two within 0.5 m
    s, d = _goal_task_state(env, (3.0, 0.0), distractors=near)
    r, done, _, terms = _task(env, s, d, np.array([1.0, -0.5]))
    # The authors' runs: no distractor penalty, and an action cost of 0.01 times the mean of the squared actions.
    assert terms["reward_distractor"] == 0.0
    assert terms["reward_action"] == pytest.approx(-0.01 * 1.25 / 2)
    assert (r, done) == (pytest.approx(-0.00625), 0.0)
    prose = envs_mjx.make("goal_task", distractor_penalty=0.5)  # the paper's prose: -0.5 per distractor near
    assert _task(prose, s, d, np.zeros(2))[3]["reward_distractor"] == pytest.approx(-1.0)


def test_goal_task_failure_is_measured_from_the_last_distractor_unless_asked_for_the_goal():
    """SocialRobot's GoalTask overwrites its initial distance for every object it places, so the failure radius
    is the last distractor's initial distance + 2; failure_distance='goal' takes the goal's (the paper's prose)."""
    for which, index in (("last_distractor", -1), ("goal", 0)):
        env = envs_mjx.make("goal_task", failure_distance=which)
        qpos, _, mocap, info = env._reset_task(jax.random.PRNGKey(5))
        data = types.SimpleNamespace(qpos=qpos, mocap_pos=mocap)
        objects = np.asarray(env.object_xy(data, ("goal", *env.distractor_bodies)))
        assert float(info["init_distance"]) == pytest.approx(float(np.linalg.norm(objects[index])), rel=1e-6)
    with pytest.raises(ValueError, match=r"unknown failure_distance 'gaol'.*'last_distractor'.*'goal'"):
        envs_mjx.make("goal_task", failure_distance="gaol")


def test_kick_ball_success_inside_gate_only():
    env = envs_mjx.make("kick_ball")
    s = _reset("kick_ball")
    for xy, expect in (((-5.1, 0.5), 1.0), ((-5.1, -0.99), 1.0), ((-4.9, 0.0), 0.0), ((-5.1, 1.2), 0.0)):
        d = s.pipeline_state.replace(qpos=s.pipeline_state.qpos.at[3:5].set(jnp.asarray(xy, jnp.float32)))
        r, done, succ, _ = _task(env, s, d, np.zeros(2))
        assert (succ, done) == (expect, expect), xy
    assert float(s.obs[6]) == -5.0 and float(s.obs[7]) == 0.0  # the gate's position is observed


@pytest.mark.parametrize("name", ["goal_task", "kick_ball"])
def test_placement_respects_arena_and_separation(name):
    env, states = envs_mjx.make(name), _resets(name)
    objects = np.asarray(jax.vmap(lambda d: env.object_xy(d, (env.goal_body, *env.distractor_bodies)))(
        states.pipeline_state))
    if name == "kick_ball":
        assert np.all(np.abs(objects[:, 0]) <= 1.0)
    assert np.all(np.abs(objects) <= 5.0)
    pts = np.concatenate([np.zeros((256, 1, 2)), objects], axis=1)  # the agent at the origin
    gaps = np.linalg.norm(pts[:, :, None] - pts[:, None, :], axis=-1) + np.eye(pts.shape[1]) * 99
    if name == "kick_ball":
        # The ball keeps no distance from the robot (SocialRobot's KickingBallTask): some starts are within 0.5 m.
        assert np.mean(gaps[:, 0, 1] < 0.5) > 0.05
        gaps[:, 0, 1] = gaps[:, 1, 0] = 99
    assert gaps.min() >= 0.5 - 1e-6
