"""The mesh files of a robot's visuals, checked and read for a replay page.

A replay page (the static HTML, a notebook cell, the live viewer) carries only what it draws.
Every mesh file a URDF visual names (STL, OBJ, COLLADA ``.dae``) is read into vertices and faces
(:class:`bracing.replay.mesh_files.SafeMesh`; COLLADA by :mod:`bracing.replay.collada`) and drawn
from them (:func:`mesh_object`); no file is passed on as it is, so neither a COLLADA comment nor
a file that a mesh merely names reaches a page.

Caps (docs/assumptions.md), each refused in one line that names the mesh and the cap, never
decimated: a mesh file over :data:`MAX_MESH_FILE_BYTES`, a robot whose distinct mesh files come
to more than :data:`MAX_MESH_FILES_BYTES` (both from the file sizes, before any file is read:
:func:`check_mesh_files`), a mesh of more than :data:`MAX_MESH_TRIANGLES` triangles, and a page
whose meshes come to more than :data:`MAX_PAGE_MESH_BYTES` (:class:`PageMeshes`). A file is
never read past its cap. The URDF's mesh scale stays in the scene node's transform, as
Pinocchio's visualiser puts it.

Units: positions [m], sizes [bytes].
"""

from __future__ import annotations

import base64
import os
import stat
import sys
from collections import OrderedDict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import meshcat.geometry as mg
import numpy as np
import umsgpack

from bracing.replay.collada import read_dae
from bracing.replay.mesh_files import (
    MAX_MESH_FILE_BYTES,
    MAX_MESH_TRIANGLES,
    MAX_TEXTURE_BYTES,
    MB,
    MeshFormatError,
    MeshMaterial,
    SafeMesh,
    Texture,
    in_mb,
    parse_xml,
    printable,
    read_obj,
    read_stl,
)
from bracing.replay.run import ReplayError

#: the distinct mesh files of one robot may come to this much [bytes]
MAX_MESH_FILES_BYTES = 128 * MB
#: the meshes (vertex and index arrays, texture images) one page may embed [bytes]
MAX_PAGE_MESH_BYTES = 128 * MB
#: the mesh formats read here (Pinocchio's visualiser draws these from their files)
MESH_SUFFIXES = (".dae", ".obj", ".stl")
#: key that marks a lowered geometry whose arrays a static page stores once (bracing.replay.html)
PACKED = "bracing_packed"

__all__ = ["MAX_MESH_FILES_BYTES", "MAX_MESH_FILE_BYTES", "MAX_MESH_TRIANGLES",
           "MAX_PAGE_MESH_BYTES", "MAX_TEXTURE_BYTES", "MESH_SUFFIXES", "PACKED", "MeshObject",
           "MeshRef", "PageMeshes", "SafeMesh", "check_mesh_files", "load_mesh", "mesh_object",
           "resolve_mesh_path", "visual_mesh_refs"]


# ------------------------------------------------------------------------ the URDF's meshes
@dataclass(frozen=True)
class MeshRef:
    """One URDF visual that draws a mesh file.

    Attributes:
        link: the link the visual belongs to.
        geometry: Pinocchio's name of the visual (``<link>_<k>``, k counting the link's visuals).
        filename: the ``<mesh filename>`` as the URDF writes it.
        path: the file it names, found as Pinocchio finds it (None: no such file).
    """

    link: str
    geometry: str
    filename: str
    path: Path | None

    @property
    def where(self) -> str:
        """How a message names this mesh: its file, its link and its visual."""
        shown = self.path if self.path is not None else self.filename
        return f"mesh '{printable(str(shown), 160)}' (link '{self.link}', visual {self.geometry})"


