"""BVH-folder datasets: TOML config, unit/axis conversion, facing, splits."""

from __future__ import annotations

import numpy as np
import pytest

from gfnn.motion import quat as Q
from gfnn.motion import save_bvh
from gfnn.motion.dataset import (DatasetConfig, facing_directions, load_dataset,
                                 split_by_take, to_internal, world_matrix)

from .conftest import random_motion


def test_world_matrix():
    np.testing.assert_allclose(world_matrix("+y", "+z"), np.eye(3))
    m = world_matrix("+z", "+x")  # z-up, x-forward (the thesis's eq. B.1 frame)
    np.testing.assert_allclose(m @ [0, 0, 1], [0, 1, 0])
    np.testing.assert_allclose(m @ [1, 0, 0], [0, 0, 1])
    assert np.linalg.det(m) == pytest.approx(1)
    assert np.linalg.det(world_matrix("+y", "+z", right_handed=False)) == pytest.approx(-1)
    with pytest.raises(ValueError, match="must be different axes"):
        world_matrix("+y", "-y")


@pytest.mark.parametrize("up,fwd,rh", [("+z", "+x", True), ("+y", "-z", True),
                                        ("+y", "+z", False), ("-x", "+y", True)])
def test_to_internal_maps_world_positions(up, fwd, rh):
    m = random_motion(T=4, seed=3)
    out = to_internal(m, "m", up, fwd, rh)
    mat = world_matrix(up, fwd, rh)
    np.testing.assert_allclose(out.global_positions(), 100 * m.global_positions() @ mat.T,
                               atol=1e-9)


def test_facing_from_lateral_and_spine():
    # a body turned 90 degrees left of +z, i.e. facing +x: its left side is at -z
    yaw = np.pi / 2  # facing +x
    q = Q.q_from_axis_angle([0, 1.0, 0], yaw)
    pts = np.array([[0, 0, -10.0], [0, 0, 10.0], [5.0, 0, 0], [-5.0, 0, 0]])  # back, front, L, R
    g = Q.qrot(q, pts)[None]
    d = facing_directions(g, [(0, 1)], [(2, 3)], window_s=0)
    np.testing.assert_allclose(d[0], [1, 0, 0], atol=1e-12)
    d2 = facing_directions(g, [], [(2, 3)], window_s=0)
    np.testing.assert_allclose(d2[0], [1, 0, 0], atol=1e-12)


def test_split_by_take():
    names = [f"take{i}" for i in range(10)]
    tr, te = split_by_take(names, 0.3, seed=0)
    assert len(te) == 3 and len(tr) == 7 and not set(tr) & set(te)
    assert split_by_take(list(reversed(names)), 0.3, seed=0) == (tr, te)
    # adding a take keeps the hash order of the others: the old test set and the new one
    # are nested (up to the new take)
    for extra in ("zz", "aa", "take10"):
        tr2, te2 = split_by_take(names + [extra], 0.3, seed=0)
        assert set(te2) <= set(te) | {extra} or set(te) <= set(te2)


def test_config_from_toml_and_load(tmp_path):
    d = tmp_path / "clips"
    m = random_motion(T=10, seed=2, fps=30.0)
    save_bvh(m, d / "a.bvh")
    save_bvh(m.trim(0, 5), d / "b.bvh")
    cfg_file = tmp_path / "ds.toml"
    cfg_file.write_text('''name = "toy"
path = "clips"
units = "m"
up = "+y"
forward = "+z"
fps = 15
[roles]
root = "Hips"
head = "Head"
feet = ["LeftFoot", "RightFoot"]
lateral = [["LeftLeg", "RightLeg"]]
[split]
test_fraction = 0.5
seed = 3
''')
    cfg = DatasetConfig.from_toml(cfg_file)
    assert cfg.path == tmp_path / "clips" and cfg.roles.feet == ["LeftFoot", "RightFoot"]
    clips = load_dataset(cfg)
    assert sorted(clips) == ["a", "b"]
    a = clips["a"]
    assert a.fps == 15 and a.num_frames == 5
    np.testing.assert_allclose(a.global_positions()[1], 100 * m.global_positions()[2],
                               atol=1e-3)
    cfg_file.write_text('path = "clips"\nunits = "parsec"\n')
    with pytest.raises(ValueError, match="ds.toml.*parsec"):
        DatasetConfig.from_toml(cfg_file)
    cfg_file.write_text('path = "clips"\nfoo = 1\n')
    with pytest.raises(ValueError, match="unknown field.*foo"):
        DatasetConfig.from_toml(cfg_file)
    cfg_file.write_text('path = "clips"\n[roles]\nfeet = ["NoSuchFoot"]\n')
    with pytest.raises(ValueError, match="NoSuchFoot"):
        load_dataset(cfg_file)


