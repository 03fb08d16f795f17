"""program_cache: exported programs on disk, their keys, and the fallback when export fails."""

import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxsweep.engine.program_cache import compiled_program, export_platform, program_key

pytest.importorskip("flatbuffers")


def test_round_trip_and_key(tmp_path):
    dev = jax.devices()[0]
    args = (jnp.arange(3.0),)
    exe = compiled_program(lambda x: x * 2.0, args, name="double", key_parts=("a",), device=dev, directory=tmp_path)
    files = list(tmp_path.glob("double-*.jaxexport"))
    assert len(files) == 1
    again = compiled_program(lambda x: x * 3.0, args, name="double", key_parts=("a",), device=dev, directory=tmp_path)
    np.testing.assert_array_equal(np.asarray(again(*args)), [0.0, 2.0, 4.0])  # the stored program, not the new fn
    np.testing.assert_array_equal(np.asarray(exe(*args)), [0.0, 2.0, 4.0])
    shapes = (jax.ShapeDtypeStruct((3,), jnp.float32),)
    k = program_key("double", ("a",), shapes, dev)
    assert k != program_key("double", ("b",), shapes, dev)
    assert k != program_key("double", ("a",), (jax.ShapeDtypeStruct((4,), jnp.float32),), dev)


def test_a_failing_export_falls_back_to_a_plain_compile(tmp_path, monkeypatch):
    def boom(*a, **k):
        raise RuntimeError("no export here")

    monkeypatch.setattr(jax.export, "export", boom)
    with pytest.warns(UserWarning, match="program cache: RuntimeError"):
        exe = compiled_program(lambda x: x + 1.0, (jnp.ones(2),), name="inc", key_parts=(), device=jax.devices()[0],
                               directory=tmp_path)
    np.testing.assert_array_equal(np.asarray(exe(jnp.ones(2))), [2.0, 2.0])


def test_gpu_devices_export_as_cuda_or_rocm():
    fake = lambda version: types.SimpleNamespace(platform="gpu", client=types.SimpleNamespace(platform_version=version))
    assert export_platform(fake("cuda 12080")) == "cuda"
    assert export_platform(fake("rocm 6.2")) == "rocm"
    assert export_platform(jax.devices("cpu")[0]) == "cpu"
