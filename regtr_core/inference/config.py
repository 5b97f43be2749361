"""Typed REGTR configuration: the :class:`RegTRConfig` dataclass, the two official presets and a
loader for the authors' yaml files (spec §0, §4.3).

Every architecture knob is a field, so smaller models (fewer channels, levels, transformer layers)
are expressed by the same class.  Only the options the authors' released configs actually use are
implemented; any other value of a switch (e.g. ``KP_influence: gaussian``) raises ``ValueError``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Union

import yaml

_ARCH_3DMATCH = ["simple", "resnetb", "resnetb_strided", "resnetb", "resnetb",
                 "resnetb_strided", "resnetb", "resnetb", "resnetb_strided", "resnetb", "resnetb"]
_ARCH_MODELNET = ["simple", "resnetb", "resnetb", "resnetb_strided", "resnetb", "resnetb"]
_BLOCK_TYPES = ("simple", "resnetb", "resnetb_strided")

# Switch -> the only value implemented (the value of both released configs).
_FIXED_SWITCHES = {
    "fixed_kernel_points": "center",
    "KP_influence": "linear",
    "aggregation_mode": "sum",
    "modulated": False,
    "use_batch_norm": True,
    "pre_norm": True,
    "attention_type": "dot_prod",
    "pos_emb_type": "sine",
    "transformer_encoder_has_pos_emb": True,
    "sa_val_has_pos_emb": True,
    "ca_val_has_pos_emb": True,
}


@dataclass
class RegTRConfig:
    """All hyper-parameters of a REGTR model (names follow the authors' yaml keys).

    Geometry is in input units (metres for the official presets): level-l conv radius
    ``r_l = first_subsampling_dl * conv_radius * 2**l``, kernel extent
    ``sigma_l = r_l * KP_extent / conv_radius``.
    """

    # KPConv backbone
    first_subsampling_dl: float
    conv_radius: float
    num_layers: int
    neighborhood_limits: list[int]
    first_feats_dim: int
    architecture: list[str]
    KP_extent: float = 2.0
    in_feats_dim: int = 1
    num_kernel_points: int = 15
    fixed_kernel_points: str = "center"
    KP_influence: str = "linear"
    aggregation_mode: str = "sum"
    modulated: bool = False
    use_batch_norm: bool = True
    # transformer cross-encoder
    d_embed: int = 256
    nhead: int = 8
    d_feedforward: int = 1024
    num_encoder_layers: int = 6
    dropout: float = 0.0
    pre_norm: bool = True
    transformer_act: str = "relu"
    attention_type: str = "dot_prod"
    pos_emb_type: str = "sine"
    pos_emb_scaling: float = 1.0
    transformer_encoder_has_pos_emb: bool = True
    sa_val_has_pos_emb: bool = True
    ca_val_has_pos_emb: bool = True
    # output head
    direct_regress_coor: bool = True
    corr_decoder_has_pos_emb: bool = True
    # training losses (spec §10)
    r_p: float = 0.2
    r_n: float = 0.4
    wt_overlap: float = 1.0
    wt_corr: float = 1.0
    wt_feature: float = 0.1
    wt_feature_un: float = 0.0
    overlap_loss_on: list[int] = field(default_factory=lambda: [5])
    corr_loss_on: list[int] = field(default_factory=lambda: [5])
    feature_loss_on: list[int] = field(default_factory=lambda: [5])

    def __post_init__(self) -> None:
        self.neighborhood_limits = [int(v) for v in self.neighborhood_limits]
        self.architecture = [str(b) for b in self.architecture]
        self.validate()

    # ------------------------------------------------------------------ derived geometry
    def conv_radius_at(self, level: int) -> float:
        """Neighbourhood / pooling search radius r_l of pyramid level ``level`` (input units)."""
        return self.first_subsampling_dl * self.conv_radius * 2 ** level

    def kp_extent_at(self, level: int) -> float:
        """Linear-influence extent sigma_l of KPConv at level ``level`` (input units)."""
        return self.conv_radius_at(level) * self.KP_extent / self.conv_radius

    def pyramid_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``regtr_core.inference.preprocess.build_pyramid`` for this model."""
        return dict(first_subsampling_dl=self.first_subsampling_dl, conv_radius=self.conv_radius,
                    num_layers=self.num_layers, neighborhood_limits=list(self.neighborhood_limits))

    # ------------------------------------------------------------------ checks / conversion
    def validate(self) -> None:
        """Raise ``ValueError`` for inconsistent or unimplemented settings."""
        for key, value in _FIXED_SWITCHES.items():
            if getattr(self, key) != value:
                raise ValueError(f"config {key}={getattr(self, key)!r} is not implemented (only {value!r})")
        if self.transformer_act not in ("relu", "gelu"):
            raise ValueError(f"transformer_act must be 'relu' or 'gelu', got {self.transformer_act!r}")
        bad = [b for b in self.architecture if b not in _BLOCK_TYPES]
        if bad:
            raise ValueError(f"unsupported encoder block types {bad}; supported: {list(_BLOCK_TYPES)}")
        if not self.architecture or self.architecture[0] != "simple":
            raise ValueError("architecture must start with a 'simple' block")
        n_strided = sum(b.endswith("strided") for b in self.architecture)
        if n_strided != self.num_layers - 1:
            raise ValueError(f"architecture has {n_strided} strided blocks but num_layers={self.num_layers} "
                             f"needs {self.num_layers - 1}")
        if self.architecture[-1].endswith("strided"):
            raise ValueError("architecture must not end with a strided block")
        if len(self.neighborhood_limits) != self.num_layers:
            raise ValueError(f"neighborhood_limits has {len(self.neighborhood_limits)} entries, "
                             f"num_layers={self.num_layers}")
        if min(self.neighborhood_limits) < 1:
            raise ValueError("neighborhood_limits must be >= 1")
        if self.first_feats_dim % 8 or self.first_feats_dim <= 0:
            raise ValueError(f"first_feats_dim must be a positive multiple of 8, got {self.first_feats_dim}")
        if self.d_embed % self.nhead or self.d_embed < 6:
            raise ValueError(f"d_embed={self.d_embed} must be >= 6 and divisible by nhead={self.nhead}")
        for key in ("first_subsampling_dl", "conv_radius", "KP_extent"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{key} must be a positive number, got {v}")
        if self.num_kernel_points != 15:
            raise ValueError("only the 15-point 'center' kernel disposition is implemented")

    def to_dict(self) -> dict[str, Any]:
        """Plain-python dict (stored inside our checkpoints)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> "RegTRConfig":
        """Build from a flat mapping; unknown keys are ignored, missing optional keys take defaults.

        A mapping without ``architecture`` gets the preset architecture with the same ``num_layers``
        (4 -> 3dmatch, 2 -> modelnet), otherwise ``simple, resnetb`` + ``(strided, resnetb, resnetb)``
        per further level.
        """
        names = {f.name for f in dataclasses.fields(cls)}
        kw = {k: v for k, v in values.items() if k in names}
        required = [f.name for f in dataclasses.fields(cls)
                    if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
                    and f.name != "architecture"]
        missing = [k for k in required if k not in kw]
        if missing:
            raise ValueError(f"config lacks required keys {missing}")
        if "architecture" not in kw:
            kw["architecture"] = default_architecture(int(kw["num_layers"]))
        return cls(**kw)


def default_architecture(num_layers: int) -> list[str]:
    """Encoder block list used when a config gives none (official lists for 4 and 2 levels)."""
    if num_layers == 4:
        return list(_ARCH_3DMATCH)
    if num_layers == 2:
        return list(_ARCH_MODELNET)
    return ["simple", "resnetb"] + ["resnetb_strided", "resnetb", "resnetb"] * (num_layers - 1)


PRESETS: dict[str, dict[str, Any]] = {
    "3dmatch": dict(first_subsampling_dl=0.025, conv_radius=2.5, KP_extent=2.0, num_layers=4,
                    neighborhood_limits=[40, 40, 40, 40], first_feats_dim=128, architecture=_ARCH_3DMATCH,
                    r_p=0.2, r_n=0.4),
    "modelnet": dict(first_subsampling_dl=0.03, conv_radius=2.75, KP_extent=2.0, num_layers=2,
                     neighborhood_limits=[50, 50], first_feats_dim=512, architecture=_ARCH_MODELNET,
                     r_p=0.12, r_n=0.24),
}


def preset(name: str) -> RegTRConfig:
    """The configuration of the authors' ``3dmatch.yaml`` or ``modelnet.yaml``."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; available: {sorted(PRESETS)}")
    return RegTRConfig.from_dict(PRESETS[name])


def _flatten(tree: Mapping[str, Any]) -> dict[str, Any]:
    """Merge nested sections (``kpconv_options:``, ``train_options:`` ...) into one flat dict."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        if isinstance(value, Mapping):
            flat.update(_flatten(value))
        else:
            flat[key] = value
    return flat


def read_yaml_mapping(path: Union[str, Path], what: str) -> Mapping[str, Any]:
    """The top-level mapping of the yaml file ``path``; ValueError naming ``what`` when the file is
    missing or holds something else."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} {path} does not exist")
    with open(path) as f:
        tree = yaml.safe_load(f)
    if not isinstance(tree, Mapping):
        raise ValueError(f"{what} {path} does not hold a mapping")
    return tree


def load_yaml(path: Union[str, Path]) -> RegTRConfig:
    """Read an authors'-style yaml config (flat or with nested sections).

    A top-level ``preset: <name>`` key starts from that preset and overrides the keys given.
    """
    path = Path(path)
    flat = _flatten(read_yaml_mapping(path, "config file"))
    base = flat.pop("preset", None)
    if base is not None and base not in PRESETS:
        raise ValueError(f"{path}: unknown preset {base!r}; available: {sorted(PRESETS)}")
    values = dict(PRESETS[base]) if base is not None else {}
    values.update(flat)
    return RegTRConfig.from_dict(values)


def resolve_config(config: Union[None, str, Path, Mapping[str, Any], RegTRConfig]) -> RegTRConfig:
    """Turn a preset name, yaml path, plain dict or :class:`RegTRConfig` into a :class:`RegTRConfig`."""
    if isinstance(config, RegTRConfig):
        return config
    if isinstance(config, Mapping):
        return RegTRConfig.from_dict(config)
    if isinstance(config, (str, Path)):
        if str(config) in PRESETS:
            return preset(str(config))
        if str(config).endswith((".yaml", ".yml")) or Path(config).is_file():
            return load_yaml(config)
        raise ValueError(f"config {config!r} is neither a preset {sorted(PRESETS)} nor a yaml file")
    raise ValueError(f"cannot interpret config of type {type(config).__name__}")
