"""`make render ENV=...`: an image strip (PNG) and, where imageio can write one, a GIF of an episode.

    python -m envs_mjx.render --env pusher [--policy scripted|random] [--frames 60] [--out runs/render]

The episode is simulated by the MJX env; frames are drawn by MuJoCo's renderer from the same model. Rendering
needs OpenGL: headless machines use EGL or OSMesa (MUJOCO_GL=egl / osmesa). Without one this says so and how to
get it, and exits with status 2 instead of a trace.
"""

from __future__ import annotations

import argparse
import os
import sys

import envs_mjx
from envs_mjx.scripted import POLICIES

GL_HELP = (
    "MuJoCo could not create an OpenGL context ({err}).\n"
    "Rendering needs one of: a display (X11), EGL (MUJOCO_GL=egl, with libEGL and a GPU driver) or OSMesa\n"
    "(MUJOCO_GL=osmesa; on Debian/Ubuntu: apt-get install libosmesa6). Then run again, e.g.\n"
    "  MUJOCO_GL=osmesa make render ENV={env}"
)


def simulate(name: str, frames: int, policy: str, seed: int):
    import jax
    import numpy as np

    env = envs_mjx.make(name)
    act = POLICIES[env_name(name)] if policy == "scripted" else None

    @jax.jit
    def step(state, key):
        a = act(env, state) if act else jax.random.uniform(key, (env.action_size,), minval=-1, maxval=1)
        return env.step(state, a)

    state = jax.jit(env.reset)(jax.random.PRNGKey(seed))
    qpos, mocap = [np.asarray(state.pipeline_state.qpos)], [np.asarray(state.pipeline_state.mocap_pos)]
    for key in jax.random.split(jax.random.PRNGKey(seed + 1), frames - 1):
        state = step(state, key)
        qpos.append(np.asarray(state.pipeline_state.qpos))
        mocap.append(np.asarray(state.pipeline_state.mocap_pos))
        if float(state.done):
            break
    return env, qpos, mocap


def env_name(name: str) -> str:
    return envs_mjx.canonical_name(name)


def render_frames(env, qpos, mocap, width=480, height=360):
    import mujoco

    model = env.mj_model
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, height=height, width=width)
    images = []
    for q, m in zip(qpos, mocap, strict=True):
        data.qpos[:], data.mocap_pos[:] = q, m
        mujoco.mj_forward(model, data)
        renderer.update_scene(data, camera="overview")
        images.append(renderer.render().copy())
    renderer.close()
    return images


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", required=True, help=f"one of {list(envs_mjx.NAMES)}")
    p.add_argument("--policy", choices=("scripted", "random"), default="scripted")
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=os.path.join("runs", "render"))
    args = p.parse_args(argv)
    try:
        name = env_name(args.env)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.frames < 1:
        print(f"error: --frames must be >= 1, got {args.frames}", file=sys.stderr)
        return 2
    env, qpos, mocap = simulate(name, args.frames, args.policy, args.seed)
    try:
        images = render_frames(env, qpos, mocap)
    except Exception as err:  # mujoco raises plain Exceptions for GL failures
        print(GL_HELP.format(err=str(err).strip() or type(err).__name__, env=name), file=sys.stderr)
        return 2
    import imageio.v2 as imageio
    import numpy as np

    os.makedirs(args.out, exist_ok=True)
    picks = np.linspace(0, len(images) - 1, min(8, len(images))).astype(int)
    strip = np.concatenate([images[i] for i in picks], axis=1)
    png = os.path.join(args.out, f"{name}_{args.policy}.png")
    imageio.imwrite(png, strip)
    gif = os.path.join(args.out, f"{name}_{args.policy}.gif")
    imageio.mimsave(gif, images, duration=env.dt)
    print(f"wrote {png} ({len(picks)} of {len(images)} frames) and {gif}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
