"""Independent parts of an update on separate GPU streams (XLA's stream annotation, compute type 'gpu_stream:N').

A learner's update is a chain of small kernels (batch 2048, 256-wide layers: a gemm fills a fraction of an H100's
SMs), and its parts that do not depend on each other, the critic's gradient and the actor's in SAC, HIDIO's
scheduler update and its worker's, would otherwise run one after the other on the one stream XLA uses. Annotated,
a part is compiled as a call that XLA runs asynchronously on stream N and joins where its results are used. The
arithmetic is the same; where there is no GPU the annotation is ignored and the part is an ordinary call.

jax marks every call lowered inside the annotated part as well, and as not inlineable: jax's own jitted helpers
(relu, clip, softplus, the random samplers) would each stay a call of its own, with no fusion across it. So the
part is traced to a jaxpr and evaluated with those calls inlined (`_inlined`) before it is annotated.
"""

from __future__ import annotations

import functools
import inspect

import jax
from jax.experimental import compute_on as _public

# Call-like primitives whose body is evaluated in place. Their custom derivative rules are dropped, which is safe
# here: a part is traced with its gradients already taken, and nothing differentiates through on_stream.
_CALLS = {"jit", "pjit", "closed_call", "core_call", "custom_jvp_call", "custom_vjp_call", "custom_vjp_call_jaxpr"}


def _body(eqn):
    if eqn.primitive.name not in _CALLS:
        return None
    for name in ("jaxpr", "call_jaxpr", "fun_jaxpr"):
        if name in eqn.params:
            return eqn.params[name]
    return None


def _eval_inlined(closed, args):
    """eval_jaxpr of a closed jaxpr, with the calls of _CALLS (at any depth outside control flow) evaluated in
    place instead of bound."""
    jaxpr = closed.jaxpr
    env = dict(zip(jaxpr.constvars, closed.consts, strict=True))
    env.update(zip(jaxpr.invars, args, strict=True))

    def read(v):
        return v.val if hasattr(v, "val") else env[v]

    for eqn in jaxpr.eqns:
        invals = [read(v) for v in eqn.invars]
        body = _body(eqn)
        if body is not None:
            if not hasattr(body, "consts"):  # an open Jaxpr (older custom_vjp params)
                body = jax.extend.core.ClosedJaxpr(body, ())
            outs = _eval_inlined(body, invals[len(invals) - len(body.jaxpr.invars):])
        else:  # a primitive, control flow included (its bodies are params, bound as they are)
            outs = eqn.primitive.bind(*invals, **eqn.params)
            if not eqn.primitive.multiple_results:
                outs = [outs]
        env.update(zip(eqn.outvars, outs, strict=True))
    return [read(v) for v in jaxpr.outvars]


def _inlined(fn):
    """fn with every nested call inlined (the same values): a function of pytrees, as fn is."""
    @functools.wraps(fn)  # the call keeps fn's name in the HLO (and in profiles)
    def run(*args):
        flat, tree = jax.tree_util.tree_flatten(args)
        closed, out_shape = jax.make_jaxpr(lambda *f: fn(*jax.tree_util.tree_unflatten(tree, f)),
                                           return_shape=True)(*flat)
        return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(out_shape), _eval_inlined(closed, flat))

    return run


def on_stream(stream: int, fn, *args):
    """fn(*args), on GPU stream `stream` beside the main one; 0: inline, on the main stream, as a plain call."""
    if stream < 0:
        raise ValueError(f"stream must be >= 0 (0: the main stream), got {stream}")
    if stream == 0:
        return fn(*args)
    annotated = _stream_transform()(_inlined(fn), compute_type=f"gpu_stream:{stream}",
                                    out_memory_spaces=jax.memory.Space.Device)
    return annotated(*args)


def _stream_transform():
    """XLA's annotation as a function transform, f -> f on the given compute type. jax 0.11 made the public
    `compute_on` this transform (before, it was a context manager and the transform was `compute_on2`): the one
    spelling that both the CPU machine's jax 0.10 and the GPU machine's 0.11 run."""
    if "out_memory_spaces" in inspect.signature(_public.compute_on).parameters:
        return _public.compute_on
    from jax._src.compute_on import compute_on2  # jax 0.10: the same transform under its first name

    return compute_on2
