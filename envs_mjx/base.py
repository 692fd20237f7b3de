"""The Env/State contract every task keeps, and what the four tasks share.

The contract is brax's (`brax.envs.base.Env` and `State`), so that brax's own wrappers and trainers accept these
envs unchanged: `reset(rng) -> State`, `step(state, action) -> State`, pure and jittable. `State.done` is the
task's *termination* only (success or failure); the time limit belongs to the wrapper (`envs_mjx.wrappers`),
which keeps truncation apart.

A task subclass provides the model (`xml_name`), `_reset_task` (initial qpos/qvel/mocap and task info) and
`_task_step` (observation, reward terms, termination, success); this class owns the physics loop, action
sanitising and the NaN guard.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
from collections.abc import Mapping
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import mujoco
from brax.envs.base import Env, State
from mujoco import mjx

from envs_mjx.fixed_solver import fixed_iterations

ASSETS = os.path.join(os.path.dirname(__file__), "assets")

INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


@dataclasses.dataclass(frozen=True)
class TaskConfig:
    """Fields every task has. Each task's config subclasses this and sets its own (paper) defaults.

    The physics fields are the speed settings; `ORIGINAL_PHYSICS` on each env class holds the original
    solver settings that the agreement benchmark compares against.
    """

    episode_length: int = 100
    timestep: float = 0.01
    n_substeps: int = 2
    integrator: str = "euler"
    iterations: int = 2
    ls_iterations: int = 4
    eulerdamp: bool = False
    # The solver's `iterations` as a scan instead of mjx's while loop (envs_mjx/fixed_solver.py): the same result
    # and no host sync per solver iteration on a GPU, but every iteration runs even when all envs have converged.
    # On for the arms (envs_mjx/arm.py says why). Off here: the diff-drive tasks ran 1.003x and 1.006x with it at
    # 16384 envs on an H100, and slower with it on 2 CPU cores and at 96 envs (docs/performance.md). A run's
    # checkpoint does not hold it
    # against a resume (hidio_jax/checkpoint.py identity): it changes how a step is computed, not what.
    fixed_solver_loop: bool = False

    def validate(self) -> None:
        if self.episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {self.episode_length}")
        if self.n_substeps < 1:
            raise ValueError(f"n_substeps must be >= 1, got {self.n_substeps}")
        if not self.timestep > 0:
            raise ValueError(f"timestep must be > 0, got {self.timestep}")
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"unknown integrator {self.integrator!r}; valid: {sorted(INTEGRATORS)}")

    @property
    def control_dt(self) -> float:
        return self.timestep * self.n_substeps


def replace_config(config: TaskConfig, overrides: Mapping[str, Any]) -> TaskConfig:
    """`dataclasses.replace` that names the valid fields when an override is unknown."""
    valid = {f.name for f in dataclasses.fields(config)}
    unknown = sorted(set(overrides) - valid)
    if unknown:
        raise ValueError(f"unknown override(s) {unknown} for {type(config).__name__}; valid: {sorted(valid)}")
    out = dataclasses.replace(config, **overrides)
    out.validate()
    return out


def load_model(xml_name: str, config: TaskConfig) -> mujoco.MjModel:
    """The task's MJCF with the config's physics settings applied (the XML's own option block is a default)."""
    model = mujoco.MjModel.from_xml_path(os.path.join(ASSETS, xml_name))
    model.opt.timestep = config.timestep
    model.opt.integrator = INTEGRATORS[config.integrator]
    model.opt.iterations = config.iterations
    model.opt.ls_iterations = config.ls_iterations
    if config.eulerdamp:
        model.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
    else:
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
    return model


def _positions(model: mjx.Model, data: mjx.Data) -> mjx.Data:
    """The part of `mjx.forward` a reset state needs: where every body, site and geom is (kinematics) and the
    frames of the dofs (com_pos: Jacobians, for the scripted controllers). This is what an observation, a
    controller or a renderer reads. The rest of forward (collisions, constraints, the solver, the dynamics) would be
    thrown away: the next step's own forward computes it again from qpos, qvel and ctrl, so the first step comes out
    the same (tests/test_envs.py). A reset drawn this way costs a quarter as much (Reacher, 256 envs, 2 CPU cores:
    0.70 ms against 2.99 ms for the full forward; a step is 7.3 ms), so drawing every env's reset on every step
    (`loop.reset_every_step`, no conditional in the step) costs little."""
    return mjx.com_pos(model, mjx.kinematics(model, data))


def sanitize_action(action: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Clip to [-1, 1]; a non-finite entry becomes 0 so that it never reaches the physics. Returns (action, bad)."""
    finite = jnp.isfinite(action)
    bad = jnp.any(~finite).astype(jnp.float32)
    return jnp.clip(jnp.where(finite, action, 0.0), -1.0, 1.0), bad


class MjxEnv(Env):
    """An MJX task behind brax's Env contract. Subclasses set `xml_name`, `config_cls`, `ORIGINAL_PHYSICS`."""

    xml_name: ClassVar[str]
    config_cls: ClassVar[type[TaskConfig]]
    # The original model's solver settings, used by the physics-agreement benchmark and test.
    ORIGINAL_PHYSICS: ClassVar[dict[str, Any]] = {}
    # Metric names a task adds; reset fills them with zeros so that reset and step states have one structure.
    task_metrics: ClassVar[tuple[str, ...]] = ()

    def __init__(self, config: TaskConfig | None = None):
        self.config = config if config is not None else self.config_cls()
        self.config.validate()
        self.mj_model = self.build_model(self.config)
        # On this process's own first device: with several processes (jax.distributed) the default, device 0 of
        # the cluster, may be another host's.
        device = jax.local_devices()[0]
        self.mjx_model = mjx.put_model(self.mj_model, impl="jax", device=device)
        self._init_data = mjx.make_data(self.mjx_model, device=device)
        # Jitted once per instance. A program that resets or steps this env (a training chunk, an evaluation, a
        # rollout) then holds a call to these, and jax reuses their traces (and their vmaps, per batch size)
        # instead of tracing MJX's physics again for every program (a small batched run on 2 CPU cores: 30% less
        # CPU time). The call is inlined when compiled: a GoalTask rollout gives the same states, bit for bit,
        # in the same time.
        self._jit_reset = jax.jit(self._reset)
        self._jit_step = jax.jit(self._step)

    def build_model(self, config: TaskConfig) -> mujoco.MjModel:
        """The C model this task runs under `config`: its MJCF with the physics settings applied; a task may edit
        it further from its own fields. The physics checks build their C references through here."""
        return load_model(self.xml_name, config)

    @property
    def metric_names(self) -> tuple[str, ...]:
        """The keys of a state's metrics: every task's three, then the task's own."""
        return ("success", "nonfinite_action", "nonfinite_physics", *self.task_metrics)

    # --- brax contract -------------------------------------------------------------------------------------
    @property
    def observation_size(self) -> int:
        return self._obs_size

    @property
    def action_size(self) -> int:
        return self._action_size

    @property
    def backend(self) -> str:
        return "mjx"

    @property
    def dt(self) -> float:
        return self.config.control_dt

    @property
    def episode_length(self) -> int:
        return self.config.episode_length

    @property
    def unwrapped(self) -> MjxEnv:
        return self

    _obs_size: ClassVar[int]
    _action_size: ClassVar[int]

    def reset(self, rng: jax.Array) -> State:
        return self._jit_reset(rng)

    def step(self, state: State, action: jax.Array) -> State:
        return self._jit_step(state, action)

    def _reset(self, rng: jax.Array) -> State:
        qpos, qvel, mocap_pos, info = self._reset_task(rng)
        data = _positions(self.mjx_model, self._init_data.replace(qpos=qpos, qvel=qvel, mocap_pos=mocap_pos))
        obs = self._observe(data, info)
        zero = jnp.zeros((), jnp.float32)
        metrics = {name: zero for name in self.metric_names}
        return State(data, obs, zero, zero, metrics, info)

    def _step(self, state: State, action: jax.Array) -> State:
        action, bad_action = sanitize_action(action)
        old = state.pipeline_state
        data = self._physics(old, self._state_ctrl(state, action))
        finite = jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))
        # A blown-up state is replaced by the one before it, and the episode terminates: nothing non-finite
        # leaves this function, so nothing non-finite reaches a replay buffer.
        data = jax.tree_util.tree_map(lambda new, prev: jnp.where(finite, new, prev), data, old)
        obs, reward, terminated, success, terms, info = self._task_step(state, data, action)
        obs = jnp.where(finite, obs, state.obs)
        reward = jnp.where(finite, reward, 0.0)
        done = jnp.where(finite, terminated, 1.0)
        # Keys that wrappers add to metrics (brax's EpisodeWrapper adds 'reward') are kept, as brax envs do.
        metrics = {
            **state.metrics,
            "success": success,
            "nonfinite_action": bad_action,
            "nonfinite_physics": 1.0 - finite.astype(jnp.float32),
            **terms,
        }
        metrics = {k: jnp.asarray(v, jnp.float32) for k, v in metrics.items()}
        return State(data, obs, reward.astype(jnp.float32), done.astype(jnp.float32), metrics, info)

    # --- shared machinery -------------------------------------------------------------------------------------
    def _physics(self, data: mjx.Data, ctrl: jax.Array) -> mjx.Data:
        data = data.replace(ctrl=ctrl)
        with self._solver_loop():
            return jax.lax.fori_loop(0, self.config.n_substeps, lambda _, d: mjx.step(self.mjx_model, d), data)

    def _solver_loop(self):
        if self.config.fixed_solver_loop:
            return fixed_iterations(self.config.iterations)
        return contextlib.nullcontext()

    def _ctrl(self, action: jax.Array) -> jax.Array:
        return action

    def _state_ctrl(self, state: State, action: jax.Array) -> jax.Array:
        """The control for this step; a task whose actuators carry state between steps reads it from `state`."""
        return self._ctrl(action)

    # --- the task --------------------------------------------------------------------------------------------
    def _reset_task(self, rng: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, dict]:
        raise NotImplementedError

    def _observe(self, data: mjx.Data, info: dict) -> jax.Array:
        raise NotImplementedError

    def _task_step(self, state: State, data: mjx.Data, action: jax.Array):
        """Returns (obs, reward, terminated, success, reward_terms, info), all float32 scalars but obs/info."""
        raise NotImplementedError

    # --- helpers for subclasses --------------------------------------------------------------------------------
    def body_id(self, name: str) -> int:
        return mujoco.mj_name2id(self.mj_model, mujoco.mjtObj.mjOBJ_BODY, name)

    def site_id(self, name: str) -> int:
        return mujoco.mj_name2id(self.mj_model, mujoco.mjtObj.mjOBJ_SITE, name)

    def mocap_id(self, body: str) -> int:
        return int(self.mj_model.body_mocapid[self.body_id(body)])
