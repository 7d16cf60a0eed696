"""exceeds_curvature decides as max_curvature does, refining fewer peaks."""

import numpy as np
import pytest

from wmr_opt.planning.smoothing import cubic_spline, max_curvature, verify
from wmr_opt.planning.smoothing.verify import exceeds_curvature


@pytest.mark.parametrize("seed", range(4))
def test_exceeds_curvature_agrees_with_the_full_maximum(seed, zigzag, monkeypatch):
    path = cubic_spline(zigzag(np.random.default_rng(seed), 5))
    full = max_curvature(path)
    s = np.linspace(0.0, path.length_m, int(np.ceil(path.length_m / 0.0005)) + 1)
    sampled = float(np.max(verify._curvature(path, s)))
    assert full >= sampled
    bounds = [0.5 * sampled, sampled * (1 - 1e-9), sampled, 0.5 * (sampled + full), full,
              full * (1 - 1e-12), full * (1 + 1e-9), 2.0 * full]
    for bound in bounds:
        assert exceeds_curvature(path, bound) == (full > bound), bound
    # a bound below the samples' maximum is decided without any refinement
    calls = []
    real = verify._curvature
    monkeypatch.setattr(verify, "_curvature",
                        lambda p, x: calls.append(len(x)) or real(p, x))
    assert exceeds_curvature(path, 0.5 * sampled)
    assert calls == [len(s)]
