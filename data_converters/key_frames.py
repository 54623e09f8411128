"""Key-frame timing: the recording's reference second, the key-frame grid and the camera
history / radar sweeps attached to each key frame.

Key frames are picked on a ``key_hz`` UTC grid over the camera span (the nearest camera frame
within a tolerance), with ``num_history`` previous camera frames and the ``num_radar_sweeps``
latest radar sweeps; a candidate whose frames or sweeps are missing is reported with a
message (the converter counts it under a skip reason). Radar sweeps missing from the
stamps (a driver that publishes no empty cloud) are counted by :func:`missing_sweeps`; the
``num_radar_sweeps`` latest sweeps present are stacked as long as the oldest is young
enough. Stamps are integer nanoseconds (:data:`NS` per second).
"""
import numpy as np

NS = 1_000_000_000                   # nanoseconds per second (unit conversion, not a knob)


def reference_ns(cam_stamps, radar_stamps=()) -> int:
    """A recording's reference second (ns): its first camera stamp (else first radar
    stamp, else 0) floored to a whole second; track times are seconds since it."""
    first = (int(cam_stamps[0]) if len(cam_stamps)
             else int(radar_stamps[0]) if len(radar_stamps) else 0)
    return (first // NS) * NS


# ============================================================================ key frames
def key_grid(cam_stamps: np.ndarray, key_hz: float, fps: float, tol_frames: float):
    """Key-frame candidates: the UTC grid of period ``1/key_hz`` over the camera span.
    Returns ``grid_ns`` (K,) int64 and ``cam_idx`` (K,) int: the nearest camera frame within
    ``tol_frames`` frame periods, -1 where none (or where an earlier grid point took it)."""
    cam_stamps = np.asarray(cam_stamps, np.int64)
    if len(cam_stamps) == 0:
        return np.zeros(0, np.int64), np.zeros(0, int)
    period = int(round(NS / key_hz))
    first = -(-int(cam_stamps[0]) // period) * period
    grid = np.arange(first, int(cam_stamps[-1]) + 1, period, dtype=np.int64)
    j = np.searchsorted(cam_stamps, grid)
    lo = np.clip(j - 1, 0, len(cam_stamps) - 1)
    hi = np.clip(j, 0, len(cam_stamps) - 1)
    near = np.where(np.abs(cam_stamps[lo] - grid) <= np.abs(cam_stamps[hi] - grid), lo, hi)
    tol_ns = tol_frames * NS / fps
    idx = np.where(np.abs(cam_stamps[near] - grid) <= tol_ns, near, -1)
    taken = set()
    for k, i in enumerate(idx):
        if i >= 0:
            if i in taken:
                idx[k] = -1
            taken.add(int(i))
    return grid, idx


def select_history(cam_stamps: np.ndarray, idx: int, num: int, stride: int, fps: float,
                   tolerance: float):
    """Indices (num,) of the previous camera frames (newest first) at ``stride`` frames, or
    ``(None, message, bad_stamp)`` when one is missing or a gap exceeds
    ``(stride + tolerance) / fps`` s: ``tolerance`` is in frame periods (< 1), so one
    dropped frame is caught at any stride. Returns ``(indices, None, None)`` on success."""
    out = [idx - stride * (k + 1) for k in range(num)]
    if out and out[-1] < 0:
        avail = idx // stride
        return None, (f'only {avail} previous frame(s) at stride {stride} before the key '
                      f'frame, need {num}'), int(cam_stamps[idx])
    max_gap = (stride + tolerance) / fps
    prev = idx
    for i in out:
        gap = (int(cam_stamps[prev]) - int(cam_stamps[i])) / NS
        if gap > max_gap:
            return None, (f'gap of {gap:.4f} s before camera frame {int(cam_stamps[prev])} '
                          f'exceeds {max_gap:.4f} s (stride {stride} + {tolerance} frames at '
                          f'{fps} fps): a history frame is missing'), int(cam_stamps[prev])
        prev = i
    return out, None, None


def select_radar(radar_stamps: np.ndarray, key_ns: int, num: int, tolerance_s: float,
                 max_age_s: float):
    """Indices (num,) of the latest radar sweeps stamped <= key + ``tolerance_s``, newest
    first, all at most ``max_age_s`` old; else ``(None, message)``."""
    end = np.searchsorted(radar_stamps, key_ns + int(round(tolerance_s * NS)), side='right')
    if end < num:
        return None, f'only {int(end)} radar sweep(s) up to the key time, need {num}'
    idx = list(range(end - 1, end - 1 - num, -1))
    age = (key_ns - int(radar_stamps[idx[-1]])) / NS
    if age > max_age_s:
        return None, (f'oldest of the {num} latest sweeps ({int(radar_stamps[idx[-1]])}) is '
                      f'{age:.3f} s old, more than {max_age_s} s: sweeps missing')
    return idx, None


def missing_sweeps(radar_stamps, radar_hz: float, gap_periods: float) -> int:
    """Radar sweeps missing between consecutive ``radar_stamps`` (sorted ns): each gap of more
    than ``gap_periods`` periods at ``radar_hz`` counts ``round(gap * radar_hz) - 1``.
    Drivers that publish no empty cloud (TI ROS 2) leave such gaps; nothing else tells."""
    st = np.asarray(radar_stamps, np.int64)
    if len(st) < 2 or not radar_hz > 0:
        return 0
    gaps = np.diff(st) / NS * radar_hz                  # in periods
    big = gaps[gaps > gap_periods]
    return int(np.sum(np.maximum(np.round(big).astype(np.int64) - 1, 0)))


__all__ = ['NS', 'reference_ns', 'key_grid', 'select_history', 'select_radar',
           'missing_sweeps']