@pytest.mark.parametrize("toml, match", [
    ('right_handed = "false"', "field 'right_handed' must be true or false"),   # was read as True
    ('[roles]\nfeet = "LeftFoot"', "field 'roles.feet' must be a list of joint names"),  # was 8 letters
    ("fps = nan", "fps must be >= 0"),
    ("fps = inf", "fps must be >= 0"),
    ('fps = "fast"', "field 'fps' must be a number"),
    ("roles = 3", "field 'roles' must be a table"),
    ('[roles]\nhead = ["Head"]', "field 'roles.head' must be a joint name"),
    ("[split]\ntest_fraction = 2.0", r"field 'split.test_fraction' must be in \[0, 1\)"),
    ('[split]\nseed = "a"', "field 'split.seed' must be an integer"),
    ("fps = 1e300", r"field 'fps' 1e\+300 is outside \[1, 10000\]"),           # resampling asked for TiB
    ("units = nan", "units: scale must be a positive number"),                  # gave NaN clips
    ('glob = "/etc/*"', "field 'glob' must be a file pattern inside 'path'"),     # NotImplementedError
    ('glob = ""', "field 'glob' must be a file pattern inside 'path'"),
])
def test_config_fields_of_the_wrong_type(tmp_path, toml, match):
    """Every ill-typed or out-of-range field is a ValueError naming the file and the field,
    not a raw TypeError or a silently wrong config."""
    f = tmp_path / "ds.toml"
    f.write_text(f'path = "clips"\n{toml}\n')
    with pytest.raises(ValueError, match=rf"ds\.toml: {match}"):
        DatasetConfig.from_toml(f)
    f.write_text('path = 3\n')
    with pytest.raises(ValueError, match=r"ds\.toml: field 'path' must be a path string"):
        DatasetConfig.from_toml(f)
    f.write_bytes(b'path = "clips\xff"\n')
    with pytest.raises(ValueError, match=r"ds\.toml: not UTF-8"):
        DatasetConfig.from_toml(f)


def test_bandai_as_dataset(bandai_dir, tmp_path):
    """The Bandai files are cm, y up, right-handed (``_L`` on the character's left) and
    face +z: walking clips move along the facing direction derived from the hip and
    shoulder lines, walking backwards against it."""
    from gfnn.motion.dataset import root_trajectory
    cfg = DatasetConfig.from_dict({
        "path": str(bandai_dir), "glob": "*walk*_normal_001.bvh", "units": "cm",
        "roles": {"root": "Hips", "feet": ["Toes_L", "Toes_R"],
                  "lateral": [["UpperLeg_L", "UpperLeg_R"], ["UpperArm_L", "UpperArm_R"]]}})
    clips = load_dataset(cfg)
    assert {"dataset-1_walk_normal_001", "dataset-1_walk-back_normal_001"} <= set(clips)
    assert all(c.fps == 24.0 for c in clips.values())
    for name, sign in (("dataset-1_walk_normal_001", 1), ("dataset-1_walk-back_normal_001", -1)):
        tr = root_trajectory(clips[name], cfg.roles)
        v = tr["velocity"]
        moving = np.linalg.norm(v, axis=-1) > 30
        cos = np.sum(v * tr["direction"], -1)[moving] / np.linalg.norm(v[moving], axis=-1)
        assert np.mean(sign * cos > 0.7) > 0.9, name
