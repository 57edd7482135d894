"""Keyframe tracks for meshcat's animation panel, with times and values as Float32Arrays."""

from __future__ import annotations

from typing import Any

import numpy as np
import umsgpack

_F32_EXT = 0x17  # meshcat's msgpack extension code for a Float32Array


def _f32(arr: np.ndarray) -> umsgpack.Ext:
    """A float array as msgpack extension that meshcat's viewer decodes into a Float32Array."""
    return umsgpack.Ext(_F32_EXT, np.ascontiguousarray(arr, dtype="<f4").tobytes())


class _Animation:
    """Keyframe tracks per scene path, lowered like ``meshcat.animation.Animation`` but with
    compact ``times`` / ``values`` Float32Arrays (three.js ``KeyframeTrack`` JSON)."""

    def __init__(self, fps: float, n_frames: int) -> None:
        self.fps = fps
        self.duration_s = max(n_frames - 1, 1) / fps
        self.frames = np.arange(n_frames, dtype=float)
        self.clips: dict[str, list[dict[str, Any]]] = {}

    def track(self, path: str, prop: str, jstype: str, values: Any,
              frames: np.ndarray | None = None) -> None:
        """Add a track: ``prop`` is ``position`` / ``quaternion`` / ``scale`` / ``visible``;
        values (F, k) floats, or a list of bools with their ``frames``."""
        times = self.frames if frames is None else np.asarray(frames, dtype=float)
        vals = values if isinstance(values, list) else _f32(np.asarray(values).reshape(-1))
        self.clips.setdefault(path, []).append(
            {"name": "." + prop, "type": jstype,
             "times": _f32(times), "values": vals})

    def lower(self) -> list[dict[str, Any]]:
        return [{"path": path, "clip": {"fps": self.fps, "name": "default",
                                        "duration": self.duration_s, "tracks": tracks}}
                for path, tracks in self.clips.items()]
