#!/usr/bin/env python3
"""Convert the published HEV-I features into an fvl track store.

Usage:
    hevi_to_store.py HEVI_DIR STORE_DIR [--train-dir train] [--val-dir val] [--replace]

Needs python3 and numpy only (Debian: python3-numpy; with pyenv or a venv on PATH, run it with
/usr/bin/python3 if that is the Python that has numpy).

Input (Honda's HEV-I feature release, as used by the paper's authors): HEVI_DIR/train/ and
HEVI_DIR/val/, one Python pickle per track named `<video>_<trackid>.pkl` (the video name may
itself contain underscores: the track id is after the last one), each a dict with
    frame_id    (N,)        frame numbers (integers, or floats with integral values)
    bbox        (N, 4)      [cx, cy, w, h], pixels of the 1280 x 640 images
    flow        (N, 5, 5, 2) ROI-pooled optical flow (u, v) per cell, pixels per frame;
                             (N, 50) is accepted and read as the same row-major layout
    ego_motion  (N, 3)      [yaw, x, z], the camera's pose from ORB-SLAM2 at each frame
Other keys are ignored. `flow` and `ego_motion` may be missing (the store then omits them).
Python 2 pickles are read too (encoding latin1). Unpickling is restricted to numpy arrays and
plain containers, so a pickle cannot run code.

Output (the track store of src/fvl/data/store.hpp, format "fvl-track-store" version 1):
    STORE_DIR/store.json    {"format": "fvl-track-store", "version": 1,
                             "videos": [{"name", "width": 1280, "height": 640, "fps": 10,
                                         "source": "hevi", "split": "train" | "test",
                                         "flow_convention": "hevi-published"}, ...],
                             "tracks": [{"file": "tracks/<video>_<id:06d>.npz", "video", "id",
                                         "label": "", "frames": N, "flow": bool, "ego": bool}, ...]}
    STORE_DIR/tracks/<video>_<id 6 digits>.npz
                            frame_id int64 (N,), bbox float32 (N, 4), flow float32 (N, 5, 5, 2),
                            ego_motion float64 (N, 3)
train/ becomes split "train", val/ split "test" (the paper reports on HEV-I's validation part).
The store is built in a staging folder beside STORE_DIR and swapped in when complete, so an
error leaves STORE_DIR as it was. An existing store is replaced only with --replace.

Ego-motion conventions. ORB-SLAM2 gives Tcw, world -> camera, in OpenCV's camera axes (x right,
y down, z forward; the world is the first camera frame). The authors' data preparation stores
[yaw, x, z] with (x, y, z) = inv(Tcw) [0, 0, 0, 1], the camera centre in the world, and
yaw = atan2(-R[2,0], sqrt(R[0,0]^2 + R[1,0]^2)) of R = Rcw ("ccw is positive"). fvl's Pose2 is
the paper's frame: x forward, z right, yaw positive to the left. Hence
    x_fvl = z_hevi (forward),   z_fvl = x_hevi (right),   yaw_fvl = yaw_hevi.
The yaw sign, checked: a camera turned left (counter-clockwise seen from above) by t has its
forward axis at Rwc [0, 0, 1] = (-sin t, 0, cos t) in the world, so Rwc = Ry(-t) and Rcw = Ry(t)
with Ry(p) = [[cos p, 0, sin p], [0, 1, 0], [-sin p, 0, cos p]]; then R[2,0] = -sin t and
yaw = atan2(sin t, |cos t|) = t > 0: HEV-I's yaw is positive to the left, like fvl's. In fvl that
pose's forward axis, R(t) [1, 0] = (cos t, -sin t), also points left (-z): the same pose.
Caveats of the data, passed on as they are: that yaw formula folds angles beyond +-90 degrees
(a 120 degree turn reads as 60; the script warns when a track comes within 5 degrees of the fold),
and monocular ORB-SLAM2 has no metric scale, so x and z are in map units, not metres.

Exit status: 0 done, 2 bad input (the message names the file and the key or row), 1 other errors.
"""

import argparse
import json
import math
import os
import pickle
import re
import shutil
import sys

try:
    import numpy as np
except ImportError:  # pragma: no cover - depends on the machine
    sys.stderr.write("hevi_to_store.py: needs numpy (Debian: apt-get install python3-numpy; "
                     "run it with /usr/bin/python3 if another python3 comes first on PATH)\n")
    sys.exit(1)

WIDTH, HEIGHT, FPS, SOURCE = 1280, 640, 10.0, "hevi"
YAW_FOLD_WARN = math.radians(85)
FILE_RE = re.compile(r"^(?P<video>.+)_(?P<id>[0-9]+)\.pkl$")


class InputError(Exception):
    """Bad input; str() reads '<where>: <message>'."""

    def __init__(self, where, message):
        super().__init__(f"{where}: {message}")


