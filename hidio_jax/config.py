"""Typed configs. The paper's per-env values live in one table here (`PAPER`), and nowhere else.

An `ExperimentConfig` is a frozen tree of dataclasses: `sac` (the flat SAC learner, also the HIDIO scheduler's
networks), `hidio` (the option level, used by algo 'hidio'), `hiro` (the HIRO baseline's two TD3 levels, algo
'hiro'), `hippo` (the HiPPO baseline's manager and skills, algo 'hippo') and `loop` (envs, rollout, replay, budgets).
`experiment_config(env, algo, overrides)` builds one from the table and dotted overrides such as
{"loop.num_envs": "256", "sac.batch_size": 512}; a bad key or value raises ValueError naming the valid ones.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import typing
from typing import Any

import envs_mjx

ALGOS = ("sac", "sac_actrepeat", "hidio", "hiro", "hippo")
# The baselines whose config section is theirs alone: saved only for their algo (ExperimentConfig.to_dict), so the
# other algorithms' configs and hashes are those they had before; set for another algo, refused.
OWN_SECTIONS = ("hiro", "hippo")


@dataclasses.dataclass(frozen=True)
class SACConfig:
    """One SAC learner: tanh-Gaussian actor, twin critics with Polyak targets, learned or fixed alpha."""

    hidden: tuple[int, ...] = (256, 256, 256)
    learning_rate: float = 1e-4
    batch_size: int = 2048
    gamma: float = 0.99
    tau: float = 0.001
    target_update_period: int = 1
    # None: alpha is learned towards the target entropy below; a number: alpha fixed at that value.
    fixed_alpha: float | None = None
    init_log_alpha: float = 0.0
    # Target entropy = sum over action dims of [ln(max - min) + ln(delta)] (docs/algorithm.md, "The scheduler").
    target_entropy_delta: float = 0.2
    log_std_min: float = -20.0
    log_std_max: float = 2.0
    # Every network reads the observation as (obs - mean) / std per dim, from running statistics of all collected
    # observations (hidio_jax/normalizer.py; brax's normalize_observations), carried in the policy. HIDIO: the
    # scheduler, the worker and the discriminator alike. Off: the raw observation (the reference's). On for the
    # arm tasks (TUNED below).
    normalize_observations: bool = False

    def validate(self) -> None:
        _positive(self, "learning_rate", "batch_size", "target_update_period", "target_entropy_delta")
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"sac.hidden must be non-empty positive sizes, got {self.hidden}")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"sac.gamma must be in [0, 1], got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"sac.tau must be in (0, 1], got {self.tau}")
        if self.fixed_alpha is not None and self.fixed_alpha < 0:
            raise ValueError(f"sac.fixed_alpha must be >= 0 or None, got {self.fixed_alpha}")
        if self.log_std_min >= self.log_std_max:
            raise ValueError(f"sac.log_std_min must be < log_std_max, got {self.log_std_min}, {self.log_std_max}")


@dataclasses.dataclass(frozen=True)
class LoopConfig:
    """The scanned rollout-train loop. Sizes count env steps unless named otherwise."""

    num_envs: int = 20
    rollout_length: int = 25  # agent steps per env per iteration
    updates_per_iteration: int = 100
    replay_size: int = 4_000_000  # transitions held in total; each env gets replay_size // num_envs rows
    warmup_steps: int = 10_000  # env steps of uniform random actions before the first update
    total_steps: int = 3_000_000
    action_repeat: int = 1
    iterations_per_call: int = 0  # iterations scanned per jitted call; 0: derived from log_every
    log_every: int = 50_000
    eval_every: int = 250_000  # env steps between evaluations (and one at the end); 0: none
    eval_episodes: int = 50
    checkpoint_every: int = 500_000  # env steps between checkpoints (and one at the end); 0: none
    checkpoint_keep: int = 3
    checkpoint_replay_max_mb: int = 2048  # the replay goes into checkpoints when it is at most this size
    # The checkpoint a time limit stops the run at holds the replay whatever its size: a stop is a planned resume,
    # and a resume from an empty replay is not the run it continues.
    checkpoint_replay_on_stop: bool = True
    seed: int = 0
    # Data parallel over this many devices (hidio_jax/parallel.py): each holds num_envs / devices envs, their
    # replay columns and samples batch_size / devices; gradients are averaged. 1: one device, no mesh.
    devices: int = 1
    # The replay gathers of an iteration's updates drawn at once before they run (hidio_jax/loop.py.run_updates),
    # the same samples from the same keys, in one gather per leaf instead of one per update. It holds the
    # iteration's batches in memory (Pusher, paper config: HIDIO 127 MiB, SAC 38 MiB per run). On 2 CPU cores
    # the scanned update loses 17-22% of its instructions and runs as fast or faster; GPU not yet measured.
    presample: bool = True
    # The autoreset draws every env's reset state on every step and selects the finished ones
    # (envs_mjx.AutoResetBatchEnv), instead of a conditional that skips the reset work on steps where no env
    # finished: a reset (kinematics and com_pos) on every step for no host sync. None (resets_every_step): on a
    # GPU where the task's solver loop is a scan (`fixed_solver_loop`, the arms), whose chunk then waits on the
    # host nowhere; off where MJX's solver while_loop waits anyway (GoalTask, KickBall), and on the CPU, where a
    # conditional syncs nothing and the skipped reset work counts (Reacher's SAC loop at 256 envs, 2 cores: 0.82x
    # with it). On the GPU level with the conditional (Reacher, 1024 envs: H100 SAC 0.985x, HIDIO 1.018x; H200 SAC
    # 1.007x-1.13x, HIDIO 0.97x; docs/notebook/benchmarks_history.md). The same episodes either way: a checkpoint
    # resumes under both.
    reset_every_step: bool | None = None

    def validate(self) -> None:
        _positive(self, "num_envs", "rollout_length", "replay_size", "total_steps", "action_repeat", "log_every",
                  "eval_episodes", "checkpoint_keep", "devices")
        if self.num_envs % self.devices:
            raise ValueError(f"loop.num_envs={self.num_envs} does not split over loop.devices={self.devices}: "
                             f"use a multiple of {self.devices}")
        for name in ("updates_per_iteration", "warmup_steps", "iterations_per_call", "checkpoint_every",
                     "checkpoint_replay_max_mb", "eval_every"):
            if getattr(self, name) < 0:
                raise ValueError(f"loop.{name} must be >= 0, got {getattr(self, name)}")
        if self.replay_rows < self.rollout_length:
            raise ValueError(
                f"loop.replay_size={self.replay_size} gives {self.replay_rows} rows per env for {self.num_envs} envs, "
                f"fewer than rollout_length={self.rollout_length}; raise replay_size or lower num_envs")

    @property
    def replay_rows(self) -> int:
        return self.replay_size // self.num_envs

    @property
    def env_steps_per_iteration(self) -> int:
        return self.num_envs * self.rollout_length * self.action_repeat

    @property
    def scan_iterations(self) -> int:
        if self.iterations_per_call:
            return self.iterations_per_call
        # Never more than the run needs: a short run would otherwise overshoot total_steps by a whole chunk.
        needed = -(-self.total_steps // self.env_steps_per_iteration)
        return max(1, min(self.log_every // self.env_steps_per_iteration, needed))


@dataclasses.dataclass(frozen=True)
class HIDIOConfig:
    """The option level (docs/algorithm.md). Used by algo 'hidio'."""

    option_length: int = 3  # K
    option_dim: int = 8  # D
    feature: str = "state_action"
    shortsighted: str = "hard"  # hard: no bootstrap across option boundaries; soft: eta = 1 - 1/K every step
    worker_hidden: tuple[int, ...] = (128, 128)
    worker_embed: int = 128
    worker_alpha: float = 0.01
    discriminator_hidden: tuple[int, ...] = (64, 64)
    scheduler_target_entropy_delta: float = 0.2
    scheduler_warmup: int = 0  # option transitions in replay before the scheduler trains (reference: 50k)
    # Options drawn uniformly from [-1, 1]^D instead of by the scheduler while training, the whole run (the worker
    # and the discriminator learn alone: the option-discovery check in the tests, KickBall's options-as-exploration
    # run). The paper's pre-training baseline, which then trains the scheduler, is pretrain_steps below.
    uniform_options: bool = False
    # > 0: the paper's pre-training baseline (section 4.3). For the first pretrain_steps env steps the worker and
    # the discriminator learn alone on uniform options while the scheduler waits; from then on they, and the
    # observation statistics, stay fixed and only the scheduler learns. The paper's fractions rho of the budget
    # (1/16, 1/8, 1/4) are rho * loop.total_steps. A value in the run's state: runs differing in it batch together.
    pretrain_steps: int = 0

    def validate(self) -> None:
        if self.option_length < 1:
            raise ValueError(f"hidio.option_length (K) must be >= 1, got {self.option_length}")
        if self.option_dim < 1:
            raise ValueError(f"hidio.option_dim (D) must be >= 1, got {self.option_dim}")
        from hidio_jax import features

        features.check(self.feature)
        if self.shortsighted not in ("hard", "soft"):
            raise ValueError(f"hidio.shortsighted must be one of ['hard', 'soft'], got {self.shortsighted!r}")
        _positive(self, "worker_embed")
        if self.pretrain_steps < 0:
            raise ValueError(f"hidio.pretrain_steps must be >= 0 (0: joint training), got {self.pretrain_steps}")
        if self.pretrain_steps and self.uniform_options:
            raise ValueError(f"hidio.pretrain_steps={self.pretrain_steps} with hidio.uniform_options=true: the "
                             "scheduler would never act; use one of them")


# HIRO's goal space per task: the observation dims its relative goals move (docs/baselines.md), the paper's
# "obs_space - goal" (appendix, HIRO): every dim but the task's goal where the observation holds one that the agent
# cannot move. From each env's `_observe` (envs_mjx/*.py):
# - point_mass [qpos 2, qvel 2, goal xy 2]: the goal 4:6 out.
# - reacher [joint angles 7, goal 3, joint velocities 7]: the goal 7:10 out.
# - pusher [joint angles 7, joint velocities 7, tips 3, puck 3]: the goal is fixed and not observed, so all 20.
# The diff-drive tasks' observations keep SocialRobot's layout, whose padding dims are always zero; those are left
# out too (a goal on a dim nothing moves is unreachable, and its term only damps the L2 reward's reachable part),
# and so is the wrapped yaw, whose jump of 2 pi at +-pi the goal transition's plain difference would carry.
# - goal_task [robot velocity xy, 0, angular velocity 0, 0, yaw rate, goal and distractors relative to the robot
#   2 x 6]: 0, 1, 5 and 6:18, the egocentric goal included (it moves with the robot).
# - kick_ball [ball xyz, ball velocity xyz, gate xyz, gate velocity 0 x 3, robot xy, 0, heading 0, 0, yaw, velocity
#   xy, 0, angular velocity 0, 0, yaw rate, sin and cos of the wheel angles 2 + 2, wheel speeds 2]: the ball's and
#   the robot's planar position and velocity, the yaw rate and the wheels (0, 1, 3, 4, 12, 13, 18, 19, 23, 24:30).
#   Out: the gate (the paper: "the goal position is given but will not change"), the padding, the yaw, and the
#   ball's height and vertical velocity, at rest on the ground.
HIRO_GOAL_DIMS: dict[str, tuple[int, ...]] = {
    "point_mass": (0, 1, 2, 3),
    "reacher": (*range(0, 7), *range(10, 17)),
    "pusher": tuple(range(20)),
    "goal_task": (0, 1, 5, *range(6, 18)),
    "kick_ball": (0, 1, 3, 4, 12, 13, 18, 19, 23, *range(24, 30)),
}


def hiro_goal_dims(env: str, dims: tuple[int, ...] = ()) -> tuple[int, ...]:
    """The observation dims of HIRO's goals on `env`: `dims` (hiro.goal_dims) where given, checked against the
    task's observation size, else the task's entry of HIRO_GOAL_DIMS."""
    name = envs_mjx.canonical_name(env)
    size = envs_mjx.REGISTRY[name]._obs_size
    if dims:
        bad = [d for d in dims if not 0 <= d < size]
        if bad or len(set(dims)) != len(dims):
            raise ValueError(f"hiro.goal_dims={tuple(dims)} for {name}: each must be a distinct index of its "
                             f"{size}-dim observation, in [0, {size - 1}]" + (f"; got {bad}" if bad else ""))
        return tuple(dims)
    if name not in HIRO_GOAL_DIMS:
        raise ValueError(f"no HIRO goal dims for task {name!r}; known: {sorted(HIRO_GOAL_DIMS)} "
                         "(or set hiro.goal_dims)")
    return HIRO_GOAL_DIMS[name]


@dataclasses.dataclass(frozen=True)
class HIROConfig:
    """The HIRO baseline (Nachum et al. 2018; docs/baselines.md): a high-level TD3 that every `steps_per_goal`
    env steps sets a relative goal in [-goal_range, goal_range]^d over the goal dims, a low-level TD3 that reaches
    it. The defaults are the original code's (tensorflow/models research/efficient-hrl, configs/train_uvf.gin,
    base_uvf.gin) where the HIDIO paper's appendix says nothing; the paper's per-task values are PAPER_ALGO's."""

    steps_per_goal: int = 3  # c (the paper's 3; the original's 10)
    goal_range: float = 2.0  # goals in [-goal_range, goal_range] per goal dim (the paper's)
    goal_dims: tuple[int, ...] = ()  # the observation dims of the goal space; (): the task's (HIRO_GOAL_DIMS)
    # Exploration noise, Gaussian, as a fraction of each level's half range (1 for actions, goal_range for goals).
    noise: float = 0.1
    target_noise: float = 0.2  # TD3's target policy smoothing: std and clip, fractions of the half range
    target_noise_clip: float = 0.5
    policy_delay: int = 2  # the actors step on every policy_delay-th update of their level
    target_update_period: int = 2  # the targets move by tau on every target_update_period-th update
    tau: float = 0.005
    actor_learning_rate: float = 1e-4
    critic_learning_rate: float = 1e-3
    batch_size: int = 100  # per level
    hidden: tuple[int, ...] = (300, 300)  # actors' and critics' hidden layers, both levels
    gamma: float = 0.99  # the low level's, per env step
    high_gamma: float = 0.99  # the high level's, per goal (c env steps), as the original's meta_gamma
    high_reward_scale: float = 1.0  # the high level's reward: this times the sum of the c env rewards
    # Off-policy correction: each sampled goal relabelled with the most likely of this many candidates (the goal
    # given, s_{t+c} - s_t, and draws around it with std relabel_std * goal_range); 1: no relabelling.
    relabel_candidates: int = 10
    relabel_std: float = 0.5

    def validate(self) -> None:
        for name in ("steps_per_goal", "policy_delay", "target_update_period", "relabel_candidates"):
            if getattr(self, name) < 1:
                raise ValueError(f"hiro.{name} must be >= 1, got {getattr(self, name)}")
        _positive(self, "goal_range", "actor_learning_rate", "critic_learning_rate", "batch_size")
        for name in ("noise", "target_noise", "target_noise_clip", "relabel_std"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"hiro.{name} must be a finite number >= 0, got {getattr(self, name)}")
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"hiro.hidden must be non-empty positive sizes, got {self.hidden}")
        for name in ("gamma", "high_gamma"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"hiro.{name} must be in [0, 1], got {getattr(self, name)}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"hiro.tau must be in (0, 1], got {self.tau}")
        if not math.isfinite(self.high_reward_scale):
            raise ValueError(f"hiro.high_reward_scale must be finite, got {self.high_reward_scale}")


@dataclasses.dataclass(frozen=True)
class HIPPOConfig:
    """The HiPPO baseline (Li et al. 2020; docs/baselines.md): a categorical manager picks one of `latent_dim`
    skills for a time commitment p drawn uniformly from `time_commitment` = (p_min, p_max), a Gaussian skill
    policy acts on (s, z), both trained on-policy by one clipped objective. The defaults are the original code's
    (the HIDIO authors' fork of the HiPPO code, jesbu1/rllab-finetuning: sandbox/finetuning/algos/hippo2.py,
    policies/concurrent_policy_random_time2.py, runs/pg_test.py) where the HIDIO paper's appendix says nothing; the
    paper's per-task values are PAPER_ALGO's. One `update` is one epoch over the rollout (loop.updates_per_iteration
    = epochs, which experiment_config sets)."""

    latent_dim: int = 10  # the number of skills (one-hot z)
    time_commitment: tuple[int, ...] = (3, 7)  # (p_min, p_max): each skill's p uniform on p_min..p_max
    clip: float = 0.1  # PPO's epsilon, both levels
    learning_rate: float = 3e-4
    # Passes over each rollout (the original's train_pi_iters, "policy training steps per epoch" in the paper's
    # appendix), each of `minibatches` Adam steps; 1 minibatch: full-batch steps, the original's.
    epochs: int = 25
    minibatches: int = 1
    gamma: float = 0.99
    gae_lambda: float = 1.0  # rllab's default: Monte Carlo returns less the baseline
    entropy_coef: float = 0.0  # the original has no entropy bonus
    value_coef: float = 1.0  # the baselines' squared error, in the same Adam step (the original fits them apart)
    max_grad_norm: float = 0.0  # 0: no clipping (the original's)
    init_std: float = 1.0  # the skills' state-independent std at init (the original's)
    hidden: tuple[int, ...] = (64, 64)  # the skill policy's tanh layers
    manager_hidden: tuple[int, ...] = (32, 32)  # the manager's ("skill selection network")
    value_hidden: tuple[int, ...] = (32, 32)  # both baselines' (rllab's GaussianMLPBaseline default)

    def validate(self) -> None:
        if self.latent_dim < 1:
            raise ValueError(f"hippo.latent_dim must be >= 1 (the number of skills), got {self.latent_dim}")
        tc = tuple(self.time_commitment)
        if len(tc) != 2 or not 1 <= tc[0] <= tc[1]:
            raise ValueError(f"hippo.time_commitment must be (p_min, p_max) with 1 <= p_min <= p_max, e.g. (3, 7); "
                             f"got {tc}")
        if not (math.isfinite(self.clip) and self.clip > 0):
            raise ValueError(f"hippo.clip (PPO's epsilon) must be a finite number > 0, e.g. 0.1; got {self.clip}")
        _positive(self, "learning_rate", "init_std")
        for name in ("epochs", "minibatches"):
            if getattr(self, name) < 1:
                raise ValueError(f"hippo.{name} must be >= 1, got {getattr(self, name)}")
        for name in ("gamma", "gae_lambda"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"hippo.{name} must be in [0, 1], got {getattr(self, name)}")
        for name in ("entropy_coef", "value_coef", "max_grad_norm"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"hippo.{name} must be a finite number >= 0, got {getattr(self, name)}")
        for name in ("hidden", "manager_hidden", "value_hidden"):
            if not getattr(self, name) or min(getattr(self, name)) < 1:
                raise ValueError(f"hippo.{name} must be non-empty positive sizes, got {getattr(self, name)}")

    @property
    def mean_period(self) -> float:
        return (self.time_commitment[0] + self.time_commitment[1]) / 2.0


def hippo_loop(cfg: ExperimentConfig) -> dict[str, Any]:
    """The loop settings HiPPO's on-policy learning implies (dotted keys): no warm-up, a replay of exactly one
    rollout (each insert overwrites it whole), one update per epoch."""
    return {"loop.warmup_steps": 0, "loop.replay_size": cfg.loop.num_envs * cfg.loop.rollout_length,
            "loop.updates_per_iteration": cfg.hippo.epochs}


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
    env: str
    algo: str
    sac: SACConfig = SACConfig()
    loop: LoopConfig = LoopConfig()
    hidio: HIDIOConfig = HIDIOConfig()
    hiro: HIROConfig = HIROConfig()
    hippo: HIPPOConfig = HIPPOConfig()
    # Task config overrides passed to envs_mjx.make, as sorted (name, value) pairs (hashable, JSON-able).
    env_overrides: tuple[tuple[str, Any], ...] = ()

    def validate(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"unknown algo {self.algo!r}; valid: {list(ALGOS)}")
        envs_mjx.canonical_name(self.env)
        self.sac.validate()
        self.loop.validate()
        self.hidio.validate()
        self.hiro.validate()
        self.hippo.validate()
        if self.sac.batch_size % self.loop.devices:
            raise ValueError(f"sac.batch_size={self.sac.batch_size} does not split over loop.devices="
                             f"{self.loop.devices}: use a multiple of {self.loop.devices}")
        if self.algo == "hiro":
            hiro_goal_dims(self.env, self.hiro.goal_dims)
            if self.hiro.batch_size % self.loop.devices:
                raise ValueError(f"hiro.batch_size={self.hiro.batch_size} does not split over loop.devices="
                                 f"{self.loop.devices}: use a multiple of {self.loop.devices}")
        if self.algo == "hippo":
            self._validate_hippo()
        if self.algo == "hidio" and self.hidio.pretrain_steps >= self.loop.total_steps:
            raise ValueError(f"hidio.pretrain_steps={self.hidio.pretrain_steps} is not below loop.total_steps="
                             f"{self.loop.total_steps}: the scheduler would never train (hidio.uniform_options=true "
                             "trains the worker alone)")

    def _validate_hippo(self) -> None:
        """HiPPO learns on-policy from the last rollout alone: the loop must hold exactly that (hippo_loop)."""
        want = hippo_loop(self)
        have = {"loop.warmup_steps": self.loop.warmup_steps, "loop.replay_size": self.loop.replay_size,
                "loop.updates_per_iteration": self.loop.updates_per_iteration}
        bad = [f"{k}={have[k]} (needs {v})" for k, v in want.items() if have[k] != v]
        if bad:
            raise ValueError("algo hippo learns on-policy from one rollout: " + ", ".join(bad) + "; leave these "
                             "unset (experiment_config derives them from loop.num_envs, loop.rollout_length and "
                             "hippo.epochs)")
        per_device = self.loop.num_envs // self.loop.devices * self.loop.rollout_length
        if per_device % self.hippo.minibatches:
            raise ValueError(f"hippo.minibatches={self.hippo.minibatches} does not divide a rollout's {per_device} "
                             f"transitions per device ({self.loop.num_envs} envs / {self.loop.devices} devices x "
                             f"{self.loop.rollout_length} steps)")

    @property
    def replay_ratio(self) -> float:
        """Sampled transitions per collected transition (agent steps), per learner."""
        collected = self.loop.num_envs * self.loop.rollout_length
        return self.loop.updates_per_iteration * self.update_batch / collected

    @property
    def update_batch(self) -> int:
        """Transitions one update reads: HIRO's batch (per level), HiPPO's whole rollout (an epoch), SAC's and
        HIDIO's batch."""
        rollout = self.loop.num_envs * self.loop.rollout_length
        return {"hiro": self.hiro.batch_size, "hippo": rollout}.get(self.algo, self.sac.batch_size)

    def to_dict(self) -> dict:
        """The fields, and as "env_config" the whole task config they build (envs_mjx's defaults under
        env_overrides): a saved run records the physics it ran with, not only what it changed. The `hiro` and
        `hippo` sections only for their algos: the configs of the other algos (their hashes, the saves made before
        them) stay as they were."""
        d = dataclasses.asdict(self)
        for name in OWN_SECTIONS:
            if self.algo != name:
                del d[name]
        return {**d, "env_config": env_config(self.env, dict(self.env_overrides))}

    def hash(self) -> str:
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()[:16]


# What a run saved before saves recorded the whole task config ran with but did not record: those held only
# env_overrides, over the task defaults of their day. The diff-drive tasks' physics step has since gone from 25 ms
# x 4 to 12.5 ms x 8.
ENV_DEFAULTS_BEFORE_RECORDING: dict[str, dict[str, Any]] = {
    "goal_task": {"timestep": 0.025, "n_substeps": 4},
    "kick_ball": {"timestep": 0.025, "n_substeps": 4},
}


def env_config(env: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """The task's whole config as a JSON-able dict: its defaults with `overrides` (validated)."""
    from envs_mjx.base import replace_config

    return json.loads(json.dumps(dataclasses.asdict(replace_config(envs_mjx.config_class(env)(), overrides))))


# Task fields since taken out of the library (experiment-only; an experiment wraps the env), with the value at which
# each left the task as it is today. A save holding one at that value ran today's task; at another, a variant that
# the library no longer builds, which stays in the saved config and is refused as an unknown field.
REMOVED_TASK_FIELDS: dict[str, Any] = {"timeout_reward": None}  # every task's
REMOVED_ENV_FIELDS: dict[str, dict[str, Any]] = {
    "kick_ball": {"observation": "world", "shaping": 0.0, "ball_damping": 0.0, "failure_margin": 0.0,
                  "num_distractors": 3},
}


def without_noops(fields: dict[str, Any], noops: dict[str, Any]) -> dict[str, Any]:
    """`fields` less the removed ones (the keys of `noops`) that hold the value at which they changed nothing."""
    return {k: v for k, v in fields.items() if not (k in noops and v == noops[k])}


def _without_removed(name: str, fields: dict[str, Any]) -> dict[str, Any]:
    return without_noops(fields, {**REMOVED_TASK_FIELDS, **REMOVED_ENV_FIELDS.get(name, {})})


def _saved_overrides(d: dict) -> dict[str, Any]:
    """A saved config's env_overrides, less removed task fields at their no-op values."""
    return _without_removed(envs_mjx.canonical_name(d["env"]), {k: v for k, v in d.get("env_overrides") or ()})


def saved_env_config(d: dict) -> dict[str, Any]:
    """The whole task config that a saved config (`to_dict`'s: config.json, a checkpoint's meta) ran with;
    fields added to the task since it was saved at their defaults, fields removed since at their no-op left out."""
    name = envs_mjx.canonical_name(d["env"])
    if "env_config" in d:
        return {**env_config(name, {}), **_without_removed(name, d["env_config"])}
    return env_config(name, {**ENV_DEFAULTS_BEFORE_RECORDING.get(name, {}), **_saved_overrides(d)})


# The authors' per-env settings (docs/algorithm.md, "The authors' settings"). Keys are dotted config paths. Pusher
# and Reacher share one column of the table, GoalTask and KickBall another but for KickBall's longer episode
# (gamma = 1 - 1/T).
_ARM = {
    "loop.num_envs": 20, "loop.rollout_length": 25, "loop.updates_per_iteration": 100,
    "loop.replay_size": 200_000 * 20, "loop.warmup_steps": 10_000, "loop.total_steps": 3_000_000,
    "loop.eval_episodes": 50, "sac.learning_rate": 1e-4, "sac.batch_size": 2048, "sac.gamma": 0.99,
    "sac.tau": 0.001, "sac.target_update_period": 1, "hidio.option_dim": 8, "hidio.discriminator_hidden": (64, 64),
}
_DIFF_DRIVE = {
    "loop.num_envs": 10, "loop.rollout_length": 100, "loop.updates_per_iteration": 100,
    "loop.replay_size": 20_000 * 10, "loop.warmup_steps": 10_000, "loop.total_steps": 5_000_000,
    "loop.eval_episodes": 100, "sac.learning_rate": 5e-4, "sac.batch_size": 1024, "sac.gamma": 0.99,
    "sac.tau": 0.05, "sac.target_update_period": 100, "hidio.option_dim": 4, "hidio.discriminator_hidden": (32, 32),
}
PAPER: dict[str, dict[str, Any]] = {
    "pusher": _ARM,
    "reacher": _ARM,
    "goal_task": _DIFF_DRIVE,
    "kick_ball": {**_DIFF_DRIVE, "sac.gamma": 0.995},
}
# The paper's runs at the scale of one GPU (experiments/reproduce uses these under any --set): with 20 or 10 envs a
# GPU waits on 100 sequential env steps per iteration, so more envs collect each iteration and the replay ratio falls
# from the reference's (Pusher/Reacher 100 x 2048 / (20 x 25) = 410; GoalTask/KickBall 100 x 1024 / (10 x 100) =
# 102) to 32 everywhere. At this scale HIDIO solved Pusher (100% at 3M env steps, one H100). The replay keeps the
# paper's total size, so it holds as many of the latest transitions as the reference's.
# GoalTask and KickBall collect their 3,200 transitions per iteration as 128 envs x 25 steps (the reference's arm
# rollout), not 32 x 100: the same transitions and updates per iteration, so the same replay ratio and learner
# schedule, in a quarter of the sequential physics steps. At the 12.5 ms step MJX is latency-bound at these batches
# (0.75 ms per physics step at 96 envs on an H200): by two GoalTask SAC runs on different days (25 ms and 12.5 ms
# steps, H100), 32 x 100 spent about 80% of its GPU time on physics, and HIDIO's 9 runs would have needed about
# 25 minutes, more than one session's GPU time. At 128 x 25 GoalTask's SAC group made 13.4-15.5K env steps/s per
# run on one H100, 3.1x the 32 x 100 layout (docs/performance.md, "The reproduction's groups").
ONE_GPU: dict[str, dict[str, Any]] = {
    "pusher": {"loop.num_envs": 256},
    "reacher": {"loop.num_envs": 256},
    "goal_task": {"loop.num_envs": 128, "loop.rollout_length": 25},
    "kick_ball": {"loop.num_envs": 128, "loop.rollout_length": 25},
}
# Where this project departs from the authors' settings for a task, because measured runs showed it must (issue #8,
# experiments/results/REPRODUCTION.md). experiment_config applies them after PAPER, to every algo (a baseline reads
# what HIDIO reads), so `make train`, the sweeps and the reproduction all get them; --set overrides them as any value.
# - Observation normalisation on the arm tasks. Reacher's raw observation reaches |x| ~ 60 (its rolls wind up):
#   HIDIO discovered no options (discriminator loss at chance, the worker's entropy near its maximum) and reached
#   0.21-0.32 success at 3M env steps; normalised, 1.00 for all three features over 3 seeds (one H100). On Pusher
#   it keeps HIDIO's 0.98-1.00. GoalTask and KickBall are not yet measured with it, so stay raw.
TUNED: dict[str, dict[str, Any]] = {
    "pusher": {"sac.normalize_observations": True},
    "reacher": {"sac.normalize_observations": True},
    "goal_task": {},
    "kick_ball": {},
}
# SAC + ActRepeat: the action is held K = 3 env steps (docs/algorithm.md, "Baselines").
ALGO_DEFAULTS: dict[str, dict[str, Any]] = {"sac": {}, "sac_actrepeat": {"loop.action_repeat": 3}, "hidio": {},
                                            "hiro": {}, "hippo": {}}
# The paper's per-task settings of one algorithm where they differ from the task's shared ones (PAPER), applied
# after them. HIRO (appendix, "HIRO"): 200 updates per iteration and a 2M replay on the arms, 400 and 500K on the
# diff-drive tasks, whose learning rate is 3e-4; the rest of each task's shared column (batch, nets, Polyak
# averaging, its interval of one iteration: 1 update on the arms as PAPER reads it, 400 on the diff-drive tasks).
_HIRO_ARM = {
    "loop.updates_per_iteration": 200, "loop.replay_size": 2_000_000, "hiro.actor_learning_rate": 1e-4,
    "hiro.critic_learning_rate": 1e-4, "hiro.batch_size": 2048, "hiro.hidden": (256, 256, 256), "hiro.tau": 0.001,
    "hiro.target_update_period": 1, "hiro.gamma": 0.99, "hiro.high_gamma": 0.99,
}
_HIRO_DIFF_DRIVE = {
    "loop.updates_per_iteration": 400, "loop.replay_size": 500_000, "hiro.actor_learning_rate": 3e-4,
    "hiro.critic_learning_rate": 3e-4, "hiro.batch_size": 1024, "hiro.hidden": (256, 256, 256), "hiro.tau": 0.05,
    "hiro.target_update_period": 400, "hiro.gamma": 0.99, "hiro.high_gamma": 0.99,
}
# HiPPO (appendix, "HiPPO"): its bolded values per suite. "Policy training steps per epoch" is the original's
# train_pi_iters (its grid search, run_grid_search_multi.py, sweeps -tpi over the same values), full-batch Adam steps
# per iteration: hippo.epochs with one minibatch. Its rollout length (searched, not reported) stays the task's
# shared one. hippo.gamma is its own, 0.99 on every task: the original ran them all at -d 0.99, KickBall included
# (whose shared sac.gamma is 0.995).
_HIPPO_ARM = {
    "hippo.learning_rate": 3e-4, "hippo.hidden": (256, 256), "hippo.manager_hidden": (128, 64),
    "hippo.latent_dim": 10, "hippo.clip": 0.1, "hippo.time_commitment": (3, 7), "hippo.epochs": 25,
}
_HIPPO_DIFF_DRIVE = {
    "hippo.learning_rate": 3e-4, "hippo.hidden": (64, 64), "hippo.manager_hidden": (32, 32),
    "hippo.latent_dim": 8, "hippo.clip": 0.05, "hippo.time_commitment": (2, 5), "hippo.epochs": 50,
}
PAPER_ALGO: dict[str, dict[str, dict[str, Any]]] = {
    "hiro": {"pusher": _HIRO_ARM, "reacher": _HIRO_ARM, "goal_task": _HIRO_DIFF_DRIVE,
             "kick_ball": {**_HIRO_DIFF_DRIVE, "hiro.gamma": 0.995, "hiro.high_gamma": 0.995}},
    "hippo": {"pusher": _HIPPO_ARM, "reacher": _HIPPO_ARM, "goal_task": _HIPPO_DIFF_DRIVE,
              "kick_ball": _HIPPO_DIFF_DRIVE},
}


def foreign_keys(overrides, algo: str) -> list[str]:
    """The dotted keys of `overrides` in another algo's own section (OWN_SECTIONS), sorted."""
    return sorted(k for k in overrides if k.split(".")[0] in OWN_SECTIONS and k.split(".")[0] != algo)


def experiment_config(env: str, algo: str = "hidio", overrides: dict[str, Any] | None = None,
                      env_overrides: dict[str, Any] | None = None) -> ExperimentConfig:
    """The paper's config for (env, algo), this project's departures for the task (TUNED), then `overrides`
    (dotted keys; values typed or strings)."""
    name = envs_mjx.canonical_name(env)
    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}; valid: {list(ALGOS)}")
    cfg = ExperimentConfig(env=name, algo=algo)
    # A task that is not the paper's (envs_mjx.DEV_NAMES) has no authors' settings: the configs' defaults.
    own = {} if name in envs_mjx.DEV_NAMES else {**PAPER[name], **TUNED[name]}
    by_algo = {} if name in envs_mjx.DEV_NAMES else PAPER_ALGO.get(algo, {}).get(name, {})
    cfg = apply_overrides(cfg, {**own, **ALGO_DEFAULTS[algo], **by_algo})
    # A baseline's own section is saved only for its algo (to_dict): set for another, it would be dropped unsaved.
    foreign = foreign_keys(overrides or {}, algo)
    if foreign:
        owner = foreign[0].split(".")[0]
        raise ValueError(f"{', '.join(foreign)}: the {owner} section is algo {owner!r}'s, not {algo!r}'s; leave it "
                         f"out, or use --algo {owner}")
    cfg = apply_overrides(cfg, overrides or {})
    if algo == "hippo":  # after the overrides, which they follow (num_envs, rollout_length, epochs); named ones stay
        cfg = apply_overrides(cfg, {k: v for k, v in hippo_loop(cfg).items() if k not in (overrides or {})})
    task = _task_config(name, env_overrides or {})
    if env_overrides:
        cfg = dataclasses.replace(cfg, env_overrides=tuple(sorted(env_overrides.items())))
    if cfg.loop.reset_every_step is None:  # resolved here, so that config.json says what ran
        cfg = apply_overrides(cfg, {"loop.reset_every_step": resets_every_step(None, task)})
    cfg.validate()
    return cfg


def typed_env_overrides(env: str, raw: dict[str, str]) -> dict:
    """`--env-set KEY=VALUE` strings as the task config's typed fields; an unknown key names the valid ones."""
    cls = envs_mjx.config_class(env)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    out = {}
    for k, v in raw.items():
        if k not in fields:
            raise ValueError(f"unknown env override {k!r} for {cls.__name__}; valid: {sorted(fields)}")
        out[k] = _coerce(f"env.{k}", v, fields[k].type)
    return out


def _task_config(name: str, overrides: dict[str, Any]):
    from envs_mjx.base import replace_config

    return replace_config(envs_mjx.config_class(name)(), overrides)


def resets_every_step(setting: bool | None, task, backend: str | None = None) -> bool:
    """`loop.reset_every_step` for the task config `task` on `backend` (default: jax's): the setting, or where
    None, on where a conditional is a host sync (not the CPU, where skipping the reset work is the cheaper) and
    the task's solver loop is a scan (with MJX's while_loop the step waits on the host anyway)."""
    if setting is not None:
        return setting
    if backend is None:
        import jax

        backend = jax.default_backend()
    return backend != "cpu" and task.fixed_solver_loop


SECTIONS = ("sac", "loop", "hidio", *OWN_SECTIONS)  # the config's sections that dotted overrides reach


def override_keys(cfg: ExperimentConfig) -> list[str]:
    return [f"{sec}.{f.name}" for sec in SECTIONS for f in dataclasses.fields(getattr(cfg, sec))]


def apply_overrides(cfg: ExperimentConfig, overrides: dict[str, Any]) -> ExperimentConfig:
    valid = override_keys(cfg)
    sections: dict[str, dict[str, Any]] = {}
    for key, value in overrides.items():
        if key not in valid:
            raise ValueError(f"unknown config key {key!r}; valid: {valid}")
        sec, field = key.split(".", 1)
        ftype = {f.name: f.type for f in dataclasses.fields(getattr(cfg, sec))}[field]
        sections.setdefault(sec, {})[field] = _coerce(key, value, ftype)
    for sec, fields in sections.items():
        cfg = dataclasses.replace(cfg, **{sec: dataclasses.replace(getattr(cfg, sec), **fields)})
    return cfg


def _coerce(key: str, value: Any, ftype: Any) -> Any:
    """A string from the command line (or a typed value) as the field's declared type."""
    hint = _resolve(ftype)
    args = typing.get_args(hint)
    optional = type(None) in args
    if optional:
        hint = next(a for a in args if a is not type(None))
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
            return None
    try:
        if typing.get_origin(hint) is tuple:
            if isinstance(value, str):
                value = [v for v in value.replace("(", "").replace(")", "").split(",") if v.strip()]
            return tuple(int(v) for v in value)
        if hint is bool:
            if isinstance(value, str):
                if value.lower() not in ("1", "0", "true", "false", "yes", "no"):
                    raise ValueError(value)
                return value.lower() in ("1", "true", "yes")
            return bool(value)
        if hint is int:
            f = float(value)
            if not math.isfinite(f) or f != int(f):
                raise ValueError(value)
            return int(f)
        if hint is float:
            f = float(value)
            if not math.isfinite(f):
                raise ValueError(value)
            return f
        return str(value)
    except (TypeError, ValueError):
        raise ValueError(f"config key {key!r}: cannot read {value!r} as {hint}") from None


def _resolve(ftype: Any) -> Any:
    if isinstance(ftype, str):  # `from __future__ import annotations` leaves the annotations as strings
        ns = {"tuple": tuple, "int": int, "float": float, "str": str, "bool": bool, "Any": Any}
        return eval(ftype, ns)  # noqa: S307 - our own dataclass annotations only
    return ftype


def _positive(cfg: Any, *names: str) -> None:
    for name in names:
        if not getattr(cfg, name) > 0:
            raise ValueError(f"{type(cfg).__name__}.{name} must be > 0, got {getattr(cfg, name)}")


def from_dict(d: dict) -> ExperimentConfig:
    """Inverse of `to_dict` (for config.json in a run dir). Where the saved task config differs from today's
    defaults (a default changed since, as the diff-drive tasks' physics step did), the difference becomes an
    env override, so the run's env is the one it trained on."""
    overrides = _saved_overrides(d)
    today = env_config(d["env"], {})
    overrides.update({k: v for k, v in saved_env_config(d).items() if v != today.get(k)})
    return ExperimentConfig(
        env=d["env"], algo=d["algo"], sac=_section(SACConfig, d, "sac"), loop=_section(LoopConfig, d, "loop"),
        hidio=_section(HIDIOConfig, d, "hidio"),
        hiro=_section(HIROConfig, d, "hiro") if "hiro" in d else HIROConfig(),
        hippo=_section(HIPPOConfig, d, "hippo") if "hippo" in d else HIPPOConfig(),
        env_overrides=tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in overrides.items())))


# Options since removed (unused), with the value at which each changed nothing: a save holding one there ran what
# this code runs; at another value it ran something this code cannot, and is refused.
REMOVED_OPTIONS: dict[str, dict[str, Any]] = {
    "sac": {"fused_update": False, "flat_optimizer": False, "critic_stream": 0},
    "hidio": {"scheduler_stream": 0},
}


def without_removed_options(name: str, section: dict) -> dict:
    """A saved config section (`sac`, `loop`, `hidio`) less the removed options it holds at their no-op values."""
    return without_noops(section, REMOVED_OPTIONS.get(name, {}))


def _section(cls, d: dict, name: str):
    saved = without_removed_options(name, d[name])
    unknown = sorted(set(saved) - {f.name for f in dataclasses.fields(cls)})
    if unknown:
        raise ValueError(f"saved config has {', '.join(f'{name}.{k}={saved[k]!r}' for k in unknown)}, which this "
                         "code lacks: read it with the code that wrote it")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in saved.items()})
