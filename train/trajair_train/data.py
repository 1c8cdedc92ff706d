"""TrajAir scene files -> TrajAirNet windows.

Follows the reference protocol of castacks/trajairnet `TrajectoryDataset` as documented in
docs/reference/trajairnet.md section 1.2: windows of 131 consecutive frames (by index over
the frames present in a file), an agent kept when its first and last row in the window sit
on the window's first and last frame, observation = its rows 0..10, future = its rows
20, 30, ..., 130 (12 points at +10..+120 s), wind = columns 5..6 of the observed rows.

Scene files: 7 space-separated columns `Frame ID x y z wind_x wind_y`, integer or float
Frame/ID, CRLF or LF line ends (section 2.2).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

OBS_LEN = 11
PRED_LEN = 120
PRED_STEP = 10
SEQ_LEN = OBS_LEN + PRED_LEN
N_PRED = PRED_LEN // PRED_STEP


class SceneFormatError(ValueError):
    """A scene file line that is not 7 finite numbers."""


def read_scene(path: str) -> np.ndarray:
    """Rows of one scene file as float64 (n, 7). Blank lines are skipped."""
    rows = []
    with open(path, "rb") as handle:
        for line_no, raw in enumerate(handle, start=1):
            values = parse_line(raw, f"{path}:{line_no}")
            if values is not None:
                rows.append(values)
    return np.asarray(rows, dtype=np.float64).reshape(-1, 7)


def parse_line(raw: bytes, where: str = "line"):
    """One scene line -> 7 floats, None for a blank line, SceneFormatError otherwise."""
    line = raw.strip()
    if not line:
        return None
    fields = line.split()
    if len(fields) != 7:
        raise SceneFormatError(f"{where}: expected 7 fields, got {len(fields)}")
    try:
        values = [float(f) for f in fields]
    except ValueError as err:
        raise SceneFormatError(f"{where}: {err}") from None
    if not all(math.isfinite(v) for v in values):
        raise SceneFormatError(f"{where}: non-finite value")
    return values


@dataclass
class Windows:
    """All windows of a set of scenes, agents stored flat.

    Window w owns agents `start[w]:start[w+1]`. Agent arrays are float64:
    obs (n, 11, 3), pred (n, 12, 3), wind (n, 11, 2); ids (n,) ICAO addresses.
    `scene[w]` names the file, `frame[w]` the Frame value of the window's first frame.
    """

    obs: np.ndarray
    pred: np.ndarray
    wind: np.ndarray
    ids: np.ndarray
    start: np.ndarray
    scene: list = field(default_factory=list)
    frame: np.ndarray = None

    def __len__(self) -> int:
        return len(self.start) - 1

    @property
    def n_agents(self) -> np.ndarray:
        return np.diff(self.start)

    def subset(self, window_idx) -> "Windows":
        window_idx = np.asarray(window_idx, dtype=np.int64)
        pieces = [np.arange(self.start[w], self.start[w + 1]) for w in window_idx]
        agent_idx = np.concatenate(pieces) if pieces else np.zeros(0, dtype=np.int64)
        counts = self.n_agents[window_idx]
        return Windows(
            obs=self.obs[agent_idx],
            pred=self.pred[agent_idx],
            wind=self.wind[agent_idx],
            ids=self.ids[agent_idx],
            start=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
            scene=[self.scene[w] for w in window_idx],
            frame=self.frame[window_idx],
        )

    @staticmethod
    def concat(parts: list) -> "Windows":
        parts = [p for p in parts if len(p) > 0]
        if not parts:
            return empty_windows()
        starts, offset = [np.zeros(1, dtype=np.int64)], 0
        for p in parts:
            starts.append(p.start[1:] + offset)
            offset += p.start[-1]
        return Windows(
            obs=np.concatenate([p.obs for p in parts]),
            pred=np.concatenate([p.pred for p in parts]),
            wind=np.concatenate([p.wind for p in parts]),
            ids=np.concatenate([p.ids for p in parts]),
            start=np.concatenate(starts),
            scene=sum((p.scene for p in parts), []),
            frame=np.concatenate([p.frame for p in parts]),
        )


def empty_windows() -> Windows:
    return Windows(
        obs=np.zeros((0, OBS_LEN, 3)),
        pred=np.zeros((0, N_PRED, 3)),
        wind=np.zeros((0, OBS_LEN, 2)),
        ids=np.zeros(0),
        start=np.zeros(1, dtype=np.int64),
        scene=[],
        frame=np.zeros(0),
    )


def scene_windows(data: np.ndarray, stride: int = 1, scene_name: str = "") -> Windows:
    """Windows of one scene's rows, exactly as the reference loader forms them."""
    if stride < 1:
        raise ValueError("stride must be >= 1")
    if len(data) == 0:
        return empty_windows()
    # Reference: frames = sorted unique Frame values; rows grouped per frame in file order.
    order = np.argsort(data[:, 0], kind="stable")
    rows = data[order]
    frames, frame_index = np.unique(rows[:, 0], return_inverse=True)
    n_frames = len(frames)
    num_sequences = int(math.ceil((n_frames - SEQ_LEN + 1) / stride))
    # The reference loops idx over range(0, num_sequences*stride + 1, stride); starts past
    # n_frames - SEQ_LEN cannot hold a complete agent, so they produce nothing.
    starts = [s for s in range(0, num_sequences * stride + 1, stride) if s + SEQ_LEN <= n_frames]
    if not starts:
        return empty_windows()
    start_set = set(starts)

    # Per window start: list of (agent id, agent rows) kept.
    kept: dict = {}
    for agent_id in np.unique(rows[:, 1]):
        sel = np.nonzero(rows[:, 1] == agent_id)[0]
        agent_rows = rows[sel]
        fi = frame_index[sel]  # sorted (rows sorted by frame)
        present = set(fi.tolist())
        for s in sorted(present):
            if s not in start_set or (s + SEQ_LEN - 1) not in present:
                continue
            lo = np.searchsorted(fi, s, side="left")
            hi = np.searchsorted(fi, s + SEQ_LEN - 1, side="right")
            seq = agent_rows[lo:hi]
            # Reference: obs = rows[:11], pred = rows[20::10]; it drops the agent unless
            # that gives exactly 11 + 12 columns (row count 121..140).
            pred_rows = seq[OBS_LEN + PRED_STEP - 1 :: PRED_STEP]
            if len(seq) < OBS_LEN or len(pred_rows) != N_PRED:
                continue
            kept.setdefault(s, []).append((agent_id, seq[:OBS_LEN], pred_rows))

    obs, pred, wind, ids, counts, frame0 = [], [], [], [], [], []
    for s in sorted(kept):
        agents = sorted(kept[s], key=lambda item: item[0])
        for agent_id, o, p in agents:
            obs.append(o[:, 2:5])
            wind.append(o[:, 5:7])
            pred.append(p[:, 2:5])
            ids.append(agent_id)
        counts.append(len(agents))
        frame0.append(frames[s])
    return Windows(
        obs=np.asarray(obs).reshape(-1, OBS_LEN, 3),
        pred=np.asarray(pred).reshape(-1, N_PRED, 3),
        wind=np.asarray(wind).reshape(-1, OBS_LEN, 2),
        ids=np.asarray(ids),
        start=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
        scene=[scene_name] * len(counts),
        frame=np.asarray(frame0, dtype=np.float64),
    )


