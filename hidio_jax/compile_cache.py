"""jax's persistent compilation cache for the command-line tools (train, sweep, reproduce): a resumed run, a second
command of a reproduction or a rerun with the same shapes loads its compiled training step (35-43 s on an H200,
more on a CPU) instead of compiling it again. Only the same program hits: any change of config shapes compiles.

Where: $HIDIO_JAX_CACHE, else ~/.cache/hidio_jax/xla; HIDIO_JAX_CACHE=0 (or empty) turns it off. A cache that jax
was already given (JAX_COMPILATION_CACHE_DIR, jax.config) is left as it is. It is not bounded (jax's bound needs
the filelock package): delete the folder to empty it.
"""

from __future__ import annotations

import os

import jax

DEFAULT = os.path.join(os.path.expanduser("~"), ".cache", "hidio_jax", "xla")


def resolve(environ, configured: str | None) -> str | None:
    """The cache folder to use, from the environment and what jax already has; None: no cache of ours."""
    if configured or environ.get("JAX_COMPILATION_CACHE_DIR"):
        return None
    path = environ.get("HIDIO_JAX_CACHE", DEFAULT)
    return None if path in ("", "0") else path


def enable() -> str | None:
    """Turn the cache on (before the first compile); returns its folder, or None where it is off or not ours."""
    path = resolve(os.environ, getattr(jax.config, "jax_compilation_cache_dir", None))
    if path is None:
        return None
    os.makedirs(path, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", path)
    return path
