"""Per-part convex hulls of a skinned body mesh, for the mesh-hull humanoid.

Given rest-pose vertices in our frame (z-up, +x forward, metres, feet on
z = 0) and skinning weights [V, 24] (e.g. from a user's own SMPL file via
:func:`mjxmocap.body.smpl.skinned_vertices_rest`), split the vertices by
joint and wrap each part in one convex hull (``method="hull"``) or a few
(``method="coacd"``, approximate convex decomposition). Each hull is capped
in vertex count, since MJX's convex collision cost grows with the number of
vertices and faces.

Hull vertices are returned in each joint's body frame, which at rest has
world axes and its origin at the joint (the frames of
:mod:`mjxmocap.body.humanoid`), so they can be put straight into
``humanoid.build(config, hulls=...)``.
"""

from __future__ import annotations

import numpy as np
import trimesh

from mjxmocap.body import skeleton as sk

METHODS = ("hull", "coacd")
# Hulls under 0.1 cm^3 are slivers (a few vertices on one side of a joint):
# MuJoCo rejects near-zero mesh volumes when it derives inertia from mass.
MIN_VOLUME = 1e-7


def _farthest_points(points: np.ndarray, n: int) -> np.ndarray:
    """[n, 3] subset of points [P, 3] by greedy farthest-point sampling.

    Starts from the point farthest from the centroid, so the result is
    deterministic and keeps the hull's extremes.
    """
    if len(points) <= n:
        return points
    first = int(np.argmax(np.linalg.norm(points - points.mean(0), axis=1)))
    chosen = [first]
    dist = np.linalg.norm(points - points[first], axis=1)
    for _ in range(n - 1):
        i = int(np.argmax(dist))
        chosen.append(i)
        dist = np.minimum(dist, np.linalg.norm(points - points[i], axis=1))
    return points[np.array(chosen)]


def capped_hull(points: np.ndarray, max_vertices: int) -> np.ndarray | None:
    """Vertices [n, 3] (n <= max_vertices) of the convex hull of points [P, 3].

    When the hull has too many vertices, keep ``max_vertices`` of them by
    farthest-point sampling and take the hull again (the hull of a subset has
    at most as many vertices as the subset). None for degenerate input: fewer
    than 4 points, coplanar points or a hull under ``MIN_VOLUME``.
    """
    points = np.unique(np.asarray(points, np.float64), axis=0)
    if len(points) < 4:
        return None
    try:
        hull = trimesh.convex.convex_hull(points)
        if len(hull.vertices) > max_vertices:
            hull = trimesh.convex.convex_hull(_farthest_points(np.asarray(hull.vertices), max_vertices))
    except Exception:  # noqa: BLE001 - Qhull raises its own error types for flat / collinear input
        return None
    if len(hull.vertices) < 4 or not hull.is_volume or hull.volume < MIN_VOLUME:
        return None
    return np.asarray(hull.vertices, np.float64)


