"""The four MJX tasks through the batch wrapper: shapes, determinism, resets, success, robustness; the solver loop as
a scan and the reset drawn on every step change neither the physics nor the episodes."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import Env, State
from mujoco import mjx

import envs_mjx
from tests.rollouts import N_ENVS, rollout, steps_for

SIZES = {"reacher": (17, 7), "pusher": (20, 7), "goal_task": (18, 2), "kick_ball": (30, 2)}
HORIZON = {"reacher": 100, "pusher": 100, "goal_task": 100, "kick_ball": 200}
# Scripted controllers' success rates over 16 envs x 2 episodes; each measured well above its bar (reacher 1.0,
# pusher 1.0, goal_task 0.50, kick_ball 0.33 over 32 episodes). GoalTask's ceiling is low: under the authors'
# failure radius (the last distractor's initial distance + 2) 18% of its episodes fail on their first step, and
# the torque-driven robot turns slowly (its camera link's inertia).
SCRIPTED_MIN = {"reacher": 0.9, "pusher": 0.9, "goal_task": 0.35, "kick_ball": 0.2}


@functools.cache
def idle_rollout(name: str):
    """Two episodes of zero actions, run once per task for the tests that read them (a KickBall rollout runs for
    about 10 s on 2 cores)."""
    return rollout(name, jax.random.PRNGKey(5), scripted=False)


# The diff-drive tasks' arcs into the side walls at full speed (test_robot_stays_out_of_the_walls), in the stress
# rollout's first slots: from the poses its key draws there, most of them reach a wall.
WALL_ARCS = np.array([[1.0, 0.95], [0.95, 1.0], [1.0, 0.9], [0.9, 1.0], [-1.0, -0.95], [-0.95, -1.0]], np.float32)
ARC_SLOTS = slice(0, len(WALL_ARCS))
STRESS_SEED = 11


def stress_actions(env) -> np.ndarray:
    """Uniform random actions, except: slots 10-13 hold huge and non-finite actions at intervals, slot 14 bang-bang
    at full scale, and on the diff-drive tasks slots 0-5 the wall arcs."""
    t = steps_for(env)
    key = jax.random.PRNGKey(STRESS_SEED)
    acts = np.array(jax.random.uniform(key, (t, N_ENVS, env.action_size), minval=-1, maxval=1))
    acts[::7, 10] = 1e9
    acts[::5, 11] = -1e9
    acts[::3, 12, 0] = np.nan
    acts[1::3, 13, -1] = np.inf
    acts[:, 14] = np.where(np.arange(t)[:, None] % 2, 1.0, -1.0)
    if env.action_size == WALL_ARCS.shape[1]:
        acts[:, ARC_SLOTS] = WALL_ARCS
    return acts


def run_stress(name: str):
    """(actions, rollout) of stress_actions."""
    acts = stress_actions(envs_mjx.make(name))
    return acts, rollout(name, jax.random.PRNGKey(STRESS_SEED), jnp.asarray(acts))


# run once per task for the tests that read it (shapes and determinism, extreme actions, the walls)
stress_rollout = functools.cache(run_stress)


def episode_success(traj) -> np.ndarray:
    """Success of each finished episode: metrics['success'] on the step that ended it."""
    done = np.asarray(traj["done"]) > 0
    return np.asarray(traj["success"])[done]


@pytest.mark.parametrize("name", list(SIZES))
def test_sizes_and_horizon(name):
    env = envs_mjx.make(name)
    assert (env.observation_size, env.action_size) == SIZES[name]
    assert env.episode_length == HORIZON[name]


def test_aliases_and_overrides():
    assert isinstance(envs_mjx.make("goaltask"), envs_mjx.GoalTask)
    assert isinstance(envs_mjx.make("KickBall"), envs_mjx.KickBall)
    assert envs_mjx.make("reacher", goal_std=0.05).config.goal_std == 0.05


def test_bad_names_and_overrides_are_refused():
    with pytest.raises(ValueError, match=r"unknown env 'walker'.*kick_ball.*pusher.*reacher"):
        envs_mjx.make("walker")
    with pytest.raises(ValueError, match=r"unknown override\(s\) \['goal_sdt'\].*goal_std"):
        envs_mjx.make("reacher", goal_sdt=0.1)
    with pytest.raises(ValueError, match="n_substeps must be >= 1, got 0"):
        envs_mjx.make("pusher", n_substeps=0)
    with pytest.raises(ValueError, match=r"unknown integrator 'verlet'.*euler"):
        envs_mjx.make("pusher", integrator="verlet")
    with pytest.raises(ValueError, match="num_envs must be >= 1"):
        envs_mjx.AutoResetBatchEnv(envs_mjx.make("reacher"), 0)


@pytest.mark.parametrize("name", list(SIZES))
def test_shapes_dtypes_and_determinism(name):
    env = envs_mjx.make(name)
    _, (s0, _, traj) = stress_rollout(name)
    obs_dim, _ = SIZES[name]
    assert s0.obs.shape == (N_ENVS, obs_dim) and s0.obs.dtype == jnp.float32
    assert traj["obs"].shape == (steps_for(env), N_ENVS, obs_dim) and traj["obs"].dtype == jnp.float32
    assert traj["reward"].dtype == jnp.float32 and traj["done"].dtype == jnp.float32
    # Same key, same actions: the same trajectory, bit for bit.
    _, (_, _, again) = run_stress(name)
    np.testing.assert_array_equal(np.asarray(traj["obs"]), np.asarray(again["obs"]))
    # Another key: other initial states.
    s0b = idle_rollout(name)[0]
    assert not np.allclose(np.asarray(s0.obs), np.asarray(s0b.obs))


def _task_layout(name, traj):
    """What is drawn at reset, per step and env: reacher's goal, pusher's puck, the diff-drive tasks' objects."""
    if name == "reacher":
        return np.asarray(traj["obs"])[..., 7:10]
    if name == "pusher":
        return np.asarray(traj["obs"])[..., 17:19]
    # The diff-drive tasks: the table, their static distractor (the movable objects settle or get pushed)
    return np.asarray(traj["mocap_pos"])[..., :2].reshape(*traj["mocap_pos"].shape[:2], -1)