def scene_files(directory: str) -> list:
    return sorted(
        (os.path.join(directory, name) for name in os.listdir(directory) if name.endswith(".txt")),
        key=lambda p: (len(os.path.basename(p)), os.path.basename(p)),
    )


def load_windows(paths, stride: int = 1, progress: bool = False) -> Windows:
    """Windows of every scene file in `paths` (files or directories)."""
    files = []
    for p in [paths] if isinstance(paths, str) else paths:
        files.extend(scene_files(p) if os.path.isdir(p) else [p])
    parts = []
    for i, path in enumerate(files):
        parts.append(scene_windows(read_scene(path), stride, scene_name=path))
        if progress and (i % 20 == 0 or i + 1 == len(files)):
            print(f"\rloading {i + 1}/{len(files)} scene files", end="", flush=True)
    if progress:
        print()
    return Windows.concat(parts)


def split_dir(root: str, split: str, part: str) -> str:
    return os.path.join(root, split, part)


def train_val_split(windows: Windows, val_fraction: float, seed: int):
    """Carve a validation part out of train by whole scene files, so no window of a
    validation scene overlaps a training window."""
    scenes = sorted(set(windows.scene))
    rng = np.random.default_rng(seed)
    rng.shuffle(scenes)
    n_val = max(1, int(round(len(scenes) * val_fraction))) if len(scenes) > 1 else 0
    val_scenes = set(scenes[:n_val])
    is_val = np.array([s in val_scenes for s in windows.scene], dtype=bool)
    return windows.subset(np.nonzero(~is_val)[0]), windows.subset(np.nonzero(is_val)[0])
