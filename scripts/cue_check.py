#!/usr/bin/env python3
"""How much the paper's two extra cues could help on a track store (numpy only).

For every window of TAU past + DELTA future frames (consecutive frames, as fvl's windows):
  ego cue   share of windows whose future ego yaw change |yaw(t+DELTA) - yaw(t)| exceeds 0.05 rad,
            and whose ego speed changes by more than 2 m/s within the horizon;
  flow cue  the ConstAccel baseline (models/baselines.cpp) predicts the box centre at t+DELTA; a
            ridge regression of its residual on the flow feature O_t (5x5x2, minus the box's last
            velocity), fitted on the train videos and scored on the test videos: the share of
            the residual's variance the flow explains (R^2 > 0: information beyond the box history).
            The same regression on the planned ego-motion (yaw and position at t+1..t+DELTA in the
            frame of t) measures the ego cue the same way.

Usage: scripts/cue_check.py STORE [--past 10] [--future 10]
"""
import argparse
import json
import os
import sys

import numpy as np


def load(store):
    meta = json.load(open(os.path.join(store, "store.json")))
    split = {v["name"]: v.get("split", "train") for v in meta["videos"]}
    tracks = []
    for t in meta["tracks"]:
        a = np.load(os.path.join(store, t["file"]))
        tracks.append((t["video"], a))
    return split, tracks


def windows(tracks, past, future):
    """Yields (video, frames index slice start) for runs of consecutive frames."""
    for video, a in tracks:
        f = a["frame_id"]
        n = len(f)
        run = 0
        for i in range(n):
            run = run + 1 if i > 0 and f[i] == f[i - 1] + 1 else 1
            if run >= past + future:
                yield video, a, i - (past + future) + 1


def ridge_r2(Xtr, ytr, Xte, yte, lam=1.0):
    mu, sd = Xtr.mean(0), Xtr.std(0) + 1e-9
    Xtr, Xte = (Xtr - mu) / sd, (Xte - mu) / sd
    Xtr = np.hstack([Xtr, np.ones((len(Xtr), 1))])
    Xte = np.hstack([Xte, np.ones((len(Xte), 1))])
    w = np.linalg.solve(Xtr.T @ Xtr + lam * np.eye(Xtr.shape[1]), Xtr.T @ ytr)
    res = yte - Xte @ w
    return 1 - (res ** 2).sum() / ((yte - yte.mean(0)) ** 2).sum()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("store")
    ap.add_argument("--past", type=int, default=10)
    ap.add_argument("--future", type=int, default=10)
    ap.add_argument("--fps", type=float, default=10)
    args = ap.parse_args()
    split, tracks = load(args.store)
    P, D = args.past, args.future
    rows = {"train": [], "test": []}
    yaw_big = speed_big = total = 0
    for video, a, s in windows(tracks, P, D):
        box = a["bbox"][s:s + P + D].astype(np.float64)
        ego = a["ego_motion"][s:s + P + D]
        t = P - 1
        # ConstAccel on the centre (cx, cy), as models/baselines.cpp.
        past = box[:P, :2]
        vel = np.diff(past, axis=0)
        v, acc = vel.mean(0), np.diff(vel, axis=0).mean(0)
        pred = past[-1] + v * D + 0.5 * acc * D * D
        resid = box[-1, :2] - pred
        # Ego: yaw change and the speed profile over the horizon.
        dyaw = np.angle(np.exp(1j * (ego[-1, 0] - ego[t, 0])))
        pos = ego[:, 1:]
        speed = np.linalg.norm(np.diff(pos, axis=0), axis=1) * args.fps  # speed[k]: frame k -> k+1
        dv = np.abs(speed[t:] - speed[t - 1]).max()
        total += 1
        yaw_big += abs(dyaw) > 0.05
        speed_big += dv > 2.0
        # Planned ego-motion in the frame of t (what XE is given).
        c, sn = np.cos(ego[t, 0]), np.sin(ego[t, 0])
        d = pos[t + 1:] - pos[t]
        fx = c * d[:, 0] + sn * d[:, 1]
        fz = -sn * d[:, 0] + c * d[:, 1]
        fyaw = np.angle(np.exp(1j * (ego[t + 1:, 0] - ego[t, 0])))
        ego_feat = np.concatenate([fyaw, fx, fz])
        flow = a["flow"][s + t].reshape(-1, 2).astype(np.float64) - (box[t, :2] - box[t - 1, :2])
        rows[split[video]].append((resid, flow.ravel(), ego_feat, box[t, 2]))
    if total == 0:
        sys.exit("no windows")
    print(f"{total} windows of {P}+{D} frames")
    print(f"ego cue: |future ego yaw change| > 0.05 rad in {100 * yaw_big / total:.1f}% of windows; "
          f"ego speed change > 2 m/s within the horizon in {100 * speed_big / total:.1f}%")
    if not rows["train"] or not rows["test"]:
        return
    def arr(side, k):
        return np.array([r[k] for r in rows[side]])
    ytr, yte = arr("train", 0), arr("test", 0)
    for name, k in (("flow O_t", 1), ("planned ego-motion", 2)):
        r2 = ridge_r2(arr("train", k), ytr, arr("test", k), yte)
        print(f"{name:18s} explains {100 * r2:5.1f}% of the ConstAccel residual variance at t+{D} (test windows)")
    # Plain correlation of the mean flow minus the last box velocity with the residual (x).
    fl = arr("test", 1).reshape(len(yte), -1, 2).mean(1)
    print(f"corr(mean flow u - last box du, residual x) = {np.corrcoef(fl[:, 0], yte[:, 0])[0, 1]:.3f}; "
          f"(v, y) = {np.corrcoef(fl[:, 1], yte[:, 1])[0, 1]:.3f}")


if __name__ == "__main__":
    main()