@pytest.mark.parametrize("name", list(SIZES))
def test_truncation_termination_final_obs_and_fresh_episodes(name):
    env = envs_mjx.make(name)
    s0, _, traj = idle_rollout(name)
    term, trunc, done = (np.asarray(traj[k]) for k in ("termination", "truncation", "done"))
    np.testing.assert_array_equal(done, np.maximum(term, trunc))
    assert not np.any((term > 0) & (trunc > 0))
    t = env.episode_length
    if name in ("reacher", "pusher"):  # no early end: a time limit every episode_length steps
        assert term.sum() == 0
        assert np.all(trunc[t - 1] == 1) and np.all(trunc[2 * t - 1] == 1)
        assert trunc.sum() == 2 * N_ENVS
    # On an ending step, obs is the next episode's first observation and final_obs the true last one.
    obs, final = np.asarray(traj["obs"]), np.asarray(traj["final_obs"])
    ended = done > 0
    assert ended.any()
    assert not np.allclose(obs[ended], final[ended])
    np.testing.assert_array_equal(obs[~ended], final[~ended])
    # Every slot draws a fresh episode at each reset, never the cached first one.
    layout = _task_layout(name, traj)
    for i in range(N_ENVS):
        ends = np.flatnonzero(ended[:, i])
        assert len(ends) >= 1
        first, second = layout[ends[0], i], layout[ends[0] + 1, i]  # step ends[0] holds the reset state
        # The first episode's layout: the reset's (GoalTask's first episode may end on its first step: its failure
        # radius is the last distractor's initial distance + 2, which a farther goal is already beyond).
        before = _task_layout(name, {"obs": s0.obs[None], "mocap_pos": s0.pipeline_state.mocap_pos[None]})[0, i]
        assert not np.allclose(first, before), f"slot {i} replayed its first episode"
        if not ended[ends[0] + 1, i]:  # (unless that episode ended on its first step too)
            np.testing.assert_allclose(first, second, atol=1e-5)  # the new layout then holds


class _Counter(Env):
    """A task with no physics, for the wrapper's own bookkeeping: obs counts the steps, every step pays 0.5, and
    an action > 0 ends the episode (a termination)."""

    def reset(self, rng):
        return State(None, jnp.zeros(1), jnp.float32(0), jnp.float32(0), {"success": jnp.float32(0)}, {})

    def step(self, state, action):
        ended = (action[0] > 0).astype(jnp.float32)
        return state.replace(obs=state.obs + 1, reward=jnp.float32(0.5), done=ended, metrics={"success": ended})

    observation_size, action_size, backend, episode_length = 1, 1, "none", 3


