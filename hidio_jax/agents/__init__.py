"""Agents: what acts in the env and what learns from replay, behind one small interface (hidio_jax.loop.Agent)."""
