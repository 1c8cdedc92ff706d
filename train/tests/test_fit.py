"""fit resumes exactly: a run stopped mid-epoch and resumed ends with the same weights, bit for
bit, as one that ran through; DDP with 2 processes follows the 1-process loss curve."""

import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
import torch

from conftest import SAMPLE

TRAIN = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def fit(out, *extra, env=None, launcher=None):
    cmd = (launcher or [sys.executable, "-m"]) + [
        "trajair_train" if launcher is None else os.path.join(TRAIN, "trajair_train", "__main__.py"),
    ]
    if launcher is None:
        cmd = [sys.executable, "-m", "trajair_train"]
    cmd += ["fit", "--config", "tiny", "--train", SAMPLE, "--out", str(out), "--stride", "2",
            "--epochs", "2", "--batch", "8", "--val-stride", "5", "--seed", "3", *extra]
    full_env = {**os.environ, "PYTHONPATH": TRAIN, **(env or {})}
    done = subprocess.run(cmd, capture_output=True, text=True, env=full_env, cwd=TRAIN, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def weights(path):
    return torch.load(path, map_location="cpu", weights_only=False)["model_state_dict"]


# The regularised run's flags (train/run_edge.sh): the observation noise and the half-turn
# choice are random draws per step, the parts of a step that must be re-drawn the same after
# a resume.
REGULARISED = ("--weight-decay", "0.02", "--obs-noise-m", "15", "--rotate-p", "0.5")


def test_stopped_and_resumed_equals_straight_through(tmp_path):
    straight = tmp_path / "straight"
    fit(straight, *REGULARISED)
    chunked = tmp_path / "chunked"
    # --stop-after 0 minutes stops at the first synchronised check: step 20 of epoch 0.
    out = fit(chunked, "--stop-after", "1e-6", *REGULARISED)
    assert "stopped at epoch 0 step 20" in out
    ckpt = torch.load(chunked / "checkpoint.pt", map_location="cpu", weights_only=False)
    assert (ckpt["epoch"], ckpt["step_in_epoch"]) == (0, 20)
    out = fit(chunked, "--resume", "--stop-after", "1e-6", *REGULARISED)
    assert "resumed at epoch 0 step 20" in out and "stopped at epoch 0 step 40" in out
    out = fit(chunked, "--resume", *REGULARISED)
    assert "done; best" in out
    a, b = weights(straight / "checkpoint.pt"), weights(chunked / "checkpoint.pt")
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key
    # The epoch lines (loss, validation) are the same too.
    epoch_lines = lambda p: [re.sub(r" \d+s( \*best\*)?$", "", l) for l in open(p / "log.txt") if l.startswith("epoch")]  # noqa: E731
    assert epoch_lines(straight) == epoch_lines(chunked)
    # And a different seed really trains differently (the comparison above can fail).
    other = tmp_path / "other"
    fit(other, "--seed", "4", *REGULARISED)
    assert any(not torch.equal(a[k], weights(other / "checkpoint.pt")[k]) for k in a)
    # The regularisation acts: without it the same seed ends elsewhere.
    plain = tmp_path / "plain"
    fit(plain)
    assert any(not torch.equal(a[k], weights(plain / "checkpoint.pt")[k]) for k in a)


def epoch_losses(path):
    return [float(m.group(1)) for m in re.finditer(r"^epoch \d+ loss ([0-9.]+)", open(path).read(), re.M)]


@pytest.mark.skipif(shutil.which("torchrun") is None and not os.path.exists(os.path.join(os.path.dirname(sys.executable), "torchrun")),
                    reason="torchrun not installed")
def test_ddp_two_processes_follow_one(tmp_path):
    one = tmp_path / "one"
    fit(one)
    two = tmp_path / "two"
    torchrun = os.path.join(os.path.dirname(sys.executable), "torchrun")
    cmd = [torchrun, "--standalone", "--nproc-per-node", "2", "-m", "trajair_train",
           "fit", "--config", "tiny", "--train", SAMPLE, "--out", str(two), "--stride", "2",
           "--epochs", "2", "--batch", "8", "--val-stride", "5", "--seed", "3"]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=TRAIN, timeout=900,
                          env={**os.environ, "PYTHONPATH": TRAIN, "OMP_NUM_THREADS": "1"})
    assert done.returncode == 0, done.stderr[-3000:]
    log = open(two / "log.txt").read()
    assert "2 processes" in log
    l1, l2 = epoch_losses(one / "log.txt"), epoch_losses(two / "log.txt")
    assert len(l1) == len(l2) == 2
    # Same global batches, same gradients up to dropout masks and float order.
    for a, b in zip(l1, l2):
        assert abs(a - b) <= 0.05 * a, (l1, l2)
    print("epoch losses, 1 process:", l1, "2 processes:", l2)
    # The checkpoint format is the one-process format: it loads into a plain model.
    from trajair_train.checkpoint import load_model

    model = load_model(str(two / "best.pt"))
    assert set(model.state_dict()) == set(weights(one / "best.pt"))


