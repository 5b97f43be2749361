"""Pair mode on fragment pairs of the held-back train scene of ``3dmatch_real`` (shared by the tests of what pair
mode does with refused pairs: test_classical_fallback.py, test_rescaled_registration.py,
test_turned_registration.py)."""
from __future__ import annotations

import pytest

from regtr_core.inference.pipeline_config import PipelineConfig
from regtr_core.inference.records import Cloud, RegistrationRecord

#: the held-back train scene (no bundled model trained on it; never a reporting scene)
SCENE = "sun3d-hotel_umd-maryland_hotel1"


def register_fragments(registrar, scene, pair: tuple[int, int], **config) -> RegistrationRecord:
    """Pair mode (``PipelineConfig(**config)``) on fragments ``pair`` = (source, target) of ``scene`` (a
    ``SceneFragments``)."""
    from regtr_core.inference.pair_registration import PairRegistration

    src, tgt = (scene.fragment(k) for k in pair)
    return PairRegistration(registrar, PipelineConfig(**config)).register_pair(Cloud(src, 1, "src"),
                                                                               Cloud(tgt, 2, "tgt"))


@pytest.fixture(scope="module")
def bundled_registrar():
    """The bundled models (``Registrar.default()``, profile auto), loaded once per test module."""
    from regtr_core import Registrar

    return Registrar.default()


@pytest.fixture(scope="module")
def validation_scene(real_scene):
    """The ``SceneFragments`` of SCENE (skips without ../shared)."""
    return real_scene(SCENE)