def test_the_time_limit_truncates():
    batch = envs_mjx.AutoResetBatchEnv(_Counter(), 2)
    s = batch.reset(jax.random.PRNGKey(0))
    for t in range(3):  # env 0 runs into the time limit; env 1 ends itself on the limit's step
        s = batch.step(s, jnp.array([[0.0], [1.0 if t == 2 else 0.0]]))
    term, trunc = np.asarray(s.info["termination"]), np.asarray(s.info["truncation"])
    np.testing.assert_array_equal(s.done, [1, 1])
    np.testing.assert_array_equal(s.info["final_obs"], [[3], [3]])
    np.testing.assert_array_equal(s.obs, [[0], [0]])  # both reset
    np.testing.assert_array_equal(term[1], 1)  # the task's own end is a termination, unpenalised
    np.testing.assert_array_equal([term[0], trunc[0]], [0, 1])
    np.testing.assert_allclose(s.reward, [0.5, 0.5])
    np.testing.assert_allclose(s.info["final_return"], [1.5, 1.5])
    np.testing.assert_array_equal(trunc[1], 0)


@pytest.mark.parametrize("name", list(SIZES))
def test_scripted_controller_succeeds_and_zero_actions_do_not(name):
    _, _, traj = rollout(name, jax.random.PRNGKey(6), scripted=True)
    rate = episode_success(traj).mean()
    assert rate >= SCRIPTED_MIN[name], f"{name}: scripted success {rate:.2f} < {SCRIPTED_MIN[name]}"
    idle_rate = episode_success(idle_rollout(name)[2]).mean()
    # The pusher's puck starts about 0.29 m from the goal, 0.25 is success: a few starts are inside already.
    assert idle_rate <= (0.15 if name == "pusher" else 0.0), f"{name}: zero actions succeed {idle_rate:.2f}"


@pytest.mark.parametrize("name", list(SIZES))
def test_extreme_and_nonfinite_actions_never_reach_the_physics(name):
    acts, (_, _, traj) = stress_rollout(name)
    for k in ("obs", "reward", "final_obs", "qpos"):
        assert np.all(np.isfinite(np.asarray(traj[k]))), k
    bad = ~np.all(np.isfinite(acts), axis=-1)
    np.testing.assert_array_equal(np.asarray(traj["nonfinite_action"]) > 0, bad)
    assert np.asarray(traj["nonfinite_physics"]).sum() == 0


@pytest.mark.parametrize("name", ["goal_task", "kick_ball"])
def test_the_wheel_torques_drive_the_robot_as_rolling_wheels_would(name):
    """From rest, one second of full torque on both wheels in C MuJoCo under the task's own physics and drive
    (env.c_step: the MJX step's drive and grip): rolling without slip, the robot accelerates at
    2 tau / r / (m + 2 I / r^2), m the robot's 9.67 kg (chassis, camera link, wheels), I a wheel's 0.009 about its
    axle. A spin in place (-1, +1) turns it with no sideways slip of the axle's midpoint, and a turn while driving
    keeps it too: the grip holds. drive='velocity' (the paper's prose) tracks the commanded wheel speeds instead."""
    import mujoco

    env = envs_mjx.make(name)
    model = env.build_model(env.config)

    def drive(action, steps=10, env=env, model=model):
        d = _clear_arena(env, model)
        mujoco.mj_forward(model, d)
        for _ in range(steps):
            env.c_step(model, d, np.asarray(action, np.float32))
        return d

    accel = 2 * 1.0 / 0.11 / (9.67 + 2 * 0.009 / 0.11 ** 2)
    d = drive([1.0, 1.0])
    np.testing.assert_allclose(d.qvel[:3], [accel * 1.0, 0.0, 0.0], atol=1e-3)
    for action in ([-1.0, 1.0], [1.0, 0.3]):
        d = drive(action)
        yaw = d.qpos[2]
        sideways = -np.sin(yaw) * d.qvel[0] + np.cos(yaw) * d.qvel[1]
        assert abs(yaw) > 0.3 and abs(sideways) < 1e-4, (action, yaw, sideways)
    servo = envs_mjx.make(name, drive="velocity", integrator="implicitfast", timestep=0.0125, n_substeps=8)
    d = drive([0.5, 0.5], env=servo, model=servo.build_model(servo.config))
    np.testing.assert_allclose(d.qvel[0], 0.5 * 30.0 * 0.11, rtol=0.01)
    with pytest.raises(ValueError, match=r"drive='velocity' needs integrator='implicitfast'"):
        envs_mjx.make(name, drive="velocity")
    with pytest.raises(ValueError, match=r"unknown drive 'servo'.*'torque'.*'velocity'"):
        envs_mjx.make(name, drive="servo")


