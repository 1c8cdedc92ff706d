"""Metric on hand-computed windows and the constant-velocity check figures."""

import os

import numpy as np
import pytest

from conftest import SHARED, needs_shared
from trajair_train.baselines import NearestNeighbour, constant_velocity
from trajair_train.data import load_windows
from trajair_train.evaluate import evaluate_baseline
from trajair_train.metrics import MetricAccumulator


def offsets(ade_const, final):
    """A (12, 3) error track: 3-D error `ade_const` at points 0..10 and `final` at point 11,
    pointed along (2, 3, 6)/7 so the 3-D norm is exact."""
    d = np.array([2.0, 3.0, 6.0]) / 7.0
    e = np.full(12, float(ade_const))
    e[-1] = final
    return e[:, None] * d[None]


def test_joint_choice_differs_from_per_agent_min():
    truth = np.zeros((1, 3, 12, 3))  # one window, 2 agents + 1 padded
    mask = np.array([[True, True, False]])
    s = np.zeros((2, 1, 3, 12, 3))
    # sample 0: agent0 err 1 (final 1), agent1 err 3 (final 6)  -> window ADE (11*2 + 3.5)/12
    s[0, 0, 0] = offsets(1, 1)
    s[0, 0, 1] = offsets(3, 6)
    # sample 1: agent0 err 2 (final 4), agent1 err 1 (final 2)
    s[1, 0, 0] = offsets(2, 4)
    s[1, 0, 1] = offsets(1, 2)
    s[:, 0, 2] = 100.0  # padded agent: must be ignored
    acc = MetricAccumulator()
    acc.add_batch(s, truth, mask)
    r = acc.scores()
    ade00, ade01 = (11 * 1 + 1) / 12, (11 * 3 + 6) / 12
    ade10, ade11 = (11 * 2 + 4) / 12, (11 * 1 + 2) / 12
    # Window means: sample0 = (1 + 3.25)/2 = 2.125, sample1 = (2.1667 + 1.0833)/2 = 1.625.
    assert r.paper_ade == pytest.approx((ade10 + ade11) / 2)
    assert r.paper_fde == pytest.approx((4 + 2) / 2)  # FDE of the min-ADE sample
    assert r.ascent_ade == pytest.approx((min(ade00, ade10) + min(ade01, ade11)) / 2)
    assert r.ascent_fde == pytest.approx((min(1, 4) + min(6, 2)) / 2)  # separate min
    assert (r.windows, r.agent_windows) == (1, 2)


def test_windows_weigh_equally_but_agents_do_not():
    truth = np.zeros((2, 2, 12, 3))
    mask = np.array([[True, False], [True, True]])
    s = np.zeros((1, 2, 2, 12, 3))
    s[0, 0, 0] = offsets(3, 3)
    s[0, 1, 0] = offsets(1, 1)
    s[0, 1, 1] = offsets(1, 1)
    acc = MetricAccumulator()
    acc.add_batch(s, truth, mask)
    r = acc.scores()
    assert r.paper_ade == pytest.approx((3 + 1) / 2)
    assert r.ascent_ade == pytest.approx((3 + 1 + 1) / 3)


def test_empty_window_is_rejected():
    with pytest.raises(ValueError):
        MetricAccumulator().add_batch(np.zeros((1, 1, 1, 12, 3)), np.zeros((1, 1, 12, 3)), np.zeros((1, 1), bool))


def test_constant_velocity_formula():
    obs = np.zeros((1, 11, 3))
    obs[0, :, 0] = np.arange(11) * 0.1  # 0.1 km/s in x: x10 - x0 = 1 km per 10 s
    cv = constant_velocity(obs)
    np.testing.assert_allclose(cv[0, :, 0], 1.0 + np.arange(1, 13))


def test_nearest_neighbour_returns_the_closest_future():
    train_obs = np.stack([np.full((11, 3), v) for v in (0.0, 1.0, 5.0)])
    train_pred = np.stack([np.full((12, 3), 10 * v) for v in (0.0, 1.0, 5.0)])
    nn = NearestNeighbour(train_obs, train_pred)
    out = nn.predict(np.full((1, 11, 3), 0.9), k=2)
    assert out.shape == (2, 1, 12, 3)
    assert out[0, 0, 0, 0] == 10.0 and out[1, 0, 0, 0] == 0.0


@needs_shared
@pytest.mark.parametrize(
    "split,ade,fde", [("7days1", 1.7867, 4.0753), ("7days2", 1.9002, 4.3173), ("7days3", 1.9155, 4.3122)]
)
def test_constant_velocity_check_figures(split, ade, fde):
    w = load_windows(os.path.join(SHARED, "data", "trajair", split, "test"))
    r = evaluate_baseline(w, lambda o: constant_velocity(o)[None])
    assert r.paper_ade == pytest.approx(ade, abs=5e-5)
    assert r.paper_fde == pytest.approx(fde, abs=5e-5)
