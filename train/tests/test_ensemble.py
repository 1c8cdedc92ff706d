import numpy as np

from trajair_train.ensemble import kmeans_reduce


def test_kmeans_reduce_recovers_the_means_of_separated_groups():
    rng = np.random.default_rng(0)
    k, per, b, a = 3, 4, 2, 2
    centres = rng.normal(size=(k, b, a, 12, 3)) * 10
    cands = np.concatenate([centres[i][None] + rng.normal(scale=0.01, size=(per, b, a, 12, 3)) for i in range(k)], 0)
    mask = np.array([[True, True], [True, False]])
    out = kmeans_reduce(cands, mask, k)
    assert out.shape == (k, b, a, 12, 3)
    for w in range(b):
        for i in range(k):
            want = cands[i * per:(i + 1) * per, w].mean(0)
            # One reduced future is the group's mean, on the window's real agents.
            err = [np.abs((out[j, w] - want)[mask[w]]).max() for j in range(k)]
            assert min(err) < 1e-9, (w, i, err)


def test_kmeans_reduce_of_k_candidates_returns_them():
    rng = np.random.default_rng(1)
    cands = rng.normal(size=(5, 3, 1, 12, 3))
    out = kmeans_reduce(cands, np.ones((3, 1), dtype=bool), 5)
    for w in range(3):
        got = sorted(map(tuple, out[:, w].reshape(5, -1).round(12)))
        want = sorted(map(tuple, cands[:, w].reshape(5, -1).round(12)))
        assert got == want