def test_modes_loss_weights_the_joint_and_final_terms():
    from trajair_train.fit import modes_loss
    torch.manual_seed(0)
    pred = torch.randn(3, 4, 2, 12, 3)
    truth = torch.randn(4, 2, 12, 3)
    mask = torch.ones(4, 2, dtype=torch.bool)
    base = modes_loss(pred, truth, mask, 0.05)
    per_agent_only = modes_loss(pred, truth, mask, 0.05, joint_weight=0.0)
    doubled = modes_loss(pred, truth, mask, 0.05, joint_weight=2.0)
    # linear in the joint term: base = per_agent + joint, doubled = per_agent + 2 joint
    assert torch.allclose(doubled - base, base - per_agent_only)
    assert float(base - per_agent_only) > 0
    # a heavier FDE term raises the loss of the same futures
    assert float(modes_loss(pred, truth, mask, 0.05, fde_weight=1.0)) > float(base)


def test_half_turn_maps_runway_ends_onto_each_other_and_twice_is_the_identity():
    from trajair_train.fit import RUNWAY_MID_X_KM, rotate_half_turn
    torch.manual_seed(0)
    o, p, w = torch.randn(3, 2, 11, 3), torch.randn(3, 2, 12, 3), torch.randn(3, 2, 11, 2)
    m = torch.tensor([[1, 1], [1, 0], [1, 1]], dtype=torch.bool)
    o[0, 0, 0] = torch.tensor([0.0, 0.0, 0.3])  # the 08 threshold
    flip = torch.tensor([True, True, False])
    o2, p2, w2 = rotate_half_turn(o, p, w, m, flip)
    # the 08 threshold goes to the 26 threshold (1.4595, 0), altitude kept
    assert torch.allclose(o2[0, 0, 0], torch.tensor([2 * RUNWAY_MID_X_KM, 0.0, 0.3]))
    assert abs(2 * RUNWAY_MID_X_KM - 1.4595) < 1e-12
    assert torch.allclose(p2[0, 1, :, 1], -p[0, 1, :, 1]) and torch.equal(p2[0, 1, :, 2], p[0, 1, :, 2])
    assert torch.equal(w2[1, 0], -w[1, 0])
    # a padded agent and an unflipped window are untouched
    assert torch.equal(o2[1, 1], o[1, 1]) and torch.equal(w2[1, 1], w[1, 1])
    assert torch.equal(o2[2], o[2]) and torch.equal(p2[2], p[2]) and torch.equal(w2[2], w[2])
    # distances between agents (what the pattern is made of) are kept
    d = lambda t: (t[0, 0] - t[0, 1]).norm(dim=-1)  # noqa: E731
    assert torch.allclose(d(o2), d(o))
    o3, p3, w3 = rotate_half_turn(o2, p2, w2, m, flip)
    assert torch.allclose(o3, o, atol=1e-6) and torch.allclose(p3, p, atol=1e-6) and torch.equal(w3, w)


