"""The static HTML replay, without a server: recording, :func:`scene_html`, :func:`write_html`,
and :func:`show` for a notebook cell.

The page holds meshcat's viewer script, every mesh once (its vertex, normal, texture-coordinate
and index arrays, concatenated, gzip, base64), and every scene command (msgpack, base64). No
mesh file is stored: the meshes are vertices and faces read by :mod:`bracing.replay.meshes`.
When the page loads it inflates the meshes (the browser's ``DecompressionStream``), then applies
the commands in order; a command that draws a mesh names it by its index, and each of its arrays
by a byte range, instead of carrying them, so a mesh that several geometries or runs use (both
Panda fingers, a run and its twin) is stored once. No server, no network.
"""

from __future__ import annotations

import base64
import gzip
import hashlib
import html
import os
import re
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import meshcat
import umsgpack
from meshcat.servers.tree import SceneTree, find_node, walk

from bracing.outputs import GENERATOR, HTML, check_file, write_file
from bracing.replay.kinematics import DEFAULT_FPS
from bracing.replay.meshes import PACKED
from bracing.replay.run import ReplayError, _as_runs
from bracing.replay.scene import ARROW_M_PER_N, build_scene

#: meshcat's mesh-file objects and geometries (a file's text or bytes): never in a page
_MESH_FILE_TYPES = ("_meshfile", "_meshfile_object", "_meshfile_geometry")
#: key of a mesh reference in a stored command (an index into the page's meshes)
MESH_REF = "bracing_mesh"
#: key of an array's byte range [offset, length] in its mesh (replaces its ``array``)
BYTES_REF = "bracing_bytes"
_GZIP_LEVEL = 5  # the Panda's 6.8 MB of mesh arrays: 2.62 MB in 0.4 s (level 1: 2.66 MB; 9: same)


_COMPRESSED: OrderedDict[bytes, str] = OrderedDict()  # sha256 of a mesh -> gzip base64
_COMPRESSED_MAX = 64  # meshes kept (a Panda has 10, a UR5 7)


def _gzip_b64(content: bytes) -> str:
    """A mesh's arrays, gzip-compressed (reproducibly: no time stamp) and base64-encoded; the
    last meshes compressed are kept, so a second page of the same robot costs no compression."""
    digest = hashlib.sha256(content).digest()
    if digest in _COMPRESSED:
        _COMPRESSED.move_to_end(digest)
        return _COMPRESSED[digest]
    text = base64.b64encode(gzip.compress(content, _GZIP_LEVEL, mtime=0)).decode("ascii")
    _COMPRESSED[digest] = text
    while len(_COMPRESSED) > _COMPRESSED_MAX:
        _COMPRESSED.popitem(last=False)
    return text


class _MeshStore:
    """The meshes of one page (their arrays, concatenated), each stored once (keyed by its
    content)."""

    def __init__(self) -> None:
        self._index: dict[bytes, int] = {}
        self.files: list[bytes] = []

    def add(self, content: bytes) -> int:
        """Index of the mesh ``content``, stored at its first use."""
        key = hashlib.sha256(content).digest()
        if key not in self._index:
            self._index[key] = len(self.files)
            self.files.append(content)
        return self._index[key]

    def entries(self) -> list[str]:
        """The page's ``meshes`` array entries: ``["b", gzip base64]``."""
        return [f'["b", "{_gzip_b64(content)}"]' for content in self.files]


class _SceneRecorder:
    """Stands in for meshcat's ``ViewerWindow``: keeps the scene tree in process, the way
    meshcat-server does, and writes the static HTML itself (no server process, no ports).
    Meshes go to a :class:`_MeshStore`; the stored commands refer to them by index. A command
    that would carry a mesh file as it is (meshcat's ``_meshfile_*``) is refused."""

    web_url = ""

    def __init__(self, inline_meshes: bool = False) -> None:
        self.tree = SceneTree()
        self.animation: bytes | None = None
        self.meshes = _MeshStore()
        self.inline_meshes = inline_meshes  # meshcat's own layout: every command its arrays

    def _refer_to_meshes(self, data: dict[str, Any]) -> None:
        """Move each mesh's arrays into the page's mesh store: the geometry keeps its arrays'
        types and sizes, and names its mesh (``MESH_REF``) and each array's bytes in it."""
        obj = data.get("object")
        if not isinstance(obj, dict):
            return
        for item in [obj.get("object"), *(obj.get("geometries") or [])]:
            if isinstance(item, dict) and item.pop(PACKED, False) and not self.inline_meshes:
                arrays = [*item["data"]["attributes"].values(), item["data"]["index"]]
                blob = bytearray()
                for array in arrays:
                    raw = array.pop("array").data
                    array[BYTES_REF] = [len(blob), len(raw)]
                    blob += raw + b"\0" * (-len(raw) % 4)  # each array starts 4-byte aligned
                item[MESH_REF] = self.meshes.add(bytes(blob))

    @staticmethod
    def _refuse_mesh_files(data: dict[str, Any]) -> None:
        obj = data.get("object")
        parts = [obj.get("object"), *(obj.get("geometries") or [])] if isinstance(obj, dict) \
            else []
        for item in parts:
            if isinstance(item, dict) and item.get("type") in _MESH_FILE_TYPES:
                raise ReplayError(f"replay: a mesh file reached the page unconverted "
                                  f"({item.get('format', '?')}); meshes must come from "
                                  "bracing.replay.meshes")

    def send(self, command: Any) -> None:
        data = command.lower()
        kind, path = data["type"], [p for p in data["path"].split("/") if p]
        if kind == "set_object":
            self._refuse_mesh_files(data)
            self._refer_to_meshes(data)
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
        return _static_html(self.commands(), self.meshes.entries(), title)


