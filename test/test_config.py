"""RegTRConfig presets, the authors'-style yaml loader and validation."""
from pathlib import Path

import pytest

from regtr_core.inference.config import RegTRConfig, load_yaml, preset, resolve_config
from regtr_core.inference.model import RegTR


def test_presets_match_spec():
    m = preset("3dmatch")
    assert (m.first_subsampling_dl, m.conv_radius, m.KP_extent, m.num_layers) == (0.025, 2.5, 2.0, 4)
    assert m.neighborhood_limits == [40] * 4 and m.first_feats_dim == 128 and len(m.architecture) == 11
    assert m.conv_radius_at(3) == pytest.approx(0.5) and m.kp_extent_at(0) == pytest.approx(0.05)
    n = preset("modelnet")
    assert (n.first_subsampling_dl, n.conv_radius, n.num_layers, n.first_feats_dim) == (0.03, 2.75, 2, 512)
    assert n.neighborhood_limits == [50, 50] and n.kp_extent_at(0) == pytest.approx(0.06)
    for c in (m, n):
        assert (c.d_embed, c.nhead, c.d_feedforward, c.num_encoder_layers, c.direct_regress_coor) == \
            (256, 8, 1024, 6, True)


NESTED_YAML = """
general:
  expt_name: 3dmatch
kpconv_options:
  num_layers: 4
  neighborhood_limits: [40, 40, 40, 40]
  aggregation_mode: sum
  first_subsampling_dl: 0.025
  first_feats_dim: 128
  fixed_kernel_points: center
  in_feats_dim: 1
  conv_radius: 2.5
  deform_radius: 5.0
  KP_extent: 2.0
  KP_influence: linear
  use_batch_norm: True
  modulated: False
  num_kernel_points: 15
model: regtr.RegTR
attention_type: dot_prod
nhead: 8
d_embed: 256
d_feedforward: 1024
dropout: 0.0
pre_norm: True
transformer_act: relu
num_encoder_layers: 6
transformer_encoder_has_pos_emb: True
sa_val_has_pos_emb: True
ca_val_has_pos_emb: True
pos_emb_type: sine
corr_decoder_has_pos_emb: True
direct_regress_coor: True
r_p: 0.2
r_n: 0.4
"""


def test_authors_yaml_equals_preset(tmp_path: Path):
    p = tmp_path / "3dmatch.yaml"
    p.write_text(NESTED_YAML)
    assert load_yaml(p) == preset("3dmatch")
    assert resolve_config(str(p)) == preset("3dmatch") and resolve_config("modelnet") == preset("modelnet")


def test_yaml_preset_override_builds_small_model(tmp_path: Path):
    p = tmp_path / "small.yaml"
    p.write_text("preset: modelnet\nfirst_feats_dim: 32\nd_embed: 48\nnhead: 4\nd_feedforward: 64\n"
                 "num_encoder_layers: 2\nneighborhood_limits: [20, 20]\n")
    cfg = load_yaml(p)
    assert cfg.first_feats_dim == 32 and cfg.num_encoder_layers == 2 and cfg.conv_radius == 2.75
    model = RegTR(cfg)
    assert model.feat_proj.in_features == 64 and len(model.transformer_encoder.layers) == 2
    assert RegTRConfig.from_dict(cfg.to_dict()) == cfg


@pytest.mark.parametrize("change, match", [
    ({"KP_influence": "gaussian"}, "KP_influence"),
    ({"neighborhood_limits": [40, 40]}, "neighborhood_limits"),
    ({"architecture": ["simple", "resnetb"]}, "strided"),
    ({"architecture": ["simple", "deformable", "resnetb_strided", "resnetb"] * 1}, "unsupported"),
    ({"d_embed": 250}, "d_embed"),
    ({"pre_norm": False}, "pre_norm"),
])
def test_invalid_configs(change, match):
    values = preset("3dmatch").to_dict()
    values.update(change)
    if "architecture" in change:
        values["num_layers"], values["neighborhood_limits"] = 2, [40, 40]
    with pytest.raises(ValueError, match=match):
        RegTRConfig.from_dict(values)


def test_missing_keys_and_unknown_names(tmp_path: Path):
    with pytest.raises(ValueError, match="required keys"):
        RegTRConfig.from_dict({"num_layers": 2})
    with pytest.raises(ValueError, match="neither a preset"):
        resolve_config("kitti")
    with pytest.raises(ValueError, match="does not exist"):
        load_yaml(tmp_path / "none.yaml")