def test_weight_average_resumes_exactly_and_is_what_best_holds(tmp_path):
    flags = ("--ema-decay", "0.9", "--rotate-p", "0.5")
    straight = tmp_path / "straight"
    fit(straight, *flags)
    chunked = tmp_path / "chunked"
    assert "stopped at epoch 0 step 20" in fit(chunked, "--stop-after", "1e-6", *flags)
    assert "done; best" in fit(chunked, "--resume", *flags)
    load = lambda p: torch.load(p, map_location="cpu", weights_only=False)  # noqa: E731
    a, b = load(straight / "checkpoint.pt"), load(chunked / "checkpoint.pt")
    for key in a["model_state_dict"]:
        assert torch.equal(a["model_state_dict"][key], b["model_state_dict"][key]), key
        assert torch.equal(a["extra"]["average"][key], b["extra"]["average"][key]), key
    # The average is not the raw weights, and best.pt holds the average of its epoch.
    raw, avg = a["model_state_dict"], a["extra"]["average"]
    assert any(not torch.equal(raw[k], avg[k]) for k in raw if raw[k].dtype.is_floating_point)
    best = load(straight / "best.pt")
    if best["epoch"] == a["epoch"]:
        assert all(torch.equal(best["model_state_dict"][k], avg[k]) for k in avg)
    else:
        assert any(not torch.equal(best["model_state_dict"][k], raw[k]) for k in raw if raw[k].dtype.is_floating_point)
    # A checkpoint made without the average does not resume silently with one.
    plain = tmp_path / "plain"
    fit(plain, "--stop-after", "1e-6")
    cmd = [sys.executable, "-m", "trajair_train", "fit", "--config", "tiny", "--train", SAMPLE, "--out", str(plain), "--stride", "2",
           "--epochs", "2", "--batch", "8", "--val-stride", "5", "--seed", "3", "--resume", "--ema-decay", "0.9"]
    done = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "PYTHONPATH": TRAIN}, cwd=TRAIN, timeout=600)
    assert done.returncode != 0 and "no weight average" in done.stderr


class FixedLogits(torch.nn.Module):
    """Stands in for the mode head: the same (B, A, M) logits whatever the condition."""

    def __init__(self, logits):
        super().__init__()
        self.logits = logits

    def forward(self, c):
        return self.logits.expand(*c.shape[:-1], self.logits.shape[-1])


class FixedScores(torch.nn.Module):
    """Stands in for the decoder-scored head: per mode the logit of fixed (B, A, M) logits."""

    def __init__(self, logits):
        super().__init__()
        self.logits = logits

    def forward(self, h):
        return self.logits.permute(2, 0, 1)[..., None].expand(*h.shape[:-1], 1)


def test_mode_head_soft_target_shares_near_ties_and_sharpens_to_the_hard_one():
    from trajair_train.fit import mode_head_loss, sample_error
    torch.manual_seed(3)
    truth = torch.randn(2, 2, 12, 3)
    mask = torch.tensor([[1, 1], [1, 0]], dtype=torch.bool)
    # modes 0 and 1 are the truth moved by 10 m and 11 m (a near-tie), 2 and 3 by 2 km and 3 km
    shift = torch.tensor([0.010, 0.011, 2.0, 3.0])[:, None, None, None, None]
    pred = truth[None] + shift
    err = sample_error(pred, truth)
    assert err.argmin(0).eq(0).all()
    tie = torch.tensor([5.0, 5.0, -5.0, -5.0]).expand(2, 2, 4)
    only_best = torch.tensor([10.0, -10.0, -10.0, -10.0]).expand(2, 2, 4)
    soft = dict(temperature_km=0.1)
    # the soft target prefers logits that split the tie over ones that pick mode 0 alone
    assert float(mode_head_loss(pred, tie, truth, mask, **soft)) < float(mode_head_loss(pred, only_best, truth, mask, **soft))
    # the hard target says the opposite
    assert float(mode_head_loss(pred, tie, truth, mask)) > float(mode_head_loss(pred, only_best, truth, mask))
    # its minimum is at the target itself: the entropy of softmax(-err / T) per agent
    target = torch.softmax(-err / 0.1, 0).permute(1, 2, 0)
    at_target = mode_head_loss(pred, target.log(), truth, mask, **soft)
    entropy = -(target * target.log()).sum(-1)[mask].mean()
    torch.testing.assert_close(at_target, entropy)
    # a tiny temperature is the hard target
    torch.testing.assert_close(mode_head_loss(pred, tie, truth, mask, temperature_km=1e-4),
                               mode_head_loss(pred, tie, truth, mask))
    # the padded agent does not count
    garbage = tie.clone()
    garbage[1, 1] = torch.tensor([-50.0, 50.0, 0.0, 0.0])
    torch.testing.assert_close(mode_head_loss(pred, garbage, truth, mask, **soft), mode_head_loss(pred, tie, truth, mask, **soft))


