"""Loader on the original-format sample scene, against a literal re-statement of the
reference windowing loop (trajairnet.md 1.2), plus format variants and bad input."""

import math
import os

import numpy as np
import pytest

from conftest import SAMPLE, SHARED, needs_shared
from trajair_train.data import SceneFormatError, load_windows, parse_line, read_scene, scene_windows

OBS, PRED, STEP = 11, 120, 10
SEQ = OBS + PRED


def reference_windows(data, skip):
    """The reference loop written out plainly: frames by index, concatenated rows of 131
    frames, an agent kept when its first/last frame index span exactly the window and its
    rows give 11 + 12 columns."""
    frames = np.unique(data[:, 0]).tolist()
    frame_data = [data[f == data[:, 0], :] for f in frames]
    num_sequences = int(math.ceil((len(frames) - SEQ + 1) / skip))
    out = []
    for idx in range(0, num_sequences * skip + 1, skip):
        if idx >= len(frames):
            continue
        seq = np.concatenate(frame_data[idx : idx + SEQ], axis=0)
        agents = []
        for agent_id in np.unique(seq[:, 1]):
            rows = seq[seq[:, 1] == agent_id, :]
            front = frames.index(rows[0, 0]) - idx
            end = frames.index(rows[-1, 0]) - idx + 1
            if end - front != SEQ:
                continue
            t = rows[:, 2:].T
            full = np.hstack((t[:, :OBS], t[:, OBS + STEP - 1 :: STEP]))
            if full.shape[1] != OBS + PRED // STEP:
                continue
            agents.append((agent_id, full))
        if agents:
            out.append(agents)
    return out


@pytest.mark.parametrize("skip", [1, 7])
def test_sample_matches_reference_loop(skip):
    data = read_scene(SAMPLE)
    assert data.shape == (2252, 7)
    expected = reference_windows(data, skip)
    got = scene_windows(data, stride=skip)
    assert len(got) == len(expected) > 0
    assert got.start[-1] == sum(len(w) for w in expected)
    for w, agents in enumerate(expected):
        lo = got.start[w]
        for j, (agent_id, full) in enumerate(agents):
            assert got.ids[lo + j] == agent_id
            np.testing.assert_array_equal(got.obs[lo + j], full[:3, :OBS].T)
            np.testing.assert_array_equal(got.pred[lo + j], full[:3, OBS:].T)
            np.testing.assert_array_equal(got.wind[lo + j], full[3:5, :OBS].T)


def test_future_points_are_10_s_apart(tmp_path):
    # A synthetic agent moving 1 m/s in x over 140 frames: future points at +10..+120 s.
    rows = [f"{f} 42 {f / 1000:.3f} 0.0 0.3 1.0 -2.0" for f in range(140)]
    path = tmp_path / "1.txt"
    path.write_text("\n".join(rows) + "\n")
    w = load_windows(str(path))
    assert len(w) == 140 - SEQ + 1
    np.testing.assert_allclose(w.pred[0, :, 0], (10 + np.arange(10, 121, 10)) / 1000)
    np.testing.assert_allclose(w.obs[0, :, 0], np.arange(11) / 1000)
    np.testing.assert_allclose(w.wind[0], [[1.0, -2.0]] * 11)


def test_crlf_lf_integer_float_are_the_same(tmp_path):
    raw = open(SAMPLE, "rb").read()
    assert b"\r\n" in raw
    lf = tmp_path / "lf.txt"
    lf.write_bytes(raw.replace(b"\r\n", b"\n"))
    floats = tmp_path / "float.txt"
    lines = []
    for line in raw.decode().splitlines():
        f = line.split()
        lines.append(" ".join([f"{float(f[0]):.1f}", f"{float(f[1]):.1f}"] + f[2:]))
    floats.write_text("\r\n".join(lines) + "\r\n")
    base = load_windows(SAMPLE)
    for other in (load_windows(str(lf)), load_windows(str(floats))):
        assert len(other) == len(base)
        np.testing.assert_array_equal(other.obs, base.obs)
        np.testing.assert_array_equal(other.pred, base.pred)
        np.testing.assert_array_equal(other.ids, base.ids)


