"""Simplified visual meshes for low-resolution rendering.

Software GL (llvmpipe) is vertex-bound: a Panda scene carries ~168k visual triangles, most of
them far below one pixel at 128x128. We decimate each visual mesh (quadric edge collapse,
`fast-simplification`) to a per-mesh target, carry the source normals over so shading keeps
its creases, cache the result on disk, and point a copy of the model XML at the cached files.

Only the *render* model uses these meshes; physics always runs on the unmodified model, so
simplification can never change a trajectory.
"""

from __future__ import annotations

import hashlib
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iris_common.files import atomic_output
from iris_vision.gl_backend import ensure_backend

ensure_backend()  # MUJOCO_GL must be set before mujoco is imported

import mujoco  # noqa: E402

_CACHE_VERSION = "5"


@dataclass(frozen=True)
class MeshQuality:
    """How far a simplified mesh may stray from the original: `percentile` % of its source vertices
    stay within `error_mm(mesh)` of the simplified surface (the maximum is ruled by a few stray
    vertices that no one sees). Each mesh gets the fewest triangles, among edge-collapse results at
    the `LADDER` fractions (of the mesh itself, and for open triangle soups also of copies welded on
    `CLUSTER_MM` grids), that keeps this. Measured: the arm links lose little at 5 %; the pedestal,
    a soup, needs welding. Meshes of at most `min_faces` triangles are left alone.

    `error_scale` multiplies `max_error_mm` for the meshes whose file path matches a pattern
    (`Path.match`, from the right; the first match counts). `frontview_framed` zooms onto the
    workspace, where the Panda's glossy white shoulder, wrist and hand shift their highlights at
    2 mm: its frames fell to PSNR 31 dB against full meshes. Those meshes get a quarter of the
    tolerance (+9k triangles), and the black pedestal, mostly behind the table, 1.5 times it (-4k).
    Fitted mesh group by mesh group on scripted Lift and Can states so that both front cameras
    stay >= 35 dB (benchmarks/bench_mesh_psnr.py; docs/results.md, Rendering)."""

    max_error_mm: float = 2.0
    min_faces: int = 400
    percentile: float = 95.0
    error_scale: tuple[tuple[str, float], ...] = (
        ("panda/obj_meshes/link1_vis/*", 0.25),
        ("panda/obj_meshes/link5_vis/*", 0.25),
        ("panda/obj_meshes/link6_vis/link6_vis_16.obj", 0.25),  # the link's body; its small parts lose nothing at 2 mm
        ("panda_gripper/hand_vis.stl", 0.25),
        ("panda_gripper/finger_vis.stl", 0.25),
        ("rethink_mount/pedestal.stl", 1.5),
    )

    LADDER = (0.03, 0.05, 0.08, 0.12, 0.2, 0.3, 0.5, 1.0)
    CLUSTER_MM = (2.0, 4.0, 6.0)

    def error_mm(self, mesh: Path) -> float:
        """The tolerance for the mesh file `mesh`: `max_error_mm`, times its `error_scale` factor if one matches."""
        return self.max_error_mm * next((f for pattern, f in self.error_scale if mesh.match(pattern)), 1.0)


def cache_dir() -> Path:
    root = os.environ.get("IRIS_VISION_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "iris_vision"
    )
    path = Path(root) / "meshes"
    path.mkdir(parents=True, exist_ok=True)
    return path


