"""The ONNX Runtime backend: same chunks as torch, a cached export, a logged torch fallback."""

from __future__ import annotations

import logging
import sys

import numpy as np
import pytest
from hato_policy.runner import PolicyRunner

from hato_policy import fast_inference

from .test_sampling import fresh_checkpoint, save_fresh_checkpoint  # noqa: F401 - a fixture

pytest.importorskip("onnxruntime")

# Real units (radians, hand targets in 0..1); float32 op reorderings differ by ~1e-6.
ATOL = 1e-4


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("onnx-cache")


@pytest.fixture
def use_cache(cache, monkeypatch):
    monkeypatch.setenv("HATO_ONNX_CACHE", str(cache))
    return cache


@pytest.fixture(scope="module")
def runners(fresh_checkpoint, cache):  # noqa: F811
    """One export for the module: the torch and the ONNX runner of the same checkpoint."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HATO_ONNX_CACHE", str(cache))
        fast = PolicyRunner.from_checkpoint(fresh_checkpoint, backend="onnx")
    return PolicyRunner.from_checkpoint(fresh_checkpoint), fast


@pytest.mark.parametrize("sampler, steps, d", [("ddpm", 15, 0), ("ddim", 4, 0), ("ddim", 3, 5)])
def test_onnx_gives_the_torch_chunk(runners, sampler, steps, d):
    ref, fast = runners
    assert fast.backend == "onnx" and fast.backend_note == ""
    rng = np.random.default_rng(1)
    obs = ref.zero_observation()
    for f, x in obs.items():
        obs[f] = (rng.integers(0, 256, x.shape, dtype=np.uint8) if x.dtype == np.uint8
                  else rng.uniform(-1, 1, x.shape).astype(np.float32))
    prefix = ref.predict(obs, seed=0)[:d] + 0.01 if d else None
    for r in runners:
        r.set_sampling(sampler, steps)
    a, b = ref.predict(obs, prefix=prefix, seed=9), fast.predict(obs, prefix=prefix, seed=9)
    np.testing.assert_allclose(b, a, rtol=0, atol=ATOL)
    assert not np.allclose(fast.predict(obs, prefix=prefix, seed=10), b, atol=ATOL)


def test_the_export_is_cached(runners, fresh_checkpoint, use_cache, monkeypatch):  # noqa: F811
    def no_export(*args, **kwargs):
        raise AssertionError("exported again")

    monkeypatch.setattr(fast_inference, "export", no_export)
    again = PolicyRunner.from_checkpoint(fresh_checkpoint, backend="auto")
    assert again.backend == "onnx"
    assert [p.name for p in use_cache.iterdir()] == [runners[1]._onnx.path.name]
    assert sorted(p.name for p in runners[1]._onnx.path.iterdir()) == ["encoder.onnx",
                                                                        "unet.onnx"]


def test_falls_back_to_torch_without_onnxruntime(fresh_checkpoint, use_cache, monkeypatch,  # noqa: F811
                                                  caplog):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # import fails
    with caplog.at_level(logging.WARNING):
        r = PolicyRunner.from_checkpoint(fresh_checkpoint, backend="auto")
    assert r.backend == "torch" and "onnxruntime is not installed" in r.backend_note
    assert "using torch" in caplog.text
    assert r.predict(r.zero_observation(), seed=0).shape == (16, 24)


def test_falls_back_to_torch_when_onnx_disagrees(runners, fresh_checkpoint, use_cache,  # noqa: F811
                                                 monkeypatch):
    monkeypatch.setattr(fast_inference, "CHECK_ATOL", -1.0)  # nothing passes the check
    r = PolicyRunner.from_checkpoint(fresh_checkpoint, backend="onnx")
    assert r.backend == "torch" and "differs from torch" in r.backend_note


def test_prune_keeps_the_most_recently_used_exports(tmp_path):
    import os

    for i in range(5):
        (tmp_path / f"k{i}").mkdir()
        os.utime(tmp_path / f"k{i}", (1000 + i, 1000 + i))
    (tmp_path / ".export-x").mkdir()  # an export under way is not an entry
    fast_inference.prune(tmp_path, keep=2)
    assert sorted(p.name for p in tmp_path.iterdir()) == [".export-x", "k3", "k4"]


@pytest.fixture(scope="module")
def prefix_runners(mapped_dataset, cache, tmp_path_factory):
    """The torch and ONNX runners of a prefix-conditioned checkpoint (initial weights)."""
    path = save_fresh_checkpoint(tmp_path_factory.mktemp("prefix"), mapped_dataset,
                                 "model.prefix_steps=6")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HATO_ONNX_CACHE", str(cache))
        fast = PolicyRunner.from_checkpoint(path, backend="onnx")
    return PolicyRunner.from_checkpoint(path), fast


@pytest.mark.parametrize("d", [0, 3, 9])
def test_onnx_gives_the_torch_chunk_of_a_prefix_conditioned_policy(prefix_runners, d):
    ref, fast = prefix_runners
    assert fast.backend == "onnx" and fast.backend_note == ""
    obs = ref.zero_observation()
    prefix = ref.predict(obs, seed=0)[:d] + 0.01 if d else None
    a, b = ref.predict(obs, prefix=prefix, seed=9), fast.predict(obs, prefix=prefix, seed=9)
    np.testing.assert_allclose(b, a, rtol=0, atol=ATOL)
    if d:
        np.testing.assert_array_equal(b[:d], prefix)