@pytest.mark.parametrize("name", ["reacher", "pusher"])
def test_fast_model_agrees_with_original_settings_in_c_mujoco(name):
    """Slot 0 of the shared rollout replayed in C MuJoCo under ORIGINAL_PHYSICS: the drift stays small over the
    first 10 control steps (the full-episode figures are in docs/notebook/benchmarks_history.md, "Speed settings
    and physics agreement", from experiments/bench)."""
    from envs_mjx.base import replace_config
    from experiments.bench.physics_agreement import c_rollout, quantities

    env = envs_mjx.make(name)
    key = jax.random.PRNGKey(8)
    acts = np.repeat(np.asarray(jax.random.uniform(key, (steps_for(env) // 5 + 1, N_ENVS, env.action_size),
                                                   minval=-1, maxval=1)), 5, axis=0)[: steps_for(env)]
    s0, _, traj = rollout(name, key, jnp.asarray(acts))
    data0 = jax.tree_util.tree_map(lambda x: x[0], s0.pipeline_state)
    orig = replace_config(env.config, env.ORIGINAL_PHYSICS)
    ctrls = np.stack([np.asarray(env._ctrl(jnp.asarray(a))) for a in acts[:10, 0]])
    q_ref = c_rollout(env.build_model(orig), orig.n_substeps, data0, ctrls)
    ours, ref = quantities(name, np.asarray(traj["qpos"])[:10, 0]), quantities(name, q_ref)
    # Guards against regressions, set above the drift measured when ours differed from the original (Reacher at
    # Euler: 0.16-0.18 rad over 10 steps; Pusher without eulerdamp: 0.015-0.05 rad;
    # docs/notebook/benchmarks_history.md). Both now run the original's integrator and damping, so these bounds are
    # loose; the fidelity bench (experiments/fidelity/arms.py) measures the agreement itself.
    bound = {"arm_joints_rad": 0.25 if name == "reacher" else 0.08, "puck_xy_m": 0.02}
    for k in ref:
        err = float(np.max(np.abs(ours[k] - ref[k])))
        assert err < bound[k], f"{name} {k}: drift {err:.4f} over 10 steps"


def test_robot_stays_out_of_the_walls():
    """KickBall's stress rollout, whose slots 0-5 hold arcs into the side walls at full speed (the same robot,
    walls and contact pairs as GoalTask's; experiments/bench/wall_check.py drives both from eight poses): no
    chassis corner gets 0.15 m past a wall. The bound tells the shipped 12.5 ms physics step from the 25 ms one,
    whose walls were soft against the implicitly integrated servos: 0.19-0.41 m on these slots, and
    before the bumper spheres 1.25-1.43 m (MJX's box-plane contact keeps only the corners within 1 mm of the
    deepest, so a slightly turned chassis met the wall at one edge)."""
    from experiments.bench.wall_check import corner_penetration

    _, (_, _, traj) = stress_rollout("kick_ball")
    depth = corner_penetration(np.asarray(traj["qpos"])[:, ARC_SLOTS, :3]).max(axis=0)
    assert np.sum(depth > 0) >= 4, f"fewer than 4 of the arcs reached a wall: {depth}"
    assert depth.max() < 0.15, depth


def _clear_arena(env, model):
    """C MuJoCo data of the task at rest with the ball or goal, the movable distractors and the table out of play."""
    import mujoco

    d = mujoco.MjData(model)
    qpos, mocap = env.park(jnp.asarray(d.qpos), jnp.asarray(d.mocap_pos), (env.goal_body, *env.distractor_bodies))
    d.qpos[:], d.mocap_pos[:] = np.asarray(qpos), np.asarray(mocap)
    return d


@pytest.mark.parametrize("name", ["goal_task", "kick_ball"])
def test_robot_does_not_drive_through_a_table_leg(name):
    """wall_check's distractor cases (the table placed with a leg, r 0.02, 2 m ahead or behind, held full-torque
    drives from rest) in C MuJoCo under the task's own physics and drive (env.c_step; the MJX rollouts are the
    benchmark's, to keep this test free of a compile): some leg is met, and none gets more than 0.08 m into the
    chassis box (measured: 0.059 at GoalTask's 12.5 ms step, 0.003 at KickBall's 1/120 s). At 25 ms GoalTask's
    robot backing into a leg at full torque drove through it (0.159, the leg's centre inside the box)."""
    import mujoco

    from experiments.bench.wall_check import DISTRACTOR_CASES, LEG_OFFSET, distractor_placement, leg_overlap

    env = envs_mjx.make(name)
    model = env.build_model(env.config)
    starts = np.array([c[1] for c in DISTRACTOR_CASES], np.float32)
    placed = distractor_placement(starts, np.array([c[3] for c in DISTRACTOR_CASES], np.float32))
    overlaps = []
    for (_, _, action, _), start, xy in zip(DISTRACTOR_CASES, starts, placed, strict=True):
        d = _clear_arena(env, model)
        table_xy = jnp.asarray(xy - LEG_OFFSET)[None]
        _, mocap = env.place(jnp.asarray(d.qpos), jnp.asarray(d.mocap_pos), ["table"], table_xy)
        d.mocap_pos[:] = np.asarray(mocap)
        d.qpos[:3] = start
        mujoco.mj_forward(model, d)
        poses = []
        for _ in range(30):
            env.c_step(model, d, np.asarray(action, np.float32))
            poses.append(d.qpos[:3].copy())
        overlaps.append(leg_overlap(np.asarray(poses), xy))
    assert max(overlaps) > 0.0  # the cases meet a leg
    assert max(overlaps) < 0.08, (name, overlaps)


# KickBall's gate: (case, robot pose (x, y, yaw), ball xy, the geom pair pressed together, 3 cm in). The nets are
# boxes, so the chassis against a net is MJX's box-box collision; the robot backing into the gate stops at the back
# net (wall_check: 0.0 m past the back wall behind it, where GoalTask's robot reaches it).
NET_CASES = (
    ("chassis rear into the back net", (-5.2075, 0.0, 0.0), (3.0, 3.0), ("chassis", "net_back")),
    ("chassis corner into the back net, yaw 0.4", (-5.179, 0.0, 0.4), (3.0, 3.0), ("chassis", "net_back")),
    ("chassis front into the left net", (-5.25, 0.9875, np.pi / 2), (3.0, 3.0), ("chassis", "net_left")),
    ("chassis front into the right net", (-5.25, -0.9875, -np.pi / 2), (3.0, 3.0), ("chassis", "net_right")),
    ("ball into the back net", (0.0, 0.0, 0.0), (-5.403, 0.0), ("ball", "net_back")),
    ("chassis clear, inside the gate", (-5.25, 0.0, np.pi / 2), (3.0, 3.0), ("chassis", "net_back")),
)


def test_mjx_finds_the_gate_contacts_c_mujoco_finds():
    """Per case, MJX's collision of the pair against C MuJoCo's (mj_forward) at the same pose: the same depth and
    normal at every point, and the same points up to where along the normal each puts them (C midway into the
    overlap, MJX on one surface) and MJX's repeats of a point (box-box fills 4 slots where C finds 2)."""
    import mujoco
    from mujoco import mjx

    env = envs_mjx.make("kick_ball")
    m = env.mj_model
    names = [m.geom(i).name for i in range(m.ngeom)]

    def collide(qpos):
        d = mjx.kinematics(env.mjx_model, mjx.make_data(env.mjx_model).replace(qpos=qpos))
        d = mjx.collision(env.mjx_model, d)
        c = getattr(d, "_impl", d).contact  # mjx 3.17 keeps the contacts there
        return c.dist, c.geom, c.pos, c.frame[:, 0]

    qpos = np.repeat(np.asarray(env.mjx_model.qpos0, np.float32)[None], len(NET_CASES), 0)
    for i, (_, pose, ball, _) in enumerate(NET_CASES):
        qpos[i, :3], qpos[i, 3:5] = pose, ball
    dist, geom, pos, normal = map(np.asarray, jax.jit(jax.vmap(collide))(jnp.asarray(qpos)))
    for i, (case, _, _, pair) in enumerate(NET_CASES):
        d = mujoco.MjData(m)
        d.qpos[:] = qpos[i]
        mujoco.mj_forward(m, d)
        ref = [(c.dist, c.pos.copy(), c.frame[:3].copy()) for c in d.contact[: d.ncon]
               if {names[c.geom1], names[c.geom2]} == set(pair)]
        ours = [(dist[i, j], pos[i, j], normal[i, j]) for j in range(dist.shape[1])
                if {names[geom[i, j, 0]], names[geom[i, j, 1]]} == set(pair) and dist[i, j] < 0]
        if "clear" in case:
            assert not ref and not ours, case
            continue
        assert ref and len(ours) >= len(ref), (case, len(ref), len(ours))
        for depth, p, n in ours:
            # the nearest of C's points, once the normal component (where along it) is taken out
            tangential = [np.linalg.norm((p - q) - np.dot(p - q, rn) * rn) for _, q, rn in ref]
            k = int(np.argmin(tangential))
            assert tangential[k] < 1e-3, (case, p, ref[k][1])
            assert abs(depth - ref[k][0]) < 1e-5 and np.allclose(n, ref[k][2], atol=1e-5), (case, depth, ref[k])
            assert abs(np.dot(p - ref[k][1], ref[k][2])) <= abs(ref[k][0]) + 1e-5, case
        assert all(abs(r[0] + 0.03) < 1e-3 for r in ref), (case, [r[0] for r in ref])  # the poses' 3 cm
        # every point C found, MJX found
        assert all(min(np.linalg.norm((q - p) - np.dot(q - p, rn) * rn) for _, p, _ in ours) < 1e-3
                   for _, q, rn in ref), case


def _ball_after_one_second(model, speed_x: float, spin_y: float) -> np.ndarray:
    """KickBall's qvel after 1 s of C MuJoCo from rest, but for the ball, set far from everything moving along x
    at `speed_x` with `spin_y` about y (the spin that rolls it along x at spin_y * r)."""
    import mujoco

    from envs_mjx.kick_ball import BALL_RADIUS

    d = mujoco.MjData(model)
    d.qpos[3:6] = (1.0, -3.5, BALL_RADIUS)
    d.qvel[3], d.qvel[7] = speed_x, spin_y
    for _ in range(int(round(1.0 / model.opt.timestep))):
        mujoco.mj_step(model, d)
    return d.qvel.copy()


def test_a_rolling_ball_rolls_on():
    """A ball rolling at 2 m/s, far from everything, for 1 s of the task's physics (C MuJoCo on the model the env
    runs, no jit) keeps its speed: the original's floor contact has sliding friction only, and nothing drags it."""
    from envs_mjx.kick_ball import BALL_RADIUS

    env = envs_mjx.make("kick_ball")
    assert np.all(np.asarray(env.mjx_model.dof_damping)[3:9] == 0)  # the MJX model the env steps
    qvel = _ball_after_one_second(env.mj_model, 2.0, 2.0 / BALL_RADIUS)  # and the spin that rolls it along x
    assert abs(float(np.linalg.norm(qvel[3:5])) - 2.0) < 0.02, qvel


def test_ball_inertia_sets_the_speed_a_kicked_ball_rolls_on_at():
    """A ball set sliding at 2 m/s with no spin, for 1 s of the task's physics (C MuJoCo on the model the env runs):
    floor friction turns the slide into rolling at v / (1 + I / (m r^2)), 5/7 of it for a solid sphere
    (ball_inertia=0), 3/7 for the SDF's 0.003226667 (4/3 m r^2), the default."""
    from envs_mjx.kick_ball import BALL_RADIUS

    assert envs_mjx.make("kick_ball").config.ball_inertia == pytest.approx(0.003226667)
    for inertia, ratio in ((0.0, 5 / 7), (0.003226667, 3 / 7)):
        env = envs_mjx.make("kick_ball", ball_inertia=inertia)
        m = env.mj_model
        ball = m.body("ball").id
        if inertia:
            assert np.allclose(np.asarray(env.mjx_model.body_inertia)[ball], inertia)  # the MJX model the env steps
            # ... with the constants derived from it, C's and MJX's alike (contact softness scales with these)
            np.testing.assert_allclose(np.asarray(env.mjx_model.dof_invweight0), m.dof_invweight0, rtol=1e-6)
            assert m.dof_invweight0[6] < 0.5 / (0.4 * m.body_mass[ball] * BALL_RADIUS ** 2)
        else:
            np.testing.assert_allclose(m.body_inertia[ball], 0.4 * m.body_mass[ball] * BALL_RADIUS ** 2, rtol=1e-6)
        qvel = _ball_after_one_second(m, 2.0, 0.0)
        speed, spin = float(np.linalg.norm(qvel[3:5])), float(qvel[7])
        assert abs(speed - 2.0 * ratio) < 0.03, (inertia, speed)
        assert abs(spin * BALL_RADIUS - speed) < 0.03, (inertia, speed, spin)  # rolling, no longer sliding
    with pytest.raises(ValueError, match=r"ball_inertia must be a finite moment of inertia >= 0 .* got -0.1"):
        envs_mjx.make("kick_ball", ball_inertia=-0.1)


# Pusher's pair compiles its own loop with the puck's contacts: 1.8 minutes of a CI run (2 cores, beside the rest of
# the suite), so it is a long run. In the suite Reacher's pair checks the scan (envs_mjx/fixed_solver.py, the same
# for both arms) against MJX's loop, and, where the original models are at hand, tests/test_fidelity_arms.py checks
# Pusher's physics through the scan against the original's.
@pytest.mark.parametrize("name", ["reacher", pytest.param("pusher", marks=pytest.mark.slow)])
def test_the_fixed_loop_gives_mjx_own_physics(name):
    # The arms' default is the scan (envs_mjx/arm.py), so that their every other test steps it; the puck's contacts
    # give Pusher's solver work. The diff-drive tasks keep MJX's own loop by default (the scan measured no faster
    # there, docs/performance.md), so their fixed loop, an option, is not compiled here (2 minutes on 2 cores).
    # Pusher's default is test_envs' rollout, compiled once (tests/rollouts.py); its own loop is compiled here.
    # Reacher's pair runs under Euler: the scan replaces the solver's loop whatever the integrator
    # (envs_mjx/fixed_solver.py has no integrator in it), and MJX's own loop inside RK4's four stages took over 3
    # minutes to compile on 2 cores, Euler's pair under one.
    env = envs_mjx.make(name)
    assert env.config.fixed_solver_loop
    actions = jax.random.uniform(jax.random.PRNGKey(8), (steps_for(env), N_ENVS, env.action_size), minval=-1.0,
                                 maxval=1.0)
    integrator = "euler" if name == "reacher" else None
    fixed_run = rollout(name, jax.random.PRNGKey(7), actions, fixed_solver_loop=True, integrator=integrator)[2]
    own_run = rollout(name, jax.random.PRNGKey(7), actions, fixed_solver_loop=False, integrator=integrator)[2]
    fixed, own = np.asarray(fixed_run["qpos"]), np.asarray(own_run["qpos"])
    assert np.all(np.isfinite(fixed))
    assert np.abs(fixed[-1] - fixed[0]).max() > 0.05  # it moved
    # Bit for bit at XLA's default optimisation (two episodes of 16 envs, 201 steps). At LLVM -O0 the two programs
    # may round differently (Reacher since
    # positions-only resets: 1.5e-8 on the first step) and the arm's chaos grows that over an episode (3e-3 by
    # step 37, at a joint limit). So: the physics over the first 25 steps, and the fresh state of every reset.
    np.testing.assert_allclose(fixed[:25], own[:25], rtol=0, atol=1e-5)
    done = (np.asarray(fixed_run["done"]) > 0) & (np.asarray(own_run["done"]) > 0)
    assert done.sum() == 2 * N_ENVS  # the arms' episodes end on the clock: every env, twice
    np.testing.assert_array_equal(fixed[done], own[done])


def test_resetting_every_step_draws_the_same_episodes():
    # Two episodes of every env: the reset only where an episode ended against the reset drawn on every step. The
    # same ends and the same fresh states. Within an episode: bit for bit at XLA's default optimisation, since
    # resets compute positions only; at LLVM -O0 the two programs round apart (the velocities by 1.5e-5 by step
    # 10, the positions by 7e-7), so the episode's first steps are compared on the positions.
    # Under Euler, as the fixed-loop test's Reacher pair (which compiles the first of these two): the reset's
    # selection is the wrapper's, not the integrator's, and RK4 would compile both again.
    env = envs_mjx.make("reacher")
    actions = jax.random.uniform(jax.random.PRNGKey(1), (steps_for(env), N_ENVS, env.action_size), minval=-1.0,
                                 maxval=1.0)
    skip = rollout("reacher", jax.random.PRNGKey(2), actions, fixed_solver_loop=True, integrator="euler")[2]
    every = rollout("reacher", jax.random.PRNGKey(2), actions, fixed_solver_loop=True, integrator="euler",
                    reset_every_step=True)[2]
    done = np.asarray(skip["done"]) > 0
    assert done.sum() == 2 * N_ENVS  # two resets of each env: the selection is exercised
    np.testing.assert_array_equal(np.asarray(every["done"]) > 0, done)
    for k in ("obs", "qpos"):
        a, b = np.asarray(skip[k]), np.asarray(every[k])
        np.testing.assert_allclose(a[done], b[done], rtol=0, atol=1e-6)  # the states each reset drew
    np.testing.assert_allclose(np.asarray(skip["qpos"])[:12], np.asarray(every["qpos"])[:12], rtol=0, atol=1e-5)
    # final_obs is the ended episode's last observation, not the fresh one, and the observation elsewhere
    obs, final = np.asarray(every["obs"]), np.asarray(every["final_obs"])
    np.testing.assert_array_equal(obs[~done], final[~done])
    assert not np.any(np.all(np.isclose(obs[done], final[done]), axis=-1))


def test_point_mass_is_a_real_task_that_a_controller_solves():
    """The machinery tests' cheap task (envs_mjx.DEV_NAMES), not one of the paper's: real MJX physics whose
    observation (position, velocity, goal) lets a PD controller reach every goal, and standing still does not."""
    assert "point_mass" in envs_mjx.DEV_NAMES and "point_mass" not in envs_mjx.NAMES
    env = envs_mjx.make("point_mass")
    assert (env.observation_size, env.action_size, env.episode_length) == (6, 2, 50)
    reset, step = jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))

    def final(policy):
        s = reset(jax.random.split(jax.random.PRNGKey(0), 16))
        for _ in range(env.episode_length):
            s = step(s, policy(s.obs))
        return s

    driven = final(lambda o: jnp.clip(5.0 * (o[:, 4:6] - o[:, 0:2]) - o[:, 2:4], -1.0, 1.0))
    still = final(lambda o: jnp.zeros((o.shape[0], 2)))
    assert float(driven.metrics["success"].mean()) == 1.0 and float(driven.metrics["distance"].max()) < 0.02
    assert float(still.metrics["success"].mean()) <= 1 / 16 and float(still.metrics["distance"].mean()) > 0.3
    np.testing.assert_array_equal(np.asarray(still.obs[:, :4]), 0.0)  # nothing moves it but its motors


