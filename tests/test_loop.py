"""The training loop's helpers that are not an agent's: scan_packed, the scan whose small outputs travel stacked."""

import chex
import jax
import jax.numpy as jnp
import numpy as np

from hidio_jax.loop import scan_packed


def _body(c, x):
    """Outputs of every kind a loop body makes: float and int scalars, a bool, a small vector, a large record."""
    return c + x, {"loss": x * 2.0, "count": jnp.int32(3) + c.astype(jnp.int32), "flag": x > 1.0,
                   "stats": {"a": x + 1.0, "b": x - 1.0, "pair": jnp.stack([x, -x])}, "record": jnp.ones(100) * x}


class ScanPackedTest(chex.TestCase):
    @chex.variants(with_jit=True, without_jit=True)
    def test_the_same_outputs_as_a_plain_scan(self):
        xs = jnp.arange(5.0)
        want = jax.lax.scan(_body, 0.0, xs)
        got = self.variant(lambda c, x: scan_packed(_body, c, x))(0.0, xs)
        chex.assert_trees_all_equal_shapes_and_dtypes(got, want)
        chex.assert_trees_all_equal(got, want)

    def test_scalars_of_one_dtype_are_written_once_per_step(self):
        def many(c, x):
            return c, {f"m{i}": x * i for i in range(12)}

        def writes(scan):  # the loop's writes of its outputs, in the lowered program
            return jax.jit(lambda x: scan(many, 0.0, x)).lower(jnp.arange(4.0)).as_text().count(
                "call @dynamic_update_index_in_dim(")

        assert writes(jax.lax.scan) == 12
        assert writes(scan_packed) == 1
        np.testing.assert_array_equal(scan_packed(many, 0.0, jnp.arange(4.0))[1]["m5"], 5.0 * jnp.arange(4.0))
