"""The static HTML replay, without a server: recording, :func:`scene_html`, :func:`write_html`,
and :func:`show` for a notebook cell.

The page holds meshcat's viewer script and every scene command (msgpack, base64) and decodes
them in order when it loads: no server, no network.
"""

from __future__ import annotations

import base64
import contextlib
import html
import os
import secrets
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import meshcat
import umsgpack
from meshcat.servers.tree import SceneTree, find_node, walk

from bracing.replay.kinematics import DEFAULT_FPS
from bracing.replay.run import ReplayError, _as_runs
from bracing.replay.scene import ARROW_M_PER_N, build_scene


class _SceneRecorder:
    """Stands in for meshcat's ``ViewerWindow``: keeps the scene tree in process, the way
    meshcat-server does, and writes the static HTML itself (no server process, no ports)."""

    web_url = ""

    def __init__(self) -> None:
        self.tree = SceneTree()
        self.animation: bytes | None = None

    def send(self, command: Any) -> None:
        data = command.lower()
        kind, path = data["type"], [p for p in data["path"].split("/") if p]
        packed = umsgpack.packb(data)
        if kind == "set_animation":
            self.animation = packed
        elif kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_object":
            node = find_node(self.tree, path)
            node.object, node.properties = packed, []
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()

    def commands(self) -> list[bytes]:
        """Every scene command in the order a viewer must apply them (the animation last)."""
        out: list[bytes] = []
        for node in walk(self.tree):
            out.extend(x for x in (node.object, *node.properties, node.transform) if x is not None)
        return out + ([self.animation] if self.animation is not None else [])

    def get_scene(self, title: str = "bracing replay") -> str:
        return _static_html(self.commands(), title)


@lru_cache(maxsize=1)
def _viewer_js() -> str:
    """meshcat's viewer bundle (three.js and the viewer), as meshcat-server embeds it."""
    return (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text(
        encoding="utf-8")


_PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var commands = [
{commands}
  ];
  for (var i = 0; i < commands.length; i++) {{
    var s = atob(commands[i]), b = new Uint8Array(s.length);
    for (var j = 0; j < s.length; j++) b[j] = s.charCodeAt(j);
    viewer.handle_command_bytearray(b);
  }}
}})();
</script>
</body>
</html>
"""


def _static_html(commands: Sequence[bytes], title: str) -> str:
    blobs = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in commands)
    return _PAGE.format(title=html.escape(title), viewer_js=_viewer_js(), commands=blobs)


def scene_html(runs: Any, fps: float = DEFAULT_FPS, *, arrow_m_per_n: float = ARROW_M_PER_N,
               title: str | None = None) -> str:
    """The self-contained HTML replay of one run or several side by side (:func:`build_scene`)."""
    recorder = _SceneRecorder()
    vis = meshcat.Visualizer(window=recorder)
    run_list = _as_runs(runs)
    build_scene(vis, run_list, fps, arrow_m_per_n=arrow_m_per_n)
    return recorder.get_scene(title or " | ".join(r.label for r in run_list))


def _write_atomic(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder and os.replace."""
    path = Path(path).expanduser()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, "x", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path


def write_html(runs: Any, path: str | os.PathLike[str], fps: float = DEFAULT_FPS, *,
               arrow_m_per_n: float = ARROW_M_PER_N) -> Path:
    """Write the static HTML replay to ``path`` (atomically: the file is whole or untouched).

    Returns:
        The path written.
    """
    text = scene_html(runs, fps, arrow_m_per_n=arrow_m_per_n)
    try:
        return _write_atomic(Path(path), text)
    except OSError as exc:
        raise ReplayError(f"replay: cannot write {path} ({exc.strerror or exc})") from None


@dataclass(frozen=True)
class ReplayView:
    """A replay for a notebook cell: the static HTML in an iframe (``srcdoc``), no server.

    Attributes:
        html: the self-contained replay page.
        height_px: height of the iframe [px].
    """

    html: str
    height_px: int = 480

    def _repr_html_(self) -> str:
        srcdoc = self.html.replace("&", "&amp;").replace('"', "&quot;")
        return (f'<div style="height: {self.height_px}px; width: 100%; resize: both; '
                f'overflow: hidden"><iframe srcdoc="{srcdoc}" style="width: 100%; height: 100%; '
                'border: none"></iframe></div>')

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the page to ``path`` (atomically)."""
        return _write_atomic(Path(path), self.html)


def show(runs: Any, fps: float = DEFAULT_FPS, *, height_px: int = 480,
         arrow_m_per_n: float = ARROW_M_PER_N) -> ReplayView:
    """Replay one run (or several side by side) in a notebook cell: ``bracing.replay.show(run)``.

    Args:
        runs: a :class:`ReplayRun`, an output folder, a simulation result, or a sequence of them.
        fps: replay frame rate [1/s].
        height_px: height of the cell's viewer [px].
        arrow_m_per_n: brace-force arrow length per newton [m/N].
    """
    return ReplayView(scene_html(runs, fps, arrow_m_per_n=arrow_m_per_n), height_px)
