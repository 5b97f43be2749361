"""Mutual nearest neighbours of keypoint features (regtr_core.inference.matching), the features seed of the ICP polish."""
import numpy as np
import pytest
import torch

from regtr_core.inference.matching import mutual_nearest


def test_mutual_nearest_keeps_only_pairs_that_choose_each_other():
    """Target k carries source perm[k]'s feature (scaled: cosine ignores length, plus noise); an extra target row
    that copies source 0's feature exactly takes it: source 0 pairs with it, and its old partner, whose best
    source is still 0, pairs with nobody."""
    rng = np.random.default_rng(3)
    src = torch.from_numpy(rng.normal(size=(40, 16)))
    perm = torch.from_numpy(rng.permutation(40))
    tgt = src[perm] * 3.0 + 0.01 * torch.from_numpy(rng.normal(size=(40, 16)))
    src_rows, tgt_rows = mutual_nearest(src, tgt)
    assert len(src_rows) == 40 and torch.equal(perm[tgt_rows], src_rows)
    tgt = torch.cat([tgt, src[:1]])  # row 40: exactly source 0
    src_rows, tgt_rows = mutual_nearest(src, tgt)
    assert len(src_rows) == 40  # every source still has a partner; 41 targets
    assert tgt_rows[src_rows == 0].item() == 40
    assert int(torch.nonzero(perm == 0)[0, 0]) not in tgt_rows.tolist()
    assert src_rows.dtype == tgt_rows.dtype == torch.int64


def test_mutual_nearest_of_an_empty_cloud_is_empty_and_shapes_are_checked():
    src_rows, tgt_rows = mutual_nearest(torch.zeros(0, 8), torch.ones(5, 8))
    assert src_rows.shape == tgt_rows.shape == (0,)
    with pytest.raises(ValueError, match="features must be"):
        mutual_nearest(torch.ones(4, 8), torch.ones(4, 6))