class SafeUnpickler(pickle.Unpickler):
    """Rebuilds numpy arrays and plain containers, nothing else."""

    ALLOWED = {
        ("numpy.core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "_reconstruct"),
        ("numpy.core.multiarray", "scalar"), ("numpy._core.multiarray", "scalar"),
        ("numpy.core.numeric", "_frombuffer"), ("numpy._core.numeric", "_frombuffer"),
        ("numpy", "ndarray"), ("numpy", "dtype"),
        ("collections", "OrderedDict"), ("_codecs", "encode"),
        ("builtins", "bytearray"), ("__builtin__", "bytearray"),
    }

    def find_class(self, module, name):
        if (module, name) in self.ALLOWED:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"refusing to load {module}.{name} (only numpy arrays are expected)")


def load_pickle(path):
    try:
        with open(path, "rb") as f:
            return SafeUnpickler(f, encoding="latin1").load()
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, ImportError) as e:
        raise InputError(path, f"not a readable HEV-I pickle: {e}") from None
    except OSError as e:
        raise InputError(path, f"cannot read: {e.strerror}") from None


def as_array(d, key, path, dtype):
    try:
        return np.asarray(d[key], dtype=dtype)
    except (TypeError, ValueError) as e:
        raise InputError(f"{path}:{key}", f"not a numeric array: {e}") from None


def first_bad_row(a):
    """Index of the first row with a NaN or infinity, or None."""
    bad = ~np.isfinite(a.reshape(len(a), -1)).all(axis=1)
    return int(np.argmax(bad)) if bad.any() else None


def read_track(path):
    """One HEV-I pickle -> dict of store arrays (validated), plus warnings."""
    d = load_pickle(path)
    if not isinstance(d, dict):
        raise InputError(path, f"expected a dict of arrays, got {type(d).__name__}")
    for key in ("frame_id", "bbox"):
        if key not in d:
            raise InputError(path, f"missing key '{key}' (keys: {', '.join(map(str, d))})")
    out, warnings = {}, []

    frames = as_array(d, "frame_id", path, np.float64).reshape(-1)
    n = len(frames)
    if n == 0:
        raise InputError(f"{path}:frame_id", "empty track")
    row = first_bad_row(frames.reshape(n, 1))
    if row is not None or not np.all(frames == np.round(frames)):
        bad = row if row is not None else int(np.argmax(frames != np.round(frames)))
        raise InputError(f"{path}:frame_id", f"row {bad}: frame id {frames[bad]!r} is not an integer")
    frames = frames.astype(np.int64)
    steps = np.diff(frames)
    if (steps <= 0).any():
        bad = int(np.argmax(steps <= 0)) + 1
        raise InputError(f"{path}:frame_id", f"row {bad}: frame {frames[bad]} after {frames[bad - 1]}: "
                                              "frame ids must be strictly increasing")
    out["frame_id"] = frames

    def rows(key, shape_tail, dtype, alt_tail=None):
        a = as_array(d, key, path, dtype)
        if alt_tail is not None and a.shape == (n,) + alt_tail:
            a = a.reshape((n,) + shape_tail)
        if a.shape != (n,) + shape_tail:
            want = ", ".join(map(str, (n,) + shape_tail))
            raise InputError(f"{path}:{key}", f"shape {a.shape}, expected ({want}) like frame_id")
        bad = first_bad_row(a)
        if bad is not None:
            raise InputError(f"{path}:{key}", f"row {bad} (frame {frames[bad]}) has a NaN or infinity")
        return a

    bbox = rows("bbox", (4,), np.float64)
    small = (bbox[:, 2] <= 0) | (bbox[:, 3] <= 0)
    if small.any():
        bad = int(np.argmax(small))
        raise InputError(f"{path}:bbox", f"row {bad} (frame {frames[bad]}): box [cx, cy, w, h] = "
                                          f"{bbox[bad].tolist()} has a non-positive size")
    if bbox.max() <= 1.5:
        warnings.append(f"{path}: every box coordinate is <= 1.5: normalised boxes? HEV-I boxes are pixels")
    out["bbox"] = bbox.astype(np.float32)

    if "flow" in d:
        out["flow"] = rows("flow", (5, 5, 2), np.float64, alt_tail=(50,)).astype(np.float32)
    if "ego_motion" in d:
        ego = rows("ego_motion", (3,), np.float64)
        if np.abs(ego[:, 0]).max() > YAW_FOLD_WARN:
            warnings.append(f"{path}: |yaw| reaches {math.degrees(np.abs(ego[:, 0]).max()):.1f} degrees: "
                            "HEV-I's yaw folds beyond 90 degrees")
        # [yaw, x right, z forward] (HEV-I) -> [yaw, x forward, z right] (fvl Pose2).
        out["ego_motion"] = np.stack([ego[:, 0], ego[:, 2], ego[:, 1]], axis=1).astype(np.float64)
    return out, warnings