@pytest.mark.parametrize("name", ["pusher", "goal_task"])
def test_a_reset_computes_positions_only_and_the_first_step_is_that_of_a_full_forward(name):
    """A reset runs kinematics and com_pos, not the whole mjx.forward (envs_mjx/base.py `_positions`): the step
    recomputes the rest from qpos, qvel and ctrl, so a step from it and one from the fully forwarded state are the
    same, every field of the physics bit for bit. Pusher: the puck's contacts; GoalTask: the walls' and the
    distractors', and MJX's own solver loop."""
    env = envs_mjx.make(name)
    # Committed to the device as forward's output is (it reads the committed model), so that one compiled step
    # serves both states: jit keys its programs on commitment too, and a second compile of the step is 10-25 s.
    s = jax.device_put(jax.jit(env.reset)(jax.random.PRNGKey(3)), jax.devices()[0])
    full = s.replace(pipeline_state=jax.jit(mjx.forward)(env.mjx_model, s.pipeline_state))
    np.testing.assert_array_equal(s.obs, env._observe(full.pipeline_state, s.info))
    # what the reset leaves out is not nothing: some field that forward fills differs
    left_out = [not np.array_equal(a, b) for a, b in zip(jax.tree_util.tree_leaves(s.pipeline_state),
                                                         jax.tree_util.tree_leaves(full.pipeline_state), strict=True)]
    assert any(left_out)
    action = jax.random.uniform(jax.random.PRNGKey(4), (env.action_size,), minval=-1.0, maxval=1.0)
    step = jax.jit(env.step)
    ours, theirs = step(s, action), step(full, action)
    assert step._cache_size() == 1
    assert np.abs(np.asarray(ours.pipeline_state.qvel)).max() > 1e-3  # it moved
    for a, b in zip(jax.tree_util.tree_leaves(ours), jax.tree_util.tree_leaves(theirs), strict=True):
        np.testing.assert_array_equal(a, b)
