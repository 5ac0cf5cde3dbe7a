"""Normalisation ranges, the split by episode, nested subsets and the PyTorch Dataset."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hato import rig
from hato.data import build, dataset
from hato.data.normalize import Normalizer


@pytest.fixture(scope="module")
def built(tmp_path_factory, typestore):
    """Eight short episodes, each with a distinct joint offset, 25% test."""
    from hato.data import synthetic

    root = tmp_path_factory.mktemp("ds")
    for i in range(8):
        synthetic.write_episode(root / "bags" / f"ep{i}", typestore,
                                synthetic.SynthSpec(duration_s=2.2, offset=float(i),
                                                    image_shape=(24, 32)))
    cfg = build.BuildConfig(image_size=(24, 32), test_fraction=0.25, seed=3,
                            subsets=(2, 4))
    report = build.build_dataset([root / "bags"], root / "out", cfg, typestore=typestore,
                                 progress=False)
    return dataset.load(report.out)


def test_normaliser_maps_training_range_to_unit_interval():
    rng = np.random.default_rng(0)
    x = rng.uniform(-3, 5, size=(200, 12))
    x[:, 4] = 2.5  # a constant dimension
    n = Normalizer.compute({"eef_pose": x})
    y = n.normalize("eef_pose", x)
    assert np.all(np.isfinite(y))
    np.testing.assert_allclose(np.delete(y.min(0), 4), -1, atol=1e-12)
    np.testing.assert_allclose(np.delete(y.max(0), 4), 1, atol=1e-12)
    np.testing.assert_allclose(y[:, 4], 0)
    np.testing.assert_allclose(n.unnormalize("eef_pose", y), x, atol=1e-12)
    t = torch.tensor(x, dtype=torch.float32)
    np.testing.assert_allclose(n.normalize("eef_pose", t).numpy(), y, atol=1e-5)
    assert n.unnormalize("eef_pose", n.normalize("eef_pose", t)).dtype == torch.float32
    with pytest.raises(ValueError, match="NaN"):
        Normalizer.compute({"touch": np.full((3, 60), np.nan)})
    with pytest.raises(KeyError, match="touch"):
        n.normalize("touch", x)
    with pytest.raises(ValueError, match="last dimension"):
        n.normalize("eef_pose", x[:, :3])


def test_hand_ranges_are_fixed_not_from_data():
    hands = np.full((10, 12), 30.0)  # every hand joint at 30 deg in the data
    act = np.random.default_rng(0).uniform(-1, 1, size=(10, 24))
    sl = rig.action_slices()
    act[:, sl["left_hand"]] = 0.25
    act[:, sl["right_hand"]] = 0.75
    n = Normalizer.compute({"hand_joints": hands, "action": act})
    upper = np.tile(rig.HAND_UPPER_DEG, 2)
    np.testing.assert_allclose(n.normalize("hand_joints", np.zeros(12)), -1)
    np.testing.assert_allclose(n.normalize("hand_joints", upper), 1)
    np.testing.assert_allclose(n.normalize("hand_joints", upper / 2), 0)
    y = n.normalize("action", act)
    np.testing.assert_allclose(y[:, sl["left_hand"]], -0.5)  # 0.25 on 0..1
    np.testing.assert_allclose(y[:, sl["right_hand"]], 0.5)
    np.testing.assert_allclose(y[:, sl["left_arm"]].min(0), -1)
    np.testing.assert_allclose(y[:, sl["right_arm"]].max(0), 1)


def test_stats_come_from_the_training_split_and_round_trip(built, tmp_path):
    train_rows = np.concatenate([np.arange(built.episode_slice(e).start,
                                           built.episode_slice(e).stop)
                                 for e in built.split["train"]])
    arm = np.asarray(built.arrays["arm_joints"])
    s = built.normalizer.stats["arm_joints"]
    np.testing.assert_allclose(s["min"], arm[train_rows].min(0), atol=1e-6)
    np.testing.assert_allclose(s["max"], arm[train_rows].max(0), atol=1e-6)
    y = built.normalizer.normalize("arm_joints", arm[train_rows])
    assert y.min() >= -1 - 1e-6 and y.max() <= 1 + 1e-6
    n2 = Normalizer.from_state_dict(built.normalizer.state_dict())
    n2.save(tmp_path / "s.json")
    n3 = Normalizer.load(tmp_path / "s.json")
    np.testing.assert_allclose(n3.normalize("action", built.arrays["action"][:5]),
                               built.normalizer.normalize("action", built.arrays["action"][:5]))
    np.testing.assert_array_equal(n3.stats["hand_joints"]["max"],
                                  np.tile(rig.HAND_UPPER_DEG, 2))


def test_split_is_by_whole_episode_and_seeded(built):
    train, test = built.split["train"], built.split["test"]
    assert len(test) == 2 and len(train) == 6
    assert set(train).isdisjoint(test) and set(train) | set(test) == set(range(8))
    ds_train = dataset.HatoDataset(built, "train")
    ds_test = dataset.HatoDataset(built, "test")
    ep_train = set(built.arrays["episode_index"][ds_train.rows()].tolist())
    ep_test = set(built.arrays["episode_index"][ds_test.rows()].tolist())
    assert ep_train == set(train) and ep_test == set(test)
    assert len(ds_train) + len(ds_test) == built.meta["num_steps"]
    a = build.make_split(40, 0.1, seed=5, subsets=(10, 25))
    assert a == build.make_split(40, 0.1, seed=5, subsets=(10, 25))
    assert a["test"] != build.make_split(40, 0.1, seed=6, subsets=(10, 25))["test"]
    assert set(a["subsets"]["10"]) < set(a["subsets"]["25"]) < set(a["subsets"]["36"])
    assert set(a["subsets"]["36"]) == set(a["train"])


def test_nested_subsets(built):
    s2 = built.episode_ids("train", 2)
    s4 = built.episode_ids("train", 4)
    assert len(s2) == 2 and len(s4) == 4 and set(s2) < set(s4) <= set(built.split["train"])
    with pytest.raises(ValueError):
        built.episode_ids("train", 7)
    with pytest.raises(ValueError):
        built.episode_ids("test", 1)
    assert dataset.HatoDataset(built, "train", subset=2).episode_ids == s2


def test_samples_and_padding_at_episode_end(built):
    ds = dataset.HatoDataset(built, "all", normalize=False)
    first_ep = built.episode_slice(0)
    last = first_ep.stop - 1
    i = int(np.nonzero(ds.rows() == last)[0][0])
    s = ds[i]
    assert s["action"].shape == (16, 24) and s["action"].dtype == torch.float32
    assert s["action_is_pad"].sum() == 15 and not s["action_is_pad"][0]
    expected = torch.from_numpy(np.array(built.arrays["action"][last]))
    assert torch.equal(s["action"][0], expected) and torch.equal(s["action"][-1], expected)
    j = int(np.nonzero(ds.rows() == first_ep.start)[0][0])
    s0 = ds[j]
    assert s0["step"] == 0 and not s0["action_is_pad"].any()
    np.testing.assert_array_equal(s0["action"].numpy(),
                                  built.arrays["action"][first_ep.start:first_ep.start + 16])
    assert s0["obs"]["rgb_head"].shape == (1, 3, 24, 32) and s0["obs"]["rgb_head"].dtype == \
        torch.uint8
    assert set(s0["obs"]) == {"eef_pose", "hand_joints", "touch", "rgb_left_wrist",
                              "rgb_right_wrist", "rgb_head"}
    # obs horizon 2 at an episode start repeats the first observation (no leak from before).
    ds2 = dataset.HatoDataset(built, "all", obs_horizon=2, normalize=False,
                              obs_fields=["arm_joints", "depth_head"])
    s = ds2[j]
    assert torch.equal(s["obs"]["arm_joints"][0], s["obs"]["arm_joints"][1])
    assert s["obs"]["depth_head"].shape == (2, 1, 24, 32)
    # Normalised samples use the stored statistics.
    dn = dataset.HatoDataset(built, "train")
    x = dn[0]
    raw = np.asarray(built.arrays["eef_pose"][dn.rows()[0]])
    np.testing.assert_allclose(x["obs"]["eef_pose"][0].numpy(),
                               built.normalizer.normalize("eef_pose", raw), atol=1e-5)
    loader = torch.utils.data.DataLoader(dn, batch_size=4, shuffle=True, num_workers=0)
    batch = next(iter(loader))
    assert batch["action"].shape == (4, 16, 24)
    with pytest.raises(KeyError, match="smell"):
        dataset.HatoDataset(built, obs_fields=["smell"])


def test_unfinished_dataset_is_refused(tmp_path):
    (tmp_path / "data").mkdir()
    with pytest.raises(FileNotFoundError, match="meta.json"):
        dataset.load(tmp_path)


def test_pickles_without_copying_arrays_and_subset_stats(built):
    import pickle

    ds = dataset.HatoDataset(built, "train", subset=2)
    blob = pickle.dumps(ds)
    assert len(blob) < 200_000  # the image arrays alone are several MB
    clone = pickle.loads(blob)
    a, b = ds[3], clone[3]
    assert torch.equal(a["action"], b["action"])
    assert torch.equal(a["obs"]["rgb_head"], b["obs"]["rgb_head"])
    n = built.compute_normalizer(ds.episode_ids)
    rows = built.rows_of(ds.episode_ids)
    y = n.normalize("arm_joints", np.asarray(built.arrays["arm_joints"][rows]))
    assert np.isclose(y.min(), -1) and np.isclose(y.max(), 1)