@pytest.mark.parametrize("name", ["tiny_head", "tiny_head_decoder"])
def test_mode_head_samples_are_each_agents_most_probable_modes(name):
    from trajair_train.model import CONFIGS, build
    model = build(CONFIGS[name], seed=1).eval()
    torch.manual_seed(0)
    obs = torch.randn(2, 3, 11, 3).cumsum(2) * 0.1
    wind = torch.randn(2, 3, 11, 2)
    mask = torch.ones(2, 3, dtype=torch.bool)
    logits = torch.randn(2, 3, 6)
    model.mode_logits = FixedScores(logits) if name == "tiny_head_decoder" else FixedLogits(logits)
    with torch.no_grad():
        every = model(obs, wind, mask)[0]  # (6, B, A, 12, 3): every mode's futures
        got = model.samples(obs, wind, mask, 3)
    assert got.shape == (3, 2, 3, 12, 3)
    order = logits.argsort(-1, descending=True)
    assert len({tuple(order[b, a, :3].tolist()) for b in range(2) for a in range(3)}) > 1  # agents differ
    for b in range(2):
        for a in range(3):
            for i in range(3):
                torch.testing.assert_close(got[i, b, a], every[order[b, a, i], b, a])


def test_mode_head_loss_is_the_cross_entropy_of_each_real_agents_best_mode():
    from trajair_train.fit import mode_head_loss, sample_error
    torch.manual_seed(2)
    pred = torch.randn(4, 3, 2, 12, 3)
    truth = torch.randn(3, 2, 12, 3)
    mask = torch.tensor([[1, 1], [1, 0], [1, 1]], dtype=torch.bool)
    best = sample_error(pred, truth).argmin(0)  # (B, A)
    right = torch.nn.functional.one_hot(best, 4).float() * 20.0
    wrong = torch.nn.functional.one_hot((best + 1) % 4, 4).float() * 20.0
    assert float(mode_head_loss(pred, right, truth, mask)) < 1e-6
    assert float(mode_head_loss(pred, wrong, truth, mask)) > 19.0
    # the padded agent (window 1, agent 1) does not count, whatever its logits
    bad_pad = right.clone()
    bad_pad[1, 1] = wrong[1, 1]
    assert float(mode_head_loss(pred, bad_pad, truth, mask)) < 1e-6
    uniform = torch.zeros(3, 2, 4)
    torch.testing.assert_close(mode_head_loss(pred, uniform, truth, mask), torch.log(torch.tensor(4.0)))