def test_gaps_and_duplicate_rows_follow_the_reference(tmp_path):
    # The reference keeps an agent whose rows give exactly 12 future points: a gap inside the
    # window (fewer than 131 rows) drops it; duplicated rows (131..140 rows, a stale repeat)
    # keep it, with its points shifted. We must do the same.
    def scene(gap, dups):
        rows = [f"{f} 7 {f / 100:.2f} 0 0.3 0 0" for f in range(SEQ) if not (50 <= f < 50 + gap)]
        rows += [f"40 7 0.40 0 0.3 0 0"] * dups
        rows += [f"{f} 8 0 {f / 100:.2f} 0.3 0 0" for f in range(SEQ)]  # keeps every frame present
        return "\n".join(rows) + "\n"

    for gap, dups, kept in ((5, 0, 1), (0, 3, 2), (0, 12, 1)):
        path = tmp_path / f"gap{gap}_{dups}.txt"
        path.write_text(scene(gap, dups))
        data = read_scene(str(path))
        w = scene_windows(data)
        assert w.start[-1] == kept == sum(len(a) for a in reference_windows(data, 1))


@pytest.mark.parametrize(
    "text", ["1 2 3 4 5 6\n", "1 2 3 4 5 6 x\n", "1 2 3 4 5 6 nan\n", "1 2 3 4 5 6 7 8\n"]
)
def test_bad_lines_raise_typed_error(tmp_path, text):
    path = tmp_path / "bad.txt"
    path.write_text("0 1 0 0 0 0 0\n" + text)
    with pytest.raises(SceneFormatError, match="bad.txt:2"):
        read_scene(str(path))


def test_random_garbage_never_crashes(tmp_path):
    rng = np.random.default_rng(1)
    good = open(SAMPLE, "rb").read()[:4000]
    path = tmp_path / "fuzz.txt"
    for _ in range(300):
        data = bytearray(good)
        for _ in range(rng.integers(1, 8)):
            data[rng.integers(len(data))] = rng.integers(256)
        path.write_bytes(bytes(data))
        try:
            w = scene_windows(read_scene(str(path)))
        except SceneFormatError:
            continue
        assert np.isfinite(w.obs).all()


@needs_shared
def test_check_figures_on_7days1_test():
    """trajairnet.md 1.7: 46,895 windows / 71,095 agent-windows on 7days1 test at stride 1."""
    w = load_windows(os.path.join(SHARED, "data", "trajair", "7days1", "test"))
    assert (len(w), int(w.start[-1])) == (46895, 71095)


def test_line_parser_fuzz_100k():
    """1e5 seeded mutations of real lines: each parses to 7 finite floats, is blank, or
    raises SceneFormatError; nothing else escapes."""
    rng = np.random.default_rng(7)
    lines = open(SAMPLE, "rb").read().splitlines(keepends=True)
    alphabet = b"0123456789.-+eE naNinf\t\r\n\x00\xff,"
    outcomes = {"ok": 0, "blank": 0, "error": 0}
    for _ in range(100_000):
        line = bytearray(lines[rng.integers(len(lines))])
        for _ in range(rng.integers(1, 4)):
            pos = rng.integers(len(line) + 1)
            op = rng.integers(3)
            if op == 0 and line:
                line[min(pos, len(line) - 1)] = alphabet[rng.integers(len(alphabet))]
            elif op == 1:
                line.insert(pos, alphabet[rng.integers(len(alphabet))])
            elif line:
                del line[min(pos, len(line) - 1)]
        try:
            values = parse_line(bytes(line))
        except SceneFormatError:
            outcomes["error"] += 1
            continue
        if values is None:
            outcomes["blank"] += 1
        else:
            assert len(values) == 7 and all(math.isfinite(v) for v in values)
            outcomes["ok"] += 1
    assert outcomes["ok"] > 1000 and outcomes["error"] > 1000
