from __future__ import annotations

import pytest

from gfnn.train import ConfigError, TrainConfig, load_config, resolve_config


def test_toml_round_trip(tmp_path):
    p = tmp_path / "run.toml"
    p.write_text('[model]\nhidden = [512, 512]\n\n[train]\nsteps = 300_000\nlr = 1e-4\n'
                 'l2 = 1.0\nbetas = [0.9, 0.99]\nsampling = "permutation"\n')
    cfg = load_config(p)
    assert cfg.steps == 300_000 and cfg.lr == 1e-4 and cfg.l2 == 1.0
    assert cfg.betas == (0.9, 0.99) and cfg.sampling == "permutation"
    assert cfg.batch_size == TrainConfig().batch_size
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg


@pytest.mark.parametrize("text, match", [
    ("[train]\nsteps = 10\nlearning_rate = 0.1\n", r"bad\.toml:3: field 'learning_rate'.*unknown"),
    ('[train]\nl2_reading = "median"\n', r"bad\.toml:2: field 'l2_reading'"),
    ('[train]\nsteps = "many"\n', r"bad\.toml:2: field 'steps'.*integer"),
    # the line is looked for in the field's own table, not across blank lines or in [other]
    ("[other]\nlr = 5\n\n[train]\nlr = -1\n", r"bad\.toml:5: field 'lr': must be > 0"),
    ("\n\nsteps = 3\n[train]\nsteps = 5\n", r"bad\.toml:3: field 'steps': training options go in the \[train\] table"),
    # a sub-table or dotted key under [train] is the unknown option 'sub', found on its own line
    ("[train]\nsteps = 5\n\n[train.sub]\nx = 1\n", r"bad\.toml:4: field 'sub'.*unknown training option"),
    ("[train]\nsteps = 5\n\n[[train.sub]]\nx = 1\n", r"bad\.toml:4: field 'sub'.*unknown training option"),
    ("[train]\nsteps = 5\nsub.x = 1\n", r"bad\.toml:3: field 'sub'.*unknown training option"),
    ("[model.sub]\nx = 1\n[train]\n[train.sub]\n", r"bad\.toml:4: field 'sub'"),
])
def test_a_bad_field_names_file_and_line(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_config(p)


def test_invalid_toml_names_file(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text("[train\nsteps = 1\n")
    with pytest.raises(ConfigError, match="broken.toml"):
        load_config(p)


@pytest.mark.parametrize("key, value", [("lr", "inf"), ("l2", "inf"), ("grad_clip", "inf"), ("grid_smoothness", "inf")])
def test_non_finite_numbers_are_refused(tmp_path, key, value):
    """TOML accepts inf and nan; a training option does not (inf passed the >= 0 checks)."""
    p = tmp_path / "c.toml"
    p.write_text(f"[train]\nsteps = 10\n{key} = {value}\n")
    with pytest.raises(ConfigError, match=rf"c\.toml:3: field '{key}': expected a finite number"):
        load_config(p)
    with pytest.raises(ConfigError, match=f"field '{key}'"):
        resolve_config(None, [f"{key}={value}"])


def test_encoding_problems_name_the_file(tmp_path):
    p = tmp_path / "c.toml"
    p.write_bytes(b"[train]\nsteps = 10 # \xff\n")
    with pytest.raises(ConfigError, match=r"c\.toml: not UTF-8"):
        load_config(p)
    p.write_bytes(b"\xef\xbb\xbf[train]\nsteps = 10\n")  # a byte order mark (Windows editors)
    assert load_config(p).steps == 10


def test_resolve_config_overrides(tmp_path):
    p = tmp_path / "run.toml"
    p.write_text("[train]\nsteps = 100\nlr = 0.01\n")
    cfg = resolve_config(p, ["lr=1e-4", "batch-size=64", "fused=false"], steps=None, seed=3)
    assert (cfg.steps, cfg.lr, cfg.batch_size, cfg.fused, cfg.seed) == (100, 1e-4, 64, False, 3)
    assert resolve_config(None) == TrainConfig()
    with pytest.raises(ConfigError, match="key=value"):
        resolve_config(None, ["lr"])
    with pytest.raises(ConfigError, match="'nope'"):
        resolve_config(None, ["nope=1"])


def test_validation():
    with pytest.raises(ConfigError, match="batch_size"):
        TrainConfig(batch_size=0)
    with pytest.raises(ConfigError, match="l2"):
        TrainConfig(l2=-1.0)
    assert TrainConfig(steps=5).replace(lr=0.5).lr == 0.5