def _read_obj(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Positions (V,3), triangles (F,3), normals (N,3) and per-corner normal indices (F,3), or None."""
    verts, normals, faces, face_normals = [], [], [], []
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                verts.append(line.split()[1:4])
            elif line.startswith("vn "):
                normals.append(line.split()[1:4])
            elif line.startswith("f "):
                corners = [c.split("/") for c in line.split()[1:]]
                for k in range(1, len(corners) - 1):  # fan-triangulate polygons
                    tri = (corners[0], corners[k], corners[k + 1])
                    faces.append([int(c[0]) for c in tri])
                    if len(tri[0]) >= 3 and tri[0][2]:
                        face_normals.append([int(c[2]) for c in tri])
    v = np.asarray(verts, dtype=np.float64)
    fc = np.asarray(faces, dtype=np.int64)
    fc = np.where(fc < 0, fc + len(v), fc - 1)
    if normals and len(face_normals) == len(faces):
        n = np.asarray(normals, dtype=np.float64)
        fn = np.asarray(face_normals, dtype=np.int64)
        fn = np.where(fn < 0, fn + len(n), fn - 1)
        return v, fc, n, fn
    return v, fc, None, None


def _read_any(path: Path):
    if path.suffix.lower() == ".obj":
        return _read_obj(path)
    import trimesh  # STL and the rest; no normals worth keeping (MuJoCo computes its own)

    mesh = trimesh.load(path, force="mesh", process=False)
    return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64), None, None


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-12)


def _point_triangle_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Exact distance from points p to triangles (a, b, c), all (M, 3)."""

    def to_segment(x, y):
        d = y - x
        t = np.clip(np.einsum("mk,mk->m", p - x, d) / np.maximum(np.einsum("mk,mk->m", d, d), 1e-18), 0, 1)
        return np.linalg.norm(p - (x + t[:, None] * d), axis=1)

    n = np.cross(b - a, c - a)
    n_len = np.linalg.norm(n, axis=1)
    n_hat = n / np.maximum(n_len, 1e-18)[:, None]
    height = np.einsum("mk,mk->m", p - a, n_hat)
    q = p - height[:, None] * n_hat
    inside = n_len > 1e-18
    for x, y in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("mk,mk->m", np.cross(y - x, q - x), n) >= 0
    edges = np.minimum(np.minimum(to_segment(a, b), to_segment(b, c)), to_segment(c, a))
    return np.where(inside, np.abs(height), edges)


def surface_deviation(
    points: np.ndarray, verts: np.ndarray, faces: np.ndarray, percentile: float = 100.0, candidates: int = 16,
    max_points: int = 3000,
) -> float:
    """A percentile (100: the largest) of the distances (model units) from `points` (a fixed
    subsample of at most `max_points`) to the surface (verts, faces). Each point is tested against
    the triangles with the nearest centroids, which can only over-estimate."""
    from scipy.spatial import cKDTree

    if len(points) > max_points:
        points = points[np.random.default_rng(0).choice(len(points), max_points, replace=False)]
    tri = verts[faces]
    k = min(candidates, len(faces))
    _, idx = cKDTree(tri.mean(axis=1)).query(points, k=k)
    idx = idx.reshape(len(points), k)
    p = np.repeat(points, k, axis=0)
    t = tri[idx.reshape(-1)]
    d = _point_triangle_distance(p, t[:, 0], t[:, 1], t[:, 2]).reshape(len(points), k)
    return float(np.percentile(d.min(axis=1), percentile))


def boundary_fraction(faces: np.ndarray) -> float:
    """Share of a mesh's edges that belong to one triangle only (0 for a closed surface)."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return float((counts == 1).mean())


def cluster_vertices(verts: np.ndarray, faces: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Weld vertices that share a `cell`-sized grid voxel (at their mean), dropping the faces that
    collapse and the duplicates that result."""
    _, cid, counts = np.unique(np.floor(verts / cell).astype(np.int64), axis=0, return_inverse=True, return_counts=True)
    cid = cid.reshape(-1)
    welded = np.zeros((len(counts), 3))
    np.add.at(welded, cid, verts)
    welded /= counts[:, None]
    f = cid[faces]
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    return welded, f[np.sort(first)]


def _transfer_normals(
    src_v: np.ndarray, src_f: np.ndarray, src_normal: np.ndarray, new_v: np.ndarray, new_f: np.ndarray
) -> np.ndarray:
    """Per-corner normals (3F, 3) for the simplified mesh (new_v, new_f), taken from the source
    mesh (src_v, src_f) whose corners carry `src_normal` (3F_src, 3)."""
    from scipy.spatial import cKDTree

    # Each new corner takes, among the source normals at its nearest source position, the one
    # best aligned with its new face: smooth regions stay smooth, creases stay sharp.
    src_corners = src_f.reshape(-1)
    # slots[v] lists the source corners at vertex v (padded with -1).
    order = np.argsort(src_corners, kind="stable")
    starts = np.searchsorted(src_corners[order], np.arange(len(src_v)))
    counts = np.bincount(src_corners, minlength=len(src_v))
    width = int(counts.max())
    slots = np.full((len(src_v), width), -1, dtype=np.int64)
    rank = np.arange(len(order)) - starts[src_corners[order]]
    slots[src_corners[order], rank] = order

    _, nearest = cKDTree(src_v).query(new_v)
    tri = new_v[new_f]
    face_n = _unit(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    cand = slots[nearest[new_f]]  # (F, 3, width) source corners
    cand_n = np.where((cand >= 0)[..., None], src_normal[np.maximum(cand, 0)], 0.0)
    score = np.einsum("fcwk,fk->fcw", cand_n, face_n)
    score[cand < 0] = -np.inf
    best = np.take_along_axis(cand_n, score.argmax(-1)[..., None, None].repeat(3, -1), axis=2)[:, :, 0]
    return _unit(best.reshape(-1, 3))


def simplify_mesh(src: Path, dst: Path, quality: MeshQuality) -> int:
    """Write a simplified copy of `src` to `dst` (OBJ); return its triangle count."""
    import fast_simplification

    verts, faces, normals, corner_normals = _read_any(src)
    # OBJ exporters duplicate vertices per face corner; merge them so the mesh is connected.
    uniq, inverse = np.unique(np.round(verts, 7), axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    merged_faces = inverse[faces]
    new_v, new_f = uniq, merged_faces
    if len(faces) > quality.min_faces:
        bases = [(uniq, merged_faces)]
        if boundary_fraction(merged_faces) > 0.1:
            # Edge collapse respects open boundaries, so a CAD triangle soup (the robot pedestal: 15k
            # boundary edges) hardly simplifies; welding its vertices on a grid first lets it.
            bases += [cluster_vertices(uniq, merged_faces, mm / 1000) for mm in quality.CLUSTER_MM]
        candidates = []
        for base_v, base_f in bases:
            for keep in quality.LADDER:
                v, f = fast_simplification.simplify(
                    base_v.astype(np.float32), base_f.astype(np.int32), target_reduction=1.0 - keep
                )
                if 0 < len(f) < len(merged_faces):
                    candidates.append((np.asarray(v, np.float64), np.asarray(f, np.int64)))
        # Fewest triangles first; the first within tolerance wins.
        for v, f in sorted(candidates, key=lambda c: len(c[1])):
            if surface_deviation(uniq, v, f, quality.percentile) * 1000 <= quality.error_mm(src):
                new_v, new_f = v, f
                break

    lines = [f"v {x:.7f} {y:.7f} {z:.7f}" for x, y, z in new_v]
    if normals is None:
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in new_f]
    else:
        out_n = _transfer_normals(uniq, merged_faces, _unit(normals[corner_normals.reshape(-1)]), new_v, new_f)
        lines += [f"vn {x:.6f} {y:.6f} {z:.6f}" for x, y, z in out_n]
        lines += [f"f {a + 1}//{3 * i + 1} {b + 1}//{3 * i + 2} {c + 1}//{3 * i + 3}" for i, (a, b, c) in enumerate(new_f)]

    # The pid in the temporary name: render workers may simplify the same mesh into the shared cache at once.
    with atomic_output(dst, partial=dst.with_name(dst.name + f".{os.getpid()}.tmp")) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return len(new_f)


def cached_path(src: Path, quality: MeshQuality) -> Path:
    """Where the simplified copy of `src` is cached: keyed by the source's bytes and every setting
    that shapes the copy for this mesh, so a changed tolerance, ladder or grid never reuses an old file."""
    settings = (quality.error_mm(src), quality.min_faces, quality.percentile, quality.LADDER, quality.CLUSTER_MM, _CACHE_VERSION)
    key = hashlib.sha1(src.read_bytes() + repr(settings).encode()).hexdigest()[:20]
    return cache_dir() / f"{src.stem}-{key}.obj"


def _cached_simplified(src: Path, quality: MeshQuality) -> Path:
    dst = cached_path(src, quality)
    if not dst.exists():
        simplify_mesh(src, dst, quality)
    return dst


def simplify_model_xml(xml: str, quality: MeshQuality, visible_groups: tuple[int, ...] = (1, 2)) -> str:
    """Return `xml` with every mesh drawn in `visible_groups` pointing at a simplified, cached copy.

    Mesh assets with too few triangles to matter keep their original file, and so do meshes drawn
    with a textured material (the Can's label): the simplified copies carry no texture coordinates.
    """
    model = mujoco.MjModel.from_xml_string(xml)
    drawn, textured = set(), set()
    for g in range(model.ngeom):
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH and model.geom_group[g] in visible_groups:
            mesh_id = model.geom_dataid[g]
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_MESH, mesh_id)
            if model.mesh_facenum[mesh_id] > quality.min_faces:
                drawn.add(name)
            mat = model.geom_matid[g]
            if mat >= 0 and (model.mat_texid[mat] >= 0).any():
                textured.add(name)
    drawn -= textured

    root = ET.fromstring(xml)
    asset = root.find("asset")
    for mesh in [] if asset is None else asset.findall("mesh"):
        file = mesh.get("file")
        name = mesh.get("name") or (Path(file).stem if file else None)
        if file and name in drawn:
            path = Path(file)
            if not path.is_absolute():
                raise ValueError(f"mesh {name!r} has a relative file path {file!r}; resolve asset paths first")
            mesh.set("file", str(_cached_simplified(path, quality)))
            mesh.attrib.pop("content_type", None)  # e.g. "model/stl": the copy is an OBJ, named so
    return ET.tostring(root, encoding="unicode")
