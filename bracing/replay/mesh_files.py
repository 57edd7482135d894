"""Mesh files as a replay page draws them: :class:`SafeMesh` (vertices, normals, texture
coordinates, triangles), read from STL and OBJ here and from COLLADA in
:mod:`bracing.replay.collada`, with the caps that bound what one mesh may hold.

Nothing of a file is kept but its geometry (and, for COLLADA, its materials and the texture
images :mod:`bracing.replay.collada` allows). Triangles with two corners at one point are dropped,
as assimp (Pinocchio's loader) drops them; corners that are equal in position, normal and texture
coordinate share one vertex.

Units: positions [m] (as the file gives them), sizes [bytes].
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any
from xml.parsers import expat

import numpy as np

MB = 1_000_000
#: a mesh file larger than this is refused before it is read [bytes]
MAX_MESH_FILE_BYTES = 32 * MB
#: triangles per mesh (all instances of a COLLADA file's geometries together)
MAX_MESH_TRIANGLES = 1_000_000
#: a texture image larger than this is left out [bytes]
MAX_TEXTURE_BYTES = 8 * MB


class MeshFormatError(ValueError):
    """A mesh file that does not parse; the loader adds which mesh and visual it is."""


def in_mb(n_bytes: float) -> str:
    return f"{n_bytes / MB:.1f} MB"


def printable(text: str, limit: int = 80) -> str:
    """``text`` for a one-line message: control characters escaped, at most ``limit`` chars."""
    out = "".join(c if c.isprintable() else f"\\x{ord(c):02x}" for c in text)
    return out if len(out) <= limit else out[:limit - 3] + "..."


# ------------------------------------------------------------------------------------- XML
class _Refused(Exception):
    pass


def _refuse_dtd(*_: Any) -> int:
    raise _Refused("it has a DOCTYPE or an entity declaration (DTDs are not read)")


def parse_xml(data: bytes) -> ET.Element:
    """An XML document as an element tree, with no DTD: a ``DOCTYPE``, an entity declaration
    or an external entity reference is refused, so no entity is expanded and nothing is read
    from elsewhere. Tags lose their namespace (``{uri}node`` and ``dae:node`` become ``node``).

    Raises:
        MeshFormatError: not well-formed, or it has a DTD.
    """
    builder = ET.TreeBuilder()
    parser = expat.ParserCreate()
    parser.buffer_text = True
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    parser.StartDoctypeDeclHandler = _refuse_dtd
    parser.EntityDeclHandler = _refuse_dtd
    parser.ExternalEntityRefHandler = _refuse_dtd

    def start(name: str, attrs: dict[str, str]) -> None:
        builder.start(name.rpartition(":")[2], attrs)

    parser.StartElementHandler = start
    parser.EndElementHandler = lambda name: builder.end(name.rpartition(":")[2])
    parser.CharacterDataHandler = builder.data
    try:
        parser.Parse(data, True)
    except _Refused as exc:
        raise MeshFormatError(str(exc)) from None
    except expat.ExpatError as exc:
        raise MeshFormatError(f"not well-formed XML ({expat.errors.messages[exc.code]}, "
                              f"line {exc.lineno})") from None
    return builder.close()


# ------------------------------------------------------------------------------ the record
@dataclass(frozen=True)
class Texture:
    """A texture image read from the mesh's own folder: its bytes and their MIME type."""

    data: bytes
    mime: str


@dataclass(frozen=True)
class MeshMaterial:
    """A COLLADA material as three.js' ColladaLoader builds it (colours RGB in [0, 1]).

    Attributes:
        kind: ``phong`` (also COLLADA's blinn), ``lambert`` or ``basic`` (constant).
        color: the diffuse colour.
        specular: the specular colour (phong), or None.
        emissive: the emission colour, or None.
        shininess: the specular exponent, or None (three.js' default).
        opacity: in [0, 1].
        double_sided: both faces drawn.
        texture: the diffuse texture, or None.
    """

    kind: str = "phong"
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    specular: tuple[float, float, float] | None = None
    emissive: tuple[float, float, float] | None = None
    shininess: float | None = None
    opacity: float = 1.0
    double_sided: bool = False
    texture: Texture | None = None