def _search_dirs(package_dirs: Sequence[Path]) -> list[str]:
    dirs = [str(d) for d in package_dirs]
    dirs += [d for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
    dirs += [os.path.join(d, "share")
             for d in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if d]
    return dirs


def resolve_mesh_path(filename: str, package_dirs: Sequence[Path]) -> Path | None:
    """The file a URDF ``<mesh filename>`` names, found as Pinocchio 4.1 finds it:
    ``package://P`` and a relative ``P`` under each package folder, then under each folder of
    ``ROS_PACKAGE_PATH`` and each ``AMENT_PREFIX_PATH``/share; ``file://P`` and an absolute
    path as they are. None when there is no such file (Pinocchio then refuses the URDF)."""
    scheme, sep, rest = filename.partition("://")
    if sep and scheme == "file":
        return Path(rest) if os.path.exists(rest) else None
    if sep and scheme != "package":
        return None
    name = rest if sep else filename
    if not sep and os.path.isabs(name):
        return Path(name) if os.path.exists(name) else None
    for folder in _search_dirs(package_dirs):
        candidate = os.path.join(folder, name)
        if os.path.exists(candidate):
            return Path(candidate)
    return None


def visual_mesh_refs(urdf_path: Path, package_dirs: Sequence[Path]) -> list[MeshRef]:
    """Every visual of the URDF that draws a mesh file (in Pinocchio's order and names)."""
    try:
        root = parse_xml(urdf_path.read_bytes())
    except OSError as exc:
        raise ReplayError(f"robot: cannot read {urdf_path} ({exc.strerror or exc})") from None
    except MeshFormatError as exc:
        raise ReplayError(f"robot: URDF {urdf_path}: {exc}") from None
    refs = []
    for link in root.findall("link"):
        name = link.get("name", "")
        for k, visual in enumerate(link.findall("visual")):
            mesh = visual.find("geometry/mesh")
            if mesh is not None:
                filename = mesh.get("filename", "")
                refs.append(MeshRef(name, f"{name}_{k}", filename,
                                    resolve_mesh_path(filename, package_dirs)))
    return refs


def check_mesh_files(refs: Iterable[MeshRef]) -> None:
    """Refuse, before any is read, a mesh that is no regular file or is larger than
    :data:`MAX_MESH_FILE_BYTES`, and a robot whose distinct mesh files come to more than
    :data:`MAX_MESH_FILES_BYTES` (sizes from the file system)."""
    sizes: dict[str, tuple[int, MeshRef]] = {}
    for ref in refs:
        if ref.path is None:
            continue  # Pinocchio names the missing file
        real = os.path.realpath(ref.path)
        try:
            st = os.stat(real)
        except OSError as exc:
            raise ReplayError(f"replay: {ref.where} cannot be read "
                              f"({exc.strerror or exc})") from None
        if not stat.S_ISREG(st.st_mode):
            raise ReplayError(f"replay: {ref.where} is not a regular file")
        if st.st_size > MAX_MESH_FILE_BYTES:
            raise ReplayError(
                f"replay: {ref.where} is {in_mb(st.st_size)}, over the cap of "
                f"{in_mb(MAX_MESH_FILE_BYTES)} per mesh file that a replay page embeds; point the "
                "visual at a lighter mesh (decimate it)")
        sizes[real] = (st.st_size, ref)
    total = sum(size for size, _ in sizes.values())
    if total > MAX_MESH_FILES_BYTES:
        size, largest = max(sizes.values(), key=lambda item: item[0])
        raise ReplayError(
            f"replay: the robot's {len(sizes)} mesh files come to {in_mb(total)}, over the cap of "
            f"{in_mb(MAX_MESH_FILES_BYTES)} a replay page embeds (largest: {largest.where}, "
            f"{in_mb(size)})")


# ---------------------------------------------------------------------------- the loader
_CACHE: OrderedDict[tuple[str, int, int], SafeMesh] = OrderedDict()
_CACHE_MAX = 64  # meshes kept (a Panda has 10 files, a UR5 7)
_READERS: dict[str, Callable[[bytes, Path], SafeMesh]] = {
    ".stl": lambda data, folder: read_stl(data), ".obj": lambda data, folder: read_obj(data),
    ".dae": read_dae}


def load_mesh(path: Path, where: str) -> SafeMesh:
    """Read a mesh file (STL, OBJ, DAE; by its suffix) into a :class:`SafeMesh`; the last
    meshes read are kept, keyed by the file, its size and its modification time.

    Args:
        path: the mesh file.
        where: how messages name it (:attr:`MeshRef.where`).

    Raises:
        ReplayError: one line naming ``where``: the file is over its cap, unreadable, or does
            not parse.
    """
    real = os.path.realpath(path)
    try:
        st = os.stat(real)
    except OSError as exc:
        raise ReplayError(f"replay: {where} cannot be read ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        raise ReplayError(f"replay: {where} is not a regular file")
    if st.st_size > MAX_MESH_FILE_BYTES:
        raise ReplayError(f"replay: {where} is {in_mb(st.st_size)}, over the cap of "
                          f"{in_mb(MAX_MESH_FILE_BYTES)} per mesh file that a replay page embeds")
    key = (real, st.st_size, st.st_mtime_ns)
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    suffix = Path(real).suffix.lower() if Path(real).suffix else Path(path).suffix.lower()
    reader = _READERS.get(suffix) or _READERS.get(Path(path).suffix.lower())
    if reader is None:
        raise ReplayError(f"replay: {where}: a replay draws {', '.join(MESH_SUFFIXES)} meshes, "
                          f"not '{Path(path).suffix}'")
    try:
        with open(real, "rb") as f:
            data = f.read(MAX_MESH_FILE_BYTES + 1)  # never past the cap, even if it grew
        if len(data) > MAX_MESH_FILE_BYTES:
            raise MeshFormatError(f"it grew past the cap of {in_mb(MAX_MESH_FILE_BYTES)}")
        mesh = reader(data, Path(real).parent)
    except OSError as exc:
        raise ReplayError(f"replay: {where} cannot be read ({exc.strerror or exc})") from None
    except MeshFormatError as exc:
        raise ReplayError(f"replay: {where} does not load: {exc}") from None
    except (ValueError, IndexError, TypeError, KeyError, MemoryError) as exc:
        raise ReplayError(f"replay: {where} does not load: {type(exc).__name__}: "
                          f"{printable(str(exc))}") from None
    _CACHE[key] = mesh
    while len(_CACHE) > _CACHE_MAX:
        _CACHE.popitem(last=False)
    return mesh


# ------------------------------------------------------------------------ a page's budget
class PageMeshes:
    """The meshes one page (or one live scene) embeds: their total is capped at
    :data:`MAX_PAGE_MESH_BYTES`, and the textures they left out are reported once."""

    def __init__(self) -> None:
        self._seen: dict[int, int] = {}
        self.total_bytes = 0
        self._dropped: dict[str, None] = {}

    def add(self, mesh: SafeMesh, where: str) -> None:
        """Count a mesh once (a twin's copy or a second finger adds nothing)."""
        if id(mesh) in self._seen:
            return
        self._seen[id(mesh)] = mesh.nbytes
        self.total_bytes += mesh.nbytes
        if self.total_bytes > MAX_PAGE_MESH_BYTES:
            raise ReplayError(
                f"replay: the page's meshes come to {in_mb(self.total_bytes)} with {where} "
                f"({in_mb(mesh.nbytes)}), over the cap of {in_mb(MAX_PAGE_MESH_BYTES)} per page")
        for item in mesh.dropped:
            self._dropped[f"{where.split(' (', 1)[0]}: {item}"] = None

    def report(self, stream: Any = None) -> str | None:
        """Write one line to stderr naming the textures left out (None if there were none)."""
        if not self._dropped:
            return None
        items = list(self._dropped)
        shown = "; ".join(items[:4]) + (f"; and {len(items) - 4} more" if len(items) > 4 else "")
        line = (f"bracing: warning: replay: {len(items)} texture image(s) left out (a page takes "
                f"only PNG or JPEG images inside the mesh's own folder): {shown}")
        (stream or sys.stderr).write(line + "\n")
        return line


# ------------------------------------------------------------------------ meshcat objects
def _hex(rgb: Sequence[float]) -> int:
    r, g, b = (round(float(np.clip(c, 0.0, 1.0)) * 255) for c in rgb[:3])
    return r * 256**2 + g * 256 + b


#: three.js typed arrays and their msgpack extension codes (msgpack-lite's, as meshcat's viewer
#: decodes them)
_TYPED = {np.dtype(np.int8): ("Int8Array", 0x11), np.dtype(np.uint16): ("Uint16Array", 0x14),
          np.dtype(np.uint32): ("Uint32Array", 0x16), np.dtype(np.float32): ("Float32Array", 0x17)}


def _array(values: np.ndarray, item_size: int, dtype: type[np.generic], *,
           normalized: bool = False) -> dict[str, Any]:
    """A three.js BufferAttribute: little-endian values as a msgpack extension. Normals are
    int8 with ``normalized`` (three.js reads v / 127: 0.5 degrees at most off)."""
    typename, code = _TYPED[np.dtype(dtype)]
    data = np.ascontiguousarray(values, dtype=np.dtype(dtype).newbyteorder("<")).tobytes()
    return {"itemSize": item_size, "type": typename, "normalized": normalized,
            "array": umsgpack.Ext(code, data)}


class MeshGeometry(mg.Geometry):
    """A :class:`SafeMesh` as a three.js BufferGeometry (position, normal, uv, index, groups)."""

    def __init__(self, mesh: SafeMesh) -> None:
        super().__init__()
        self.mesh = mesh

    def lower(self, object_data: Any) -> dict[str, Any]:
        m = self.mesh
        attributes = {"position": _array(m.positions, 3, np.float32)}
        if m.uvs is not None:
            attributes["uv"] = _array(m.uvs, 2, np.float32)
        attributes["normal"] = _array(np.round(m.normals * 127.0), 3, np.int8, normalized=True)
        index_type = np.uint16 if len(m.positions) <= 65536 else np.uint32
        data: dict[str, Any] = {"attributes": attributes, "index": _array(m.index, 1, index_type)}
        if len(m.groups) > 1:
            data["groups"] = [{"start": s, "count": n, "materialIndex": k}
                              for s, n, k in m.groups]
        return {"uuid": self.uuid, "type": "BufferGeometry", "data": data, PACKED: True}


class _Image(mg.Image):
    def __init__(self, texture: Texture) -> None:
        super().__init__()
        self.texture = texture

    def lower(self, object_data: Any) -> dict[str, Any]:
        return {"uuid": self.uuid, "url": f"data:{self.texture.mime};base64,"
                                          f"{base64.b64encode(self.texture.data).decode('ascii')}"}


def collada_material(material: MeshMaterial, *, textured: bool = True) -> mg.Material:
    """A COLLADA material as three.js' ColladaLoader builds it (FrontSide unless
    double-sided; shininess left at three.js' default unless given); its texture only if
    ``textured`` (the mesh has texture coordinates)."""
    kind = {"phong": mg.MeshPhongMaterial, "lambert": mg.MeshLambertMaterial}.get(
        material.kind, mg.MeshBasicMaterial)
    extra: dict[str, Any] = {}
    if material.specular is not None:
        extra["specular"] = _hex(material.specular)
    if material.emissive is not None:
        extra["emissive"] = _hex(material.emissive)
    if material.shininess is not None:
        extra["shininess"] = material.shininess
    texture = None
    if material.texture is not None and textured:
        texture = mg.ImageTexture(_Image(material.texture), wrap=[1000, 1000])  # repeat
    return kind(color=_hex(material.color), opacity=material.opacity,
                transparent=material.opacity < 1.0, side=2 if material.double_sided else 0,
                map=texture, **extra)


class MeshObject(mg.Mesh):
    """A three.js Mesh of a :class:`SafeMesh` with one material per group."""

    def __init__(self, mesh: SafeMesh, materials: Sequence[mg.Material]) -> None:
        super().__init__(MeshGeometry(mesh), materials[0])
        self.materials = list(materials)

    def lower(self) -> dict[str, Any]:
        data: dict[str, Any] = {
            "metadata": {"version": 4.5, "type": "Object"}, "geometries": [], "materials": [],
            "object": {"uuid": self.uuid, "type": "Mesh", "geometry": self.geometry.uuid,
                       "material": (self.materials[0].uuid if len(self.materials) == 1
                                    else [m.uuid for m in self.materials]),
                       "matrix": [float(x) for x in np.eye(4).ravel()]}}
        self.geometry.lower_in_object(data)
        for material in {id(m): m for m in self.materials}.values():
            material.lower_in_object(data)
        return data


def mesh_object(mesh: SafeMesh, visual_material: mg.Material, *,
                use_file_materials: bool = True) -> MeshObject:
    """The scene object of a mesh: the file's own materials (COLLADA) where it has them and
    ``use_file_materials``, the URDF visual's material everywhere else."""
    slots = max((k for _, _, k in mesh.groups), default=-1) + 1
    if not use_file_materials or not mesh.materials or (
            slots <= 1 and mesh.materials[0] is None):
        return MeshObject(mesh, [visual_material])
    made: dict[int, mg.Material] = {}
    materials = []
    for k in range(max(slots, 1)):
        m = mesh.materials[k] if k < len(mesh.materials) else None
        if m is None:
            materials.append(visual_material)
        else:
            if id(m) not in made:
                made[id(m)] = collada_material(m, textured=mesh.uvs is not None)
            materials.append(made[id(m)])
    return MeshObject(mesh, materials)