@pytest.mark.parametrize("name", ["tiny_head", "tiny_head_decoder"])
def test_a_mode_head_config_trains_resumes_exactly_and_export_refuses_it(tmp_path, name):
    straight = tmp_path / "straight"
    fit(straight, "--config", name, "--mode-weight", "0.5")
    stopped = tmp_path / "stopped"
    out = fit(stopped, "--config", name, "--mode-weight", "0.5", "--stop-after", "1e-6")
    assert "stopped at epoch 0 step 20" in out
    fit(stopped, "--config", name, "--mode-weight", "0.5", "--resume")
    a, b = weights(straight / "checkpoint.pt"), weights(stopped / "checkpoint.pt")
    assert "mode_logits.weight" in a
    for k in a:
        assert torch.equal(a[k], b[k]), k
    # the head learnt something: its weights moved from their initial values
    from trajair_train.model import CONFIGS, build
    init = build(CONFIGS[name], seed=3).state_dict()
    assert not torch.equal(init["mode_logits.weight"], a["mode_logits.weight"])
    done = subprocess.run([sys.executable, "-m", "trajair_train", "export", "--model", str(straight / "best.pt"),
                           "--out", str(tmp_path / "m.tjq8"), "--calib", SAMPLE],
                          capture_output=True, text=True, env={**os.environ, "PYTHONPATH": TRAIN}, cwd=TRAIN, timeout=600)
    assert done.returncode != 0
    assert "mode head" in done.stderr
    assert not (tmp_path / "m.tjq8").exists()


def test_modes_report_bounds_the_head_by_the_best_of_all_modes(tmp_path):
    from trajair_train.data import load_windows
    from trajair_train.model import CONFIGS, build
    from trajair_train.modes_report import report
    model = build(CONFIGS["tiny_head"], seed=2)
    r = report(model, load_windows(SAMPLE, stride=10), k=3)
    assert r["modes"] == 6 and r["windows"] > 0
    # the best of all 6 modes is at least as good as any 3 of them, per agent
    assert r["best_of_all"][0] <= r["head_top"][0] and r["best_of_all"][1] <= r["head_top"][1]
    assert r["best_of_all"][0] <= r["first_modes"][0]
    assert 0.0 <= r["best_held_in_top"] <= 1.0 and 1 / 6 <= r["mean_top_probability"] <= 1.0
    # suppression at 0 km suppresses nothing: the head's own top 3
    r0 = report(model, load_windows(SAMPLE, stride=10), k=3, nms_km=(0.0, 50.0))
    assert r0["nms_top_by_km"]["0.0"] == r0["head_top"]
    assert r0["best_of_all"][0] <= r0["nms_top_by_km"]["50.0"][0]
    with pytest.raises(ValueError):
        report(build(CONFIGS["tiny"], seed=2), load_windows(SAMPLE, stride=10))


def test_nms_pick_skips_endpoints_near_a_picked_one_and_fills_up_by_probability():
    from trajair_train.modes_report import nms_pick
    # one agent, 4 modes; endpoints: 0 and 1 are 0.5 km apart, 2 is 3 km away, 3 is 10 km
    end = np.array([[0.0, 0.0], [0.5, 0.0], [3.0, 0.0], [10.0, 0.0]])[:, None, None, :]
    logits = np.array([4.0, 3.0, 2.0, 1.0])[None, None, :]
    assert nms_pick(end, logits, 3, 0.0)[:, 0, 0].tolist() == [0, 1, 2]
    assert nms_pick(end, logits, 3, 1.0)[:, 0, 0].tolist() == [0, 2, 3]
    # 5 km: only 0 and 3 are far enough apart; the third is the most probable left
    assert nms_pick(end, logits, 3, 5.0)[:, 0, 0].tolist() == [0, 3, 1]


def test_half_turn_report_turns_back_exactly_and_its_scene_reading_is_the_evaluators():
    from trajair_train.data import load_windows
    from trajair_train.evaluate import evaluate_model
    from trajair_train.half_turn_report import report, turn_back
    from trajair_train.model import CONFIGS, build
    x = torch.randn(2, 3, 12, 3)
    torch.testing.assert_close(turn_back(turn_back(x)), x)
    assert not torch.allclose(turn_back(x), x)
    model = build(CONFIGS["tiny"], seed=1)
    windows = load_windows(SAMPLE, stride=10)
    r = report(model, windows, k=3)
    s = evaluate_model(model, windows, k=3)
    assert r["scene"] == pytest.approx([s.ascent_ade, s.ascent_fde])
    # an untrained model is not symmetric under the half turn, so the readings differ
    assert r["turned"] != pytest.approx(r["scene"])
