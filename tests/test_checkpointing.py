"""`blindjax.checkpointing.restore_here` against orbax's own restore: a checkpoint written on
another topology (here device 3 of a 4-device host; in practice a GPU) loads on this one."""

import subprocess
import sys
import textwrap

import numpy as np
import orbax.checkpoint as ocp
import pytest

from blindjax.checkpointing import restore_here

SAVE_ON_DEVICE_3 = textwrap.dedent("""
    import os, sys
    os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=4"
    import jax, jax.numpy as jnp, orbax.checkpoint as ocp
    on3 = jax.sharding.SingleDeviceSharding(jax.devices()[3])
    tree = {"conv": {"kernel": jnp.arange(24.0).reshape(2, 3, 4)}, "bias": jnp.ones(5, jnp.int32)}
    with ocp.StandardCheckpointer() as ckpt:
        ckpt.save(sys.argv[1], jax.device_put(tree, on3))
""")


@pytest.fixture(scope="module")
def foreign_checkpoint(tmp_path_factory):
    path = tmp_path_factory.mktemp("ckpt") / "state"
    subprocess.run([sys.executable, "-c", SAVE_ON_DEVICE_3, str(path)], check=True)
    return path


def test_orbax_alone_refuses_a_checkpoint_of_another_topology(foreign_checkpoint):
    with pytest.raises(ValueError, match="[Tt]opology"), ocp.StandardCheckpointer() as ckpt:
        ckpt.restore(foreign_checkpoint)


def test_restore_here_loads_it_from_its_metadata(foreign_checkpoint):
    got = restore_here(foreign_checkpoint)
    np.testing.assert_array_equal(got["conv"]["kernel"], np.arange(24.0).reshape(2, 3, 4))
    np.testing.assert_array_equal(got["bias"], np.ones(5, np.int32))
    assert got["bias"].dtype == np.int32


def test_restore_here_loads_it_into_a_target_structure(foreign_checkpoint):
    import jax

    target = {"conv": {"kernel": jax.ShapeDtypeStruct((2, 3, 4), np.float32)},
              "bias": jax.ShapeDtypeStruct((5,), np.int32)}
    got = restore_here(foreign_checkpoint, target)
    np.testing.assert_array_equal(got["conv"]["kernel"], np.arange(24.0).reshape(2, 3, 4))