@dataclass(frozen=True, eq=False)
class SafeMesh:
    """A mesh as a page draws it: indexed triangles with normals and texture coordinates.

    Attributes:
        positions: vertex positions [m], float32, shape (V, 3).
        normals: unit vertex normals, float32, shape (V, 3).
        uvs: texture coordinates, float32, shape (V, 2), or None.
        index: three vertex indices per triangle, uint32, shape (3 T,).
        groups: per material, (first index entry, index entries, material slot).
        materials: the file's materials per slot; None in a slot, or no slots at all (STL,
            OBJ), means the URDF visual's colour.
        dropped: the texture images left out, each with why.
    """

    positions: np.ndarray
    normals: np.ndarray
    uvs: np.ndarray | None
    index: np.ndarray
    groups: tuple[tuple[int, int, int], ...] = ()
    materials: tuple[MeshMaterial | None, ...] = ()
    dropped: tuple[str, ...] = field(default=())

    @property
    def triangles(self) -> int:
        return int(self.index.size // 3)

    @property
    def nbytes(self) -> int:
        """What the mesh adds to a page [bytes]: its arrays and texture images."""
        arrays = self.positions.nbytes + self.normals.nbytes + self.index.nbytes
        arrays += 0 if self.uvs is None else self.uvs.nbytes
        images = {id(m.texture): len(m.texture.data) for m in self.materials
                  if m is not None and m.texture is not None}
        return arrays + sum(images.values())


def flat_normals(tri: np.ndarray) -> np.ndarray:
    """Per-corner normals of flat triangles, tri (T, 3, 3) -> (3 T, 3)."""
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
    return np.repeat(n, 3, axis=0)


def indexed_mesh(pos: np.ndarray, nrm: np.ndarray, uv: np.ndarray | None,
            counts: Sequence[tuple[int, int]] = (),
            materials: tuple[MeshMaterial | None, ...] = (),
            dropped: tuple[str, ...] = ()) -> SafeMesh:
    """Per-corner arrays (3 T rows, grouped by material: ``counts`` = (slot, corners) in order)
    -> an indexed mesh whose equal corners share one vertex. Triangles with two corners at one
    point are dropped (they draw nothing; assimp drops them too)."""
    rows = [pos, nrm] + ([uv] if uv is not None else [])
    corners = np.ascontiguousarray(np.hstack(rows), dtype="<f4")
    tri = corners[:, :3].reshape(-1, 3, 3)
    keep = ~(np.all(tri[:, 0] == tri[:, 1], axis=1) | np.all(tri[:, 1] == tri[:, 2], axis=1)
             | np.all(tri[:, 0] == tri[:, 2], axis=1))
    if not np.all(keep):
        bounds = np.cumsum([0] + [n // 3 for _, n in counts]) if counts else None
        corners = corners[np.repeat(keep, 3)]
        if bounds is not None:
            counts = [(slot, 3 * int(keep[lo:hi].sum()))
                      for (slot, _), lo, hi in zip(counts, bounds[:-1], bounds[1:], strict=True)]
    if not np.all(np.isfinite(corners)):
        raise MeshFormatError("it has coordinates that are not finite numbers")
    if corners.shape[0] == 0:
        raise MeshFormatError("it has no triangles")
    keys = corners.view(np.dtype((np.void, corners.dtype.itemsize * corners.shape[1]))).ravel()
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    vertices = corners[first]
    groups, start = [], 0
    for slot, n in counts:
        if n:
            groups.append((start, n, slot))
        start += n
    return SafeMesh(positions=np.ascontiguousarray(vertices[:, :3]),
                    normals=np.ascontiguousarray(vertices[:, 3:6]),
                    uvs=np.ascontiguousarray(vertices[:, 6:8]) if uv is not None else None,
                    index=inverse.reshape(-1).astype("<u4"), groups=tuple(groups),
                    materials=materials, dropped=dropped)


def check_triangles(n: int) -> None:
    if n > MAX_MESH_TRIANGLES:
        raise MeshFormatError(f"it has {n:,} triangles, over the cap of {MAX_MESH_TRIANGLES:,} "
                              "per mesh that a replay page embeds; decimate it")


# ------------------------------------------------------------------------------------- STL
_STL_RECORD = np.dtype([("normal", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])


def read_stl(data: bytes) -> SafeMesh:
    """A binary or ASCII STL file (flat normals from each triangle's corners)."""
    n = int.from_bytes(data[80:84], "little") if len(data) >= 84 else -1
    if n >= 0 and len(data) == 84 + 50 * n:
        check_triangles(n)
        tri = np.frombuffer(data, dtype=_STL_RECORD, count=n, offset=84)["v"].astype(np.float64)
    elif data.lstrip()[:5].lower() == b"solid":
        check_triangles(data.count(b"vertex") // 3)
        found = re.findall(rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)", data)
        try:
            values = np.array(found, dtype=np.float64)
        except ValueError:
            raise MeshFormatError("an ASCII STL vertex is not three numbers") from None
        if values.size == 0 or len(values) % 3:
            raise MeshFormatError(f"an ASCII STL needs 3 vertices per facet, got {len(values)}")
        tri = values.reshape(-1, 3, 3)
    elif n >= 0:
        raise MeshFormatError(f"not an STL file: a binary STL of {n:,} triangles has "
                              f"{84 + 50 * n:,} bytes, this one {len(data):,}")
    else:
        raise MeshFormatError(f"not an STL file ({len(data)} bytes)")
    return indexed_mesh(tri.reshape(-1, 3), flat_normals(tri), None)


# ------------------------------------------------------------------------------------- OBJ
def _obj_index(token: str, size: int, what: str) -> int:
    i = int(token)
    k = i - 1 if i > 0 else size + i
    if not 0 <= k < size or i == 0:
        raise MeshFormatError(f"an OBJ face names {what} {i} of {size}")
    return k


def read_obj(data: bytes) -> SafeMesh:
    """A Wavefront OBJ file: ``v``, ``vt``, ``vn`` and ``f`` (polygons as triangle fans);
    materials (``mtllib``, ``usemtl``) are not read: the URDF visual's colour applies."""
    text = data.decode("utf-8", "replace")
    v: list[list[float]] = []
    vt: list[list[float]] = []
    vn: list[list[float]] = []
    corners: list[tuple[int, int, int]] = []
    try:
        for line in text.splitlines():
            parts = line.split()
            if not parts:
                continue
            key = parts[0]
            if key == "v":
                v.append([float(x) for x in parts[1:4]])
            elif key == "vt":
                vt.append([float(x) for x in parts[1:3]] + [0.0] * (3 - len(parts)))
            elif key == "vn":
                vn.append([float(x) for x in parts[1:4]])
            elif key == "f":
                face = []
                for token in parts[1:]:
                    fields = [*token.split("/"), "", ""]
                    face.append((_obj_index(fields[0], len(v), "vertex"),
                                 _obj_index(fields[1], len(vt), "texture vertex")
                                 if fields[1] else -1,
                                 _obj_index(fields[2], len(vn), "normal") if fields[2] else -1))
                for k in range(1, len(face) - 1):
                    corners += (face[0], face[k], face[k + 1])
                check_triangles(len(corners) // 3)
    except ValueError as exc:
        if isinstance(exc, MeshFormatError):
            raise
        raise MeshFormatError(f"an OBJ line does not parse ({printable(str(exc))})") from None
    if not corners:
        raise MeshFormatError("it has no faces")
    idx = np.array(corners, dtype=np.int64)  # (3 T, 3): vertex, texture vertex, normal
    if any(len(p) != 3 for p in v) or any(len(p) != 3 for p in vn):
        raise MeshFormatError("an OBJ vertex or normal is not three numbers")
    pos = np.array(v, dtype=np.float64)[idx[:, 0]]
    if np.all(idx[:, 2] >= 0):
        nrm = np.array(vn, dtype=np.float64)[idx[:, 2]]
        length = np.linalg.norm(nrm, axis=1, keepdims=True)
        nrm = np.divide(nrm, length, out=np.zeros_like(nrm), where=length > 0)
    else:
        nrm = flat_normals(pos.reshape(-1, 3, 3))
    uv = np.array(vt, dtype=np.float64)[idx[:, 1]][:, :2] if np.all(idx[:, 1] >= 0) else None
    return indexed_mesh(pos, nrm, uv)