def collect(hevi_dir, folders):
    """(videos, tracks) from the split folders; tracks are (video, id, split, source path)."""
    video_split, tracks = {}, []
    for folder, split in folders:
        path = os.path.join(hevi_dir, folder)
        if not os.path.isdir(path):
            raise InputError(path, "no such folder (expected HEV-I's train/ and val/)")
        found = []
        for name in os.listdir(path):
            if not name.endswith(".pkl"):
                continue
            m = FILE_RE.match(name)
            full = os.path.join(path, name)
            if not m:
                raise InputError(full, "file name is not <video>_<trackid>.pkl")
            found.append((m.group("video"), int(m.group("id")), split, full))
        for video, tid, split, full in sorted(found):
            if video_split.setdefault(video, split) != split:
                raise InputError(full, f"video '{video}' is in both splits: splits are by video")
            tracks.append((video, tid, split, full))
    if not tracks:
        raise InputError(hevi_dir, "no <video>_<trackid>.pkl files in " + " or ".join(f for f, _ in folders))
    seen = {}
    for video, tid, _, full in tracks:
        if (video, tid) in seen:
            raise InputError(full, f"same video and track id as {seen[(video, tid)]}")
        seen[(video, tid)] = full
    return video_split, tracks


def track_file(video, tid):
    return f"tracks/{video}_{tid:06d}.npz"


def convert(hevi_dir, store_dir, folders, replace=False, log=sys.stderr):
    store_dir = os.path.normpath(store_dir)
    if os.path.exists(store_dir):
        is_store = os.path.isfile(os.path.join(store_dir, "store.json"))
        if not os.path.isdir(store_dir) or (os.listdir(store_dir) and not is_store):
            raise InputError(store_dir, "exists and is not a track store; refusing to replace it")
        if is_store and not replace:
            raise InputError(store_dir, "is already a track store; pass --replace to overwrite it")
    video_split, tracks = collect(hevi_dir, folders)

    parent = os.path.dirname(os.path.abspath(store_dir))
    base = os.path.basename(os.path.abspath(store_dir))
    os.makedirs(parent, exist_ok=True)
    staging = os.path.join(parent, f".{base}.staging-{os.getpid()}")
    old = os.path.join(parent, f".{base}.old-{os.getpid()}")
    shutil.rmtree(staging, ignore_errors=True)
    entries = []
    try:
        os.makedirs(os.path.join(staging, "tracks"))
        for k, (video, tid, split, full) in enumerate(tracks):
            arrays, warnings = read_track(full)
            for w in warnings:
                log.write("warning: " + w + "\n")
            rel = track_file(video, tid)
            with open(os.path.join(staging, rel), "wb") as f:
                np.savez(f, **arrays)
            entries.append({"file": rel, "video": video, "id": tid, "label": "",
                            "frames": int(len(arrays["frame_id"])), "flow": "flow" in arrays,
                            "ego": "ego_motion" in arrays})
            if log.isatty() and ((k + 1) % 200 == 0 or k + 1 == len(tracks)):
                log.write(f"\rhevi_to_store: {k + 1}/{len(tracks)} tracks" + ("\n" if k + 1 == len(tracks) else ""))
        # The authors' own flow features, used as published (fvl's data/track.hpp: kFlowConventionHevi).
        videos = [{"name": v, "width": WIDTH, "height": HEIGHT, "fps": FPS, "source": SOURCE, "split": s,
                   "flow_convention": "hevi-published"}
                  for v, s in sorted(video_split.items())]
        meta = {"format": "fvl-track-store", "version": 1, "videos": videos, "tracks": entries}
        with open(os.path.join(staging, "store.json"), "w", encoding="utf-8") as f:
            json.dump(meta, f, indent=1)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    if os.path.exists(store_dir):
        os.rename(store_dir, old)
    os.rename(staging, store_dir)
    shutil.rmtree(old, ignore_errors=True)
    n_train = sum(1 for _, _, s, _ in tracks if s == "train")
    log.write(f"hevi_to_store: {len(video_split)} videos, {len(tracks)} tracks "
              f"({n_train} train, {len(tracks) - n_train} test) -> {store_dir}\n")
    return meta


def main(argv=None):
    p = argparse.ArgumentParser(description="Convert HEV-I feature pickles into an fvl track store.")
    p.add_argument("hevi_dir", help="folder holding train/ and val/ of <video>_<trackid>.pkl")
    p.add_argument("store_dir", help="track store folder to write")
    p.add_argument("--train-dir", default="train", help="training folder name (split 'train')")
    p.add_argument("--val-dir", default="val", help="validation folder name (split 'test')")
    p.add_argument("--replace", action="store_true", help="replace an existing track store")
    args = p.parse_args(argv)
    try:
        convert(args.hevi_dir, args.store_dir, [(args.train_dir, "train"), (args.val_dir, "test")],
                replace=args.replace)
    except InputError as e:
        sys.stderr.write(f"error: {e}\n")
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