@lru_cache(maxsize=1)
def _viewer_js() -> str:
    """meshcat's viewer bundle (three.js and the viewer), as meshcat-server embeds it."""
    return (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text(
        encoding="utf-8")


_PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><meta name="generator" content="{generator}"><title>{title}</title>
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
(async function () {{
  var meshes = [
{meshes}
  ];
  var commands = [
{commands}
  ];
  function bytes(b64) {{
    var s = atob(b64), b = new Uint8Array(s.length);
    for (var j = 0; j < s.length; j++) b[j] = s.charCodeAt(j);
    return b;
  }}
  var files = [];
  if (meshes.length && typeof DecompressionStream === "undefined") {{
    document.body.insertAdjacentHTML("afterbegin", '<p style="position: absolute; ' +
      'margin: 1em">This browser cannot inflate the meshes of this page (it has no ' +
      'DecompressionStream); the arm is left out. Chrome 80, Firefox 113 and Safari 16.4 ' +
      'or later can.</p>');
  }} else {{
    files = await Promise.all(meshes.map(async function (m) {{
      var stream = new Blob([bytes(m[1])]).stream().pipeThrough(new DecompressionStream("gzip"));
      return new Uint8Array(await new Response(stream).arrayBuffer());
    }}));
  }}
  var types = {{Float32Array: Float32Array, Uint32Array: Uint32Array, Uint16Array: Uint16Array,
               Int8Array: Int8Array}};
  function fill(a, bytes) {{  // an array's values from its byte range in its mesh
    var T = types[a.type], range = a.{bytes};
    a.array = new T(bytes.buffer, bytes.byteOffset + range[0], range[1] / T.BYTES_PER_ELEMENT);
    delete a.{bytes};
  }}
  var handle = viewer.handle_command;
  viewer.handle_command = function (cmd) {{  // put each referenced mesh back in place
    if (cmd.type === "set_object" && cmd.object) {{
      var parts = [cmd.object.object].concat(cmd.object.geometries || []);
      for (var k = 0; k < parts.length; k++) {{
        var o = parts[k];
        if (!o || o.{ref} === undefined) continue;
        var mesh = files[o.{ref}];
        if (mesh === undefined) return;  // no mesh: leave this geometry out
        for (var name in o.data.attributes) fill(o.data.attributes[name], mesh);
        fill(o.data.index, mesh);
        delete o.{ref};
      }}
    }}
    return handle.call(viewer, cmd);
  }};
  try {{
    for (var i = 0; i < commands.length; i++) viewer.handle_command_bytearray(bytes(commands[i]));
  }} finally {{
    viewer.handle_command = handle;
  }}
}})();
</script>
</body>
</html>
"""


def _static_html(commands: Sequence[bytes], meshes: Sequence[str], title: str) -> str:
    blobs = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in commands)
    return _PAGE.format(title=html.escape(title), generator=html.escape(GENERATOR),
                        viewer_js=_viewer_js(), commands=blobs,
                        meshes=",\n".join(meshes), ref=MESH_REF, bytes=BYTES_REF)


def scene_html(runs: Any, fps: float = DEFAULT_FPS, *, arrow_m_per_n: float = ARROW_M_PER_N,
               title: str | None = None, _inline_meshes: bool = False) -> str:
    """The self-contained HTML replay of one run or several side by side (:func:`build_scene`).

    ``_inline_meshes`` (for the benchmark's baseline) embeds every mesh's arrays in every
    command that draws it, as meshcat's own static HTML does.
    """
    recorder = _SceneRecorder(_inline_meshes)
    vis = meshcat.Visualizer(window=recorder)
    run_list = _as_runs(runs)
    build_scene(vis, run_list, fps, arrow_m_per_n=arrow_m_per_n)
    return recorder.get_scene(title or " | ".join(r.label for r in run_list))


def _write_atomic(path: Path, text: str, flag: str = "replay") -> Path:
    """Write ``text`` to ``path``, whole or not at all, and only over a missing or empty file
    or a page bracing wrote (:func:`bracing.outputs.write_file`)."""
    with write_file(path, HTML, flag) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path).expanduser()


def write_html(runs: Any, path: str | os.PathLike[str], fps: float = DEFAULT_FPS, *,
               arrow_m_per_n: float = ARROW_M_PER_N, flag: str = "replay") -> Path:
    """Write the static HTML replay to ``path`` (atomically: the file is whole or untouched).

    ``path`` must be new, empty, or a page bracing wrote (its ``<meta name="generator">``);
    it is checked before the scene is built. ``flag`` names it in messages.

    Returns:
        The path written.

    Raises:
        OutputRefused: ``path`` is not bracing's, or cannot be written.
    """
    check_file(path, HTML, flag)
    text = scene_html(runs, fps, arrow_m_per_n=arrow_m_per_n)
    return _write_atomic(Path(path), text, flag)


@dataclass(frozen=True, repr=False)
class ReplayView:
    """A replay for a notebook cell: the static HTML in an iframe (``srcdoc``), no server.

    A notebook stores the ``text/html`` form; the plain-text form (``repr``) is one short line,
    not a second copy of the page.

    Attributes:
        html: the self-contained replay page.
        height_px: height of the iframe [px].
    """

    html: str
    height_px: int = 480

    def __repr__(self) -> str:
        title = re.search(r"<title>(.*?)</title>", self.html[:4096], flags=re.S)
        name = html.unescape(title.group(1)) if title else "replay"
        return f"<ReplayView {name!r}: {len(self.html) / 1e6:.2f} MB page>"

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
