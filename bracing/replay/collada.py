"""COLLADA (``.dae``) files read safely into a :class:`bracing.replay.mesh_files.SafeMesh`.

The file is parsed with no DTD (:func:`bracing.replay.mesh_files.parse_xml`): nothing is expanded
and nothing is fetched. Of the files it names (``<init_from>``) only the texture images that its
materials use are read, and only when they lie inside the mesh's own folder (symlinks resolved:
no ``..``, no absolute path elsewhere), are no larger than
:data:`bracing.replay.mesh_files.MAX_TEXTURE_BYTES` and are PNG or JPEG by their first bytes; any
other is left out, with why (:attr:`SafeMesh.dropped`). References to other files
(``url="other.dae#id"``) are not followed.

Geometry as coal's assimp loader (Pinocchio's) and meshcat's viewer read it: triangles,
polylists and polygons (as fans); node ``matrix``, ``translate``, ``rotate`` and ``scale``
applied, ``instance_node`` followed; ``<unit>`` and ``<up_axis>`` not applied (measured on coal
3.0.3: both are ignored there). Materials as three.js' ColladaLoader builds them
(:class:`bracing.replay.mesh_files.MeshMaterial`).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from bracing.replay.mesh_files import (
    MAX_TEXTURE_BYTES,
    MeshFormatError,
    MeshMaterial,
    SafeMesh,
    Texture,
    check_triangles,
    flat_normals,
    in_mb,
    indexed_mesh,
    parse_xml,
    printable,
)

_MAX_NODE_DEPTH = 64  # node nesting (instance_node included)
_MAX_NODE_VISITS = 100_000  # nodes walked (instance_node can repeat a subtree)
_PNG = b"\x89PNG\r\n\x1a\n"
_JPEG = b"\xff\xd8\xff"


def _floats(text: str | None, what: str) -> np.ndarray:
    try:
        return np.array((text or "").split(), dtype=np.float64)
    except ValueError:
        raise MeshFormatError(f"{what} holds something that is not a number") from None


def _ints(text: str | None, what: str) -> np.ndarray:
    try:
        return np.array((text or "").split(), dtype=np.int64)
    except ValueError:
        raise MeshFormatError(f"{what} holds something that is not an integer") from None


def _ref(url: str | None) -> str:
    """A COLLADA reference within the file (``#id``); references to other files give ''."""
    return url[1:] if url and url.startswith("#") else ""


def _node_matrix(node: ET.Element) -> np.ndarray:
    """A COLLADA node's transform: its ``matrix``, ``translate``, ``rotate`` [deg] and
    ``scale`` elements composed in document order."""
    M = np.eye(4)
    for child in node:
        values = _floats(child.text, f"<{child.tag}>") if child.tag in (
            "matrix", "translate", "rotate", "scale") else None
        if values is None:
            continue
        T = np.eye(4)
        if child.tag == "matrix" and values.size == 16:
            T = values.reshape(4, 4)
        elif child.tag == "translate" and values.size == 3:
            T[:3, 3] = values
        elif child.tag == "scale" and values.size == 3:
            T[:3, :3] = np.diag(values)
        elif child.tag == "rotate" and values.size == 4:
            axis, angle = values[:3], np.radians(values[3])
            norm = np.linalg.norm(axis)
            if norm > 0:
                x, y, z = axis / norm
                K = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
                T[:3, :3] = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
        else:
            raise MeshFormatError(f"a <{child.tag}> has {values.size} numbers")
        M = M @ T
    return M


@dataclass
class _Primitive:
    slot_key: str  # the material symbol
    positions: np.ndarray  # (C, 3) per corner, in the geometry's frame
    normals: np.ndarray | None
    uvs: np.ndarray | None


class _Collada:
    """One COLLADA document: its geometries, materials and visual scene, as triangles."""

    def __init__(self, root: ET.Element, folder: Path) -> None:
        if root.tag != "COLLADA":
            raise MeshFormatError(f"not a COLLADA document (its root element is <{root.tag}>)")
        self.root, self.folder = root, folder
        self.ids = {el.get("id", ""): el for el in root.iter() if el.get("id")}
        self.sources: dict[str, np.ndarray] = {}
        self.geometries: dict[str, list[_Primitive]] = {}
        self.dropped: list[str] = []
        self.textures: dict[str, Texture | None] = {}
        self.materials: dict[str, MeshMaterial | None] = {}
        self.triangles = 0
        self.visits = 0

    # -- sources and primitives
    def source(self, sid: str, width: int) -> np.ndarray:
        key = f"{sid}/{width}"
        if key in self.sources:
            return self.sources[key]
        el = self.ids.get(sid)
        if el is None or el.tag != "source":
            raise MeshFormatError(f"no <source id='{printable(sid)}'>")
        arr = el.find("float_array")
        accessor = el.find("technique_common/accessor")
        values = _floats(arr.text if arr is not None else "", f"source '{printable(sid)}'")
        stride = int(accessor.get("stride", "1")) if accessor is not None else width
        offset = int(accessor.get("offset", "0")) if accessor is not None else 0
        count = (int(accessor.get("count", "0")) if accessor is not None
                 else values.size // max(stride, 1))
        if stride < width or offset < 0 or offset + count * stride > values.size:
            raise MeshFormatError(f"source '{printable(sid)}' has {values.size} numbers, too few "
                                  f"for {count} items of {width}")
        out = values[offset:offset + count * stride].reshape(count, stride)[:, :width]
        self.sources[key] = out
        return out

    def geometry(self, gid: str) -> list[_Primitive]:
        if gid in self.geometries:
            return self.geometries[gid]
        el = self.ids.get(gid)
        mesh = el.find("mesh") if el is not None and el.tag == "geometry" else None
        prims: list[_Primitive] = []
        if mesh is not None:
            vertices = {v.get("id", ""): v for v in mesh.findall("vertices")}
            for child in mesh:
                if child.tag in ("triangles", "polylist", "polygons"):
                    prims.append(self.primitive(child, vertices))
        self.geometries[gid] = prims
        return prims

    def primitive(self, el: ET.Element, vertices: dict[str, ET.Element]) -> _Primitive:
        inputs = el.findall("input")
        stride = 1 + max((int(i.get("offset", "0")) for i in inputs), default=0)
        if el.tag == "polygons":
            polys = [_ints(p.text, "<p>") for p in el.findall("p")]
            vcount = np.array([p.size // stride for p in polys], dtype=np.int64)
            p = np.concatenate(polys) if polys else np.zeros(0, dtype=np.int64)
        else:
            p = _ints(el.findtext("p"), "<p>")
            vcount = (_ints(el.findtext("vcount"), "<vcount>") if el.tag == "polylist"
                      else np.full(p.size // (3 * stride), 3, dtype=np.int64))
        if np.any(vcount < 3) or int(vcount.sum()) * stride != p.size:
            raise MeshFormatError(f"a <{el.tag}> has {p.size} indices, not "
                                  f"{int(vcount.sum())} corners of {stride}")
        n_tri = int((vcount - 2).sum())
        check_triangles(self.triangles + n_tri)
        idx = p.reshape(-1, stride)
        starts = np.concatenate([[0], np.cumsum(vcount)[:-1]])
        # fan triangulation: polygon (s .. s+n-1) -> (s, s+k, s+k+1), k = 1 .. n-2
        poly = np.repeat(np.arange(vcount.size), vcount - 2)
        k = np.arange(n_tri) - np.repeat(np.cumsum(vcount - 2) - (vcount - 2), vcount - 2) + 1
        fan = np.stack([starts[poly], starts[poly] + k, starts[poly] + k + 1], axis=1).ravel()
        corners = idx[fan]  # (3 T, stride)
        pos = nrm = uv = None
        for inp in inputs:
            semantic, off = inp.get("semantic"), int(inp.get("offset", "0"))
            col = corners[:, off]
            if semantic == "VERTEX":
                vert = vertices.get(_ref(inp.get("source")))
                if vert is None:
                    raise MeshFormatError("a primitive's VERTEX input names no <vertices>")
                for vin in vert.findall("input"):
                    if vin.get("semantic") == "POSITION":
                        pos = self.take(vin.get("source"), 3, col)
                    elif vin.get("semantic") == "NORMAL":
                        nrm = self.take(vin.get("source"), 3, col)
                    elif vin.get("semantic") == "TEXCOORD" and uv is None:
                        uv = self.take(vin.get("source"), 2, col)
            elif semantic == "NORMAL":
                nrm = self.take(inp.get("source"), 3, col)
            elif semantic == "TEXCOORD" and uv is None:
                uv = self.take(inp.get("source"), 2, col)
        if pos is None:
            raise MeshFormatError("a primitive has no POSITION input")
        self.triangles += n_tri
        return _Primitive(el.get("material", ""), pos, nrm, uv)

    def take(self, url: str | None, width: int, col: np.ndarray) -> np.ndarray:
        values = self.source(_ref(url), width)
        if col.size and (col.min() < 0 or col.max() >= len(values)):
            raise MeshFormatError(f"an index is out of range of source '{printable(_ref(url))}' "
                                  f"({len(values)} items)")
        return values[col]

    # -- materials and textures
    def material(self, target: str) -> MeshMaterial | None:
        if target not in self.materials:
            self.materials[target] = self.build_material(target)
        return self.materials[target]

    def build_material(self, target: str) -> MeshMaterial | None:
        mat = self.ids.get(_ref(target))
        instance = mat.find("instance_effect") if mat is not None else None
        effect_el = self.ids.get(_ref(instance.get("url"))) if instance is not None else None
        profile = effect_el.find("profile_COMMON") if effect_el is not None else None
        technique = profile.find("technique") if profile is not None else None
        if profile is None or technique is None:
            return None
        shading = next((c for c in technique if c.tag in ("phong", "blinn", "lambert",
                                                          "constant")), None)
        if shading is None:
            return None
        params = {c.tag: c for c in shading}

        def color(name: str) -> tuple[float, float, float] | None:
            el = params.get(name)
            values = _floats(el.findtext("color"), f"<{name}>") if el is not None else None
            return tuple(float(x) for x in values[:3]) if (  # type: ignore[return-value]
                values is not None and values.size >= 3) else None

        diffuse = params.get("diffuse")
        sampler = diffuse.find("texture") if diffuse is not None else None
        texture = self.texture(profile, sampler.get("texture", "")) if sampler is not None \
            else None
        shininess = _floats(params["shininess"].findtext("float"), "<shininess>") if (
            "shininess" in params) else np.zeros(0)
        kind = {"phong": "phong", "blinn": "phong", "lambert": "lambert"}.get(shading.tag,
                                                                              "basic")
        double = any(el.text and el.text.strip() == "1"
                     for el in technique.iter("double_sided"))
        return MeshMaterial(
            kind=kind, color=color("diffuse") or (1.0, 1.0, 1.0),
            specular=color("specular") if kind == "phong" else None,
            emissive=color("emission") if kind != "basic" else None,
            shininess=float(shininess[0]) if shininess.size and shininess[0] else None,
            opacity=self.opacity(params), double_sided=double, texture=texture)

    @staticmethod
    def opacity(params: dict[str, ET.Element]) -> float:
        """three.js ColladaLoader's rule for ``<transparent>`` and ``<transparency>``."""
        transparent, transparency = params.get("transparent"), params.get("transparency")
        if transparent is None and transparency is None:
            return 1.0
        factor = _floats(transparency.findtext("float"), "<transparency>") if (
            transparency is not None) else np.ones(1)
        f = float(factor[0]) if factor.size else 1.0
        if transparent is None:
            rgba, mode = np.ones(4), "A_ONE"
        else:
            if transparent.find("texture") is not None:
                return 1.0
            rgba = _floats(transparent.findtext("color"), "<transparent>")
            mode = transparent.get("opaque", "A_ONE")
            if rgba.size < 4:
                return 1.0
        value = {"A_ONE": rgba[3] * f, "RGB_ZERO": 1 - rgba[0] * f, "A_ZERO": 1 - rgba[3] * f,
                 "RGB_ONE": rgba[0] * f}.get(mode, 1.0)
        return float(np.clip(value, 0.0, 1.0))

    def texture(self, profile: ET.Element, sampler_sid: str) -> Texture | None:
        """The image a ``<texture texture=SAMPLER>`` names: sampler -> surface -> image."""
        params = {p.get("sid", ""): p for p in profile.iter("newparam")}
        image_id = sampler_sid  # three.js: an undefined sampler names the image itself
        sampler = params.get(sampler_sid)
        if sampler is not None and sampler.find("sampler2D") is not None:
            surface = params.get((sampler.findtext("sampler2D/source") or "").strip())
            if surface is not None:
                image_id = (surface.findtext("surface/init_from") or "").strip()
        image = self.ids.get(image_id)
        if image is None or image.tag != "image":
            return None
        ref = image.find("init_from")
        text = ((ref.findtext("ref") if ref is not None and ref.find("ref") is not None
                 else ref.text if ref is not None else "") or "").strip()
        if text not in self.textures:
            self.textures[text] = self.read_texture(text)
        return self.textures[text]

    def read_texture(self, text: str) -> Texture | None:
        """A texture image, only when it lies in the mesh's own folder and is PNG or JPEG."""
        name = unquote(text)
        name = name[len("file://"):] if name.startswith("file://") else name
        folder = os.path.realpath(self.folder)
        try:
            path = os.path.realpath(os.path.join(folder, name))
        except ValueError:  # a NUL character
            path = "\0"
        why = None
        if path == "\0":
            why = "not a file name"
        elif os.path.commonpath([folder, path]) != folder:
            why = "outside the mesh's folder"
        elif not os.path.isfile(path):
            why = "no such file"
        elif os.path.getsize(path) > MAX_TEXTURE_BYTES:
            why = f"larger than {in_mb(MAX_TEXTURE_BYTES)}"
        else:
            with open(path, "rb") as f:
                data = f.read(MAX_TEXTURE_BYTES + 1)
            if data.startswith(_PNG):
                return Texture(data, "image/png")
            if data.startswith(_JPEG):
                return Texture(data, "image/jpeg")
            why = "not a PNG or JPEG image"
        self.dropped.append(f"'{printable(text)}' ({why})")
        return None

    # -- the scene
    def mesh(self) -> SafeMesh:
        instance = self.root.find("scene/instance_visual_scene")
        scene = self.ids.get(_ref(instance.get("url"))) if instance is not None else None
        if scene is None:
            scene = self.root.find("library_visual_scenes/visual_scene")
        parts: list[tuple[str, MeshMaterial | None, _Primitive, np.ndarray]] = []
        if scene is not None:
            for node in scene.findall("node"):
                self.walk(node, np.eye(4), parts, 0)
        per_slot: dict[str, list[tuple[_Primitive, np.ndarray]]] = {}
        materials: dict[str, MeshMaterial | None] = {}
        for key, material, prim, M in parts:
            per_slot.setdefault(key, []).append((prim, M))
            materials[key] = material
        pos, nrm, uv, counts = [], [], [], []
        any_uv = any(p.uvs is not None for slot in per_slot.values() for p, _ in slot)
        for slot, items in enumerate(per_slot.values()):
            n = 0
            for prim, M in items:
                A, t = M[:3, :3], M[:3, 3]
                p = prim.positions @ A.T + t
                if prim.normals is not None:
                    q = prim.normals @ np.linalg.inv(A)  # the normal matrix, (A^-1)^T
                    length = np.linalg.norm(q, axis=1, keepdims=True)
                    q = np.divide(q, length, out=np.zeros_like(q), where=length > 0)
                else:
                    q = flat_normals(p.reshape(-1, 3, 3))
                pos.append(p)
                nrm.append(q)
                uv.append(prim.uvs if prim.uvs is not None else np.zeros((len(p), 2)))
                n += len(p)
            counts.append((slot, n))
        if not pos:
            raise MeshFormatError("its visual scene draws no triangles")
        return indexed_mesh(np.vstack(pos), np.vstack(nrm), np.vstack(uv) if any_uv else None,
                       counts, tuple(materials.values()), tuple(self.dropped))

    def walk(self, node: ET.Element, parent: np.ndarray,
             parts: list[tuple[str, MeshMaterial | None, _Primitive, np.ndarray]],
             depth: int) -> None:
        self.visits += 1
        if depth > _MAX_NODE_DEPTH or self.visits > _MAX_NODE_VISITS:
            raise MeshFormatError(f"its visual scene has more than {_MAX_NODE_VISITS:,} nodes or "
                                  f"nests them deeper than {_MAX_NODE_DEPTH}")
        M = parent @ _node_matrix(node)
        if abs(np.linalg.det(M[:3, :3])) < 1e-300:
            return  # a node scaled to nothing draws nothing
        for inst in node.findall("instance_geometry"):
            gid = _ref(inst.get("url"))
            bound = {b.get("symbol", ""): b.get("target", "")
                     for b in inst.iter("instance_material")}
            before = self.triangles
            prims = self.geometry(gid)
            if self.triangles == before:  # a second instance of a geometry counts again
                check_triangles(self.triangles + sum(len(p.positions) // 3 for p in prims))
                self.triangles += sum(len(p.positions) // 3 for p in prims)
            for prim in prims:
                target = bound.get(prim.slot_key, "")
                key = target or f"\0{prim.slot_key}"
                parts.append((key, self.material(target) if target else None, prim, M))
        for inst in node.findall("instance_node"):
            child = self.ids.get(_ref(inst.get("url")))
            if child is not None and child.tag == "node":
                self.walk(child, M, parts, depth + 1)
        for child in node.findall("node"):
            self.walk(child, M, parts, depth + 1)


def read_dae(data: bytes, folder: Path) -> SafeMesh:
    """A COLLADA file (parsed with no DTD), its textures read from ``folder`` only."""
    return _Collada(parse_xml(data), folder).mesh()