def _check_inputs(vertices, weights, joint_positions, faces, max_vertices, method, min_weight, max_parts):
    v = np.asarray(vertices, np.float64)
    w = np.asarray(weights, np.float64)
    jp = np.asarray(joint_positions, np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must be [V, 3], got shape {v.shape}")
    if w.shape != (v.shape[0], sk.NUM_JOINTS):
        raise ValueError(f"weights must be [V, {sk.NUM_JOINTS}] = {(v.shape[0], sk.NUM_JOINTS)}, got shape {w.shape}")
    if jp.shape != (sk.NUM_JOINTS, 3):
        raise ValueError(f"joint_positions must be [{sk.NUM_JOINTS}, 3], got shape {jp.shape}")
    for name, arr in (("vertices", v), ("weights", w), ("joint_positions", jp)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} has non-finite entries (NaN or inf)")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if int(max_vertices) != max_vertices or max_vertices < 4:
        raise ValueError(f"max_vertices must be an integer >= 4, got {max_vertices}")
    if not 0.0 < min_weight <= 1.0:
        raise ValueError(f"min_weight must be in (0, 1], got {min_weight}")
    if int(max_parts) != max_parts or max_parts < 1:
        raise ValueError(f"max_parts must be an integer >= 1, got {max_parts}")
    f = None
    if faces is not None:
        f = np.asarray(faces)
        if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
            raise ValueError(f"faces must be integer [F, 3], got {f.dtype} array of shape {f.shape}")
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            raise ValueError(f"faces index vertices outside [0, {len(v)})")
    elif method == "coacd":
        raise ValueError("method='coacd' needs the mesh faces [F, 3] (a decomposition needs a surface)")
    return v, w, jp, f


def part_masks(weights: np.ndarray, min_weight: float = 0.5) -> np.ndarray:
    """[24, V] bool: vertex v belongs to part j.

    A vertex joins the part of its largest weight, and also every part with
    weight >= ``min_weight``; so below 0.5 blended vertices at a joint join
    both sides and neighbouring hulls overlap.
    """
    w = np.asarray(weights, np.float64)
    mask = w.T >= min_weight
    mask[np.argmax(w, axis=1), np.arange(w.shape[0])] = True
    return mask


def _coacd_parts(v: np.ndarray, faces: np.ndarray, in_part: np.ndarray, max_vertices: int, max_parts: int, options):
    """Convex pieces (vertex arrays, world frame) of the faces fully inside one part."""
    import coacd

    sub = faces[np.all(in_part[faces], axis=1)]
    if len(sub) < 4:
        return []
    used, local = np.unique(sub, return_inverse=True)
    coacd.set_log_level("error")
    mesh = coacd.Mesh(v[used], local.reshape(-1, 3).astype(np.int32))
    pieces = coacd.run_coacd(mesh, **({"max_convex_hull": max_parts, "seed": 0} | dict(options or {})))
    # max_convex_hull is a target for the merge step, not a hard cap, and
    # coacd's max_ch_vertex does not bound its output: cap both here.
    hulls = [h for h in (capped_hull(p[0], max_vertices) for p in pieces) if h is not None]
    hulls.sort(key=lambda h: -trimesh.convex.convex_hull(h).volume)
    return hulls[:max_parts]


def part_hulls(
    vertices,
    weights,
    joint_positions,
    max_vertices: int = 64,
    method: str = "hull",
    min_weight: float = 0.5,
    *,
    faces=None,
    max_parts: int = 3,
    coacd_options: dict | None = None,
) -> list[list[np.ndarray]]:
    """Convex hulls of each body part, in the part's body frame.

    Args:
      vertices: [V, 3] rest-pose vertices in our frame, metres.
      weights: [V, 24] skinning weights in our joint order.
      joint_positions: [24, 3] rest joint positions in the same frame.
      max_vertices: cap on the vertices of each hull.
      method: "hull" (one convex hull per part) or "coacd" (up to
        ``max_parts`` convex pieces per part; needs ``faces``).
      min_weight: see :func:`part_masks`.
      faces: [F, 3] vertex indices of the mesh triangles (coacd only).
      max_parts: most convex pieces per part with coacd.
      coacd_options: extra keyword arguments of ``coacd.run_coacd`` (e.g.
        ``preprocess_resolution``, ``resolution``, ``mcts_iterations``, which
        trade quality for speed).

    Returns:
      24 lists (our joint order), each of [n_i, 3] hull vertices relative to
      the joint position, n_i <= max_vertices. A part with too few vertices
      or a degenerate hull gets an empty list: the humanoid keeps its
      primitive geom there.
    """
    v, w, jp, f = _check_inputs(vertices, weights, joint_positions, faces, max_vertices, method, min_weight, max_parts)
    masks = part_masks(w, min_weight)
    out: list[list[np.ndarray]] = []
    for j in range(sk.NUM_JOINTS):
        pieces = []
        if method == "coacd":
            pieces = _coacd_parts(v, f, masks[j], int(max_vertices), int(max_parts), coacd_options)
        if not pieces:
            # Also the fallback when coacd finds no piece (e.g. too few faces).
            h = capped_hull(v[masks[j]], int(max_vertices))
            pieces = [] if h is None else [h]
        out.append([p - jp[j] for p in pieces])
    return out
