"""Reference implementations (NumPy), the oracles of the compiled production paths.

The package has one production path per algorithm (compiled); these are written for
clarity, vectorised over points, and are compared with it in the tests:

* :func:`dilation`, :func:`phi`, :func:`anisotropic_shape`: section 3's deformation term;
* :func:`deformed_group_sums`, :func:`part_field`: a layer's deformed field from its
  :class:`~flesh.layout.DeformTable` (undeformed sums from the layer, the deformation logic
  here);
* :func:`rigid_carry_skip`: which tracked-skin vertices the rigid carry may skip (every
  primitive of every other body tested, no pruning);
* :func:`project_tracked`: the tracked skin's Newton projection with bisection fallback,
  after its carry (:func:`carry`, :func:`dq_blend`: dual-quaternion blending of the frames'
  motions, :func:`frame_motions`, :func:`mat_to_quat`), then its
  tangential relaxation near stretched edges (:func:`relax_tracked`);
* :func:`march_volumes`: local volumes by bisection along every ray;
* :func:`patch_friction`: the Coulomb tractions of one contact patch (:mod:`flesh.friction`);
* :func:`fine_grid` (on :func:`lattice`): the contact narrow phase's fine grid from the
  per-point fields (section 3.1);
* :func:`side_motion`: one side of a contact patch, its skeletons' normalised weights and
  the samples' rigid-body velocities; :func:`inside_samples`: the samples kept (depth > 0);
  :func:`patch_pressure`: a patch's damped pressure, loads, forces and totals (NumPy's
  matrix products);
* :func:`surface_triangles`: the contact surface's triangle centroids and areas from
  ``skimage.measure.marching_cubes`` itself (the narrow phase calls its compiled routine);
  :func:`march_surface`: the compiled Lewiner called from Python on the cells the narrow
  phase's one-call surface lists itself (its step-by-step form).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from flesh.deform import SPEED_EPS
from flesh.field import eval_points
from flesh.friction import _MOBILITY_FLOOR, _TINY
from flesh.layout import (
    CULL_A,
    CULL_AB,
    CULL_INV_AB2,
    CULL_R2,
    CULL_WIDTH,
    DEF_ANISO,
    DEF_C1,
    DEF_D2,
    DEF_GROUP,
    DEF_H,
    DEF_HI,
    DEF_KAPPA,
    DEF_KIND,
    DEF_LO,
    DEF_M,
    DEF_PARTNER,
    OBS_HULL0,
    OBS_HULL1,
    OBS_MAT,
    OBS_POS,
    OBS_SIZE,
    OBS_TYPE,
    PartnerKind,
)
from flesh.obstacles import sdf_into
from flesh.skeletons import skeleton_distance

_GRAD_EPS = 1e-12


# -- section 3 -----------------------------------------------------------------------------
def dilation(x, c, c1, m, h):
    """The dilation b(x) of section 3.2 and its derivative (figure 2), broadcasting."""
    x = np.asarray(x, dtype=float)
    lo = x < m
    w1 = m - c1
    t1 = (x - c1) / w1
    b1 = h * t1 * t1 * (3.0 - 2.0 * t1)
    d1 = h * 6.0 * t1 * (1.0 - t1) / w1
    L = c - m
    t = (x - m) / L
    b2 = h * (2.0 * t ** 3 - 3.0 * t * t + 1.0) - L * (t ** 3 - t * t)
    d2 = (h * (6.0 * t * t - 6.0 * t) - L * (3.0 * t * t - 2.0 * t)) / L
    return np.where(lo, b1, b2), np.where(lo, d1, d2)


def phi(x, c, c1, m, h):
    """The whole deformation term phi(x) and phi'(x) (section 3.1-3.2), broadcasting."""
    x = np.asarray(x, dtype=float)
    b, db = dilation(np.clip(x, c1, c), c, c1, m, h)
    val = np.where(x >= c, c - x, np.where(x >= c1, b, 0.0))
    der = np.where(x >= c, -1.0, np.where(x >= c1, db, 0.0))
    return val, der


def anisotropic_shape(c, c1i, mi, hi, anisotropic, D2, g):
    """Per-point (c1, m, h) of section 3.3 for direction field g = -grad f2, (M, 3)."""
    M = g.shape[0]
    speed = float(np.linalg.norm(D2))
    if not anisotropic or speed <= 0.0:
        return np.full(M, c1i), np.full(M, mi), np.full(M, hi)
    w = min(1.0, speed / SPEED_EPS)
    gn = np.sqrt(np.einsum("ij,ij->i", g, g))
    cos = np.where(gn > _GRAD_EPS, (g @ D2) / (speed * np.maximum(gn, _GRAD_EPS)), 0.0)
    c1 = c1i * (1.0 + w * cos)
    L = c - mi
    h = np.clip(hi * (c - c1i) / (c - c1), L / 3.0, 2.0 * L / 3.0)
    return c1, np.full(M, mi), h


def _obstacle_sdf(obst, k, pts):
    row = obst.rows[k]
    h0, h1 = int(row[OBS_HULL0]), int(row[OBS_HULL1])
    d = np.empty(len(pts))
    g = np.empty((len(pts), 3))
    sdf_into(np.ascontiguousarray(pts), int(row[OBS_TYPE]), row[OBS_SIZE:OBS_SIZE + 3].copy(),
             row[OBS_POS:OBS_POS + 3].copy(), row[OBS_MAT:OBS_MAT + 9].copy(),
             np.ascontiguousarray(obst.hull_n[h0:h1]), np.ascontiguousarray(obst.hull_off[h0:h1]),
             np.ascontiguousarray(obst.hull_tri[h0:h1]), d, g)
    return d, g


def _partner_sums(arrays, slot, n_partner, pts):
    v, g, _ = eval_points(pts, *arrays, np.ascontiguousarray(slot), max(n_partner, 1))
    return v, g


def deformed_group_sums(layer, points, groups):
    """NumPy oracle of ``layer.group_sums(points, groups, deformed=True)``.

    The undeformed sums come from the layer; each row of ``layer.deform`` is applied in
    order as section 3 says, vectorised over the points inside its box.
    """
    pts = np.ascontiguousarray(points, dtype=float)
    groups = [int(g) for g in groups]
    vals, grads, dom = layer.group_sums(pts, groups, deformed=False)
    D = layer.deform
    c = layer.c
    pv, pg = _partner_sums(layer.arrays, D.pslot, D.n_partner, pts)
    fv, fg = _partner_sums(D.foreign, D.fslot, D.n_partner, pts)
    pv, pg = pv + fv, pg + fg
    for row in D.rows:
        grp = int(row[DEF_GROUP])
        if grp not in groups:
            continue
        col = groups.index(grp)
        lo, hi = row[DEF_LO:DEF_LO + 3], row[DEF_HI:DEF_HI + 3]
        idx = np.nonzero(np.all((pts >= lo) & (pts <= hi), axis=1))[0]
        if not len(idx):
            continue
        if int(row[DEF_KIND]) == PartnerKind.OBSTACLE:
            d, gd = _obstacle_sdf(D.obstacles, int(row[DEF_PARTNER]), pts[idx])
            kap = row[DEF_KAPPA]
            f2, g2 = c - kap * d, -kap * gd
            x = vals[idx, col] + f2 - c
            gx = grads[idx, col] + g2
        else:
            s = int(row[DEF_PARTNER])
            f2, g2 = pv[idx, s], pg[idx, s]
            x, gx = f2, g2
        c1, m, h = anisotropic_shape(c, row[DEF_C1], row[DEF_M], row[DEF_H], row[DEF_ANISO] != 0,
                                     row[DEF_D2:DEF_D2 + 3], -g2)
        p, dp = phi(x, c, c1, m, h)
        vals[idx, col] += p
        grads[idx, col] += dp[:, None] * gx
    return vals, grads, dom


def part_field(layer, points, part, deformed=True):
    """NumPy oracle of ``layer.field(points, part)``: section 5.1's blended max."""
    p = layer.parts[layer.part(part).index]
    if deformed:
        vals, grads, _ = deformed_group_sums(layer, points, p.groups)
    else:
        vals, grads, _ = layer.group_sums(points, p.groups, deformed=False)
    if len(p.groups) == 1:
        return vals[:, 0], grads[:, 0]
    blended = vals @ p.closed_adjacency
    a = np.argmax(blended, axis=1)
    w = p.closed_adjacency[:, a].T
    return blended[np.arange(len(a)), a], np.einsum("mg,mgk->mk", w, grads)


# -- tracked skin (section 2.2) ------------------------------------------------------------
def _dist2_to_axes(pts, caps):
    """(M, P) squared distances from points (M, 3) to capsule axes (P, CULL_WIDTH)."""
    a, ab, inv = caps[:, CULL_A:CULL_A + 3], caps[:, CULL_AB:CULL_AB + 3], caps[:, CULL_INV_AB2]
    w = pts[:, None, :] - a[None]
    t = np.clip(np.einsum("mpk,pk->mp", w, ab) * inv[None], 0.0, 1.0)
    w = w - t[..., None] * ab[None]
    return np.einsum("mpk,mpk->mp", w, w)


def support_capsules(prims, prim_skel, kern, eps):
    """Each point or segment primitive's support capsule (P, CULL_WIDTH), as the culling grid
    bounds it without margin: the segment (or the point) grown by its largest radius plus
    the kernel's reach ``R - e + eps`` (at least 0)."""
    if np.any(prims[:, 0] > 1):
        raise ValueError("support_capsules: points and segments only")
    caps = np.zeros((len(prims), CULL_WIDTH))
    seg = prims[:, 0] == 1
    caps[:, CULL_A:CULL_A + 3] = prims[:, 1:4]
    caps[seg, CULL_AB:CULL_AB + 3] = prims[seg, 4:7] - prims[seg, 1:4]
    ab2 = np.einsum("pk,pk->p", caps[:, CULL_AB:CULL_AB + 3], caps[:, CULL_AB:CULL_AB + 3])
    caps[seg, CULL_INV_AB2] = 1.0 / ab2[seg]
    r = np.where(seg, np.maximum(prims[:, 10], prims[:, 11]), prims[:, 10])
    ext = np.maximum(r + kern[prim_skel, 4] - kern[prim_skel, 2] + eps[prim_skel], 0.0)
    caps[:, CULL_R2] = ext ** 2
    return caps


def rigid_carry_skip(s_prev, rad, vfr, vw, body, prim_frame, prim_skel, eps_prev, eps_now,
                     cap0, cap1, rot, trans, boxes):
    """The rule of :func:`flesh.polygonize._rigid_carry`, by brute force: a vertex is carried
    when all its carry's frames (weight > 0) are on one body, its last walk is known, its
    body's skeletons kept their eps, no support capsule of another body's primitive (cap0
    then, cap1 now: (P, CULL_WIDTH)) comes within ``rad`` of its last start s_prev (then) or
    of that start moved with its body (now), and no deformation box does. (V,) bool."""
    vb = np.where(vw > 0.0, body[vfr], -1)
    first = vb.max(axis=1)
    one = np.all((vb == first[:, None]) | (vb == -1), axis=1) & (first >= 0)
    changed = eps_prev[prim_skel] != eps_now[prim_skel]
    bad_body = np.zeros(rot.shape[0], dtype=bool)
    bad_body[body[prim_frame[changed]]] = True
    ok = one & np.isfinite(rad) & ~bad_body[np.maximum(first, 0)]
    f = np.maximum(first, 0)
    q = np.einsum("vij,vj->vi", rot[f], s_prev) + trans[f]
    r = rad[:, None]
    foreign = body[prim_frame][None, :] != f[:, None]
    hit0 = _dist2_to_axes(s_prev, cap0) < (np.sqrt(cap0[:, CULL_R2])[None] + r) ** 2
    hit1 = _dist2_to_axes(q, cap1) < (np.sqrt(cap1[:, CULL_R2])[None] + r) ** 2
    ok &= ~np.any(foreign & (hit0 | hit1), axis=1)
    for box in boxes:
        for p in (s_prev, q):
            d = np.maximum(np.maximum(box[:3] - p, 0.0), p - box[3:])
            ok &= np.einsum("vk,vk->v", d, d) > rad ** 2
    return ok


def project_tracked(skin, layer):
    """NumPy oracle of :meth:`flesh.polygonize.TrackedSkin.update` (from the rest binding):
    carry each vertex (the skin's own carry, rigid or blended), damped Newton onto its
    sheet's f = c (:func:`part_field`, or :func:`flesh.sheets.restricted_field` for a sheet
    cut from groups), bracket and bisection along the carried normal where Newton fails.

    Returns:
        ((V, 3) positions m, (V, 3) outward normals, (V,) |f - c| / |grad f| m).
    """
    from flesh.sheets import restricted_field

    x = np.empty((len(skin.local), 3))
    n = np.empty_like(x)
    res = np.empty(len(x))
    x0, d0 = carry(skin, layer)
    fields = [(lambda p: part_field(layer, p, skin.part)) if not (drop.any() or cut.any()) else
              (lambda p, drop=drop, cut=cut: restricted_field(layer, skin.part, p, drop, cut))
              for drop, cut in zip(skin.sheet_drop, skin.sheet_cut, strict=True)]
    for k, field in enumerate(fields):
        idx = np.nonzero(skin.sheet == k)[0]
        x[idx], n[idx], res[idx] = _project(field, layer.c, x0[idx], d0[idx], skin.tol,
                                            skin.max_step[idx], skin.bracket[idx], layer,
                                            skin.skeleton[idx])
    if skin.relax_from > 0:
        relax_tracked(skin, layer, fields, x, n, res)
    return x, n, res


def relax_tracked(skin, layer, fields, x, n, res):
    """NumPy oracle of the tracked skin's relaxation (:mod:`flesh.relax`), in place: the
    vertices within ``RELAX_RINGS`` edges of an edge stretched past ``skin.relax_from``,
    Gauss-Seidel in increasing vertex order toward the rest lengths (weights 1 / L^2), each
    move tangential, every round projected back onto the vertex's sheet (``fields``)."""
    from flesh.polygonize import RELAX_RINGS, RELAX_ROUNDS, RELAX_SWEEPS

    E, rest = skin.rest_edges()
    nbrs = [[] for _ in range(len(x))]
    for (a, b), ln in zip(E, rest, strict=True):
        nbrs[a].append((b, ln))
        nbrs[b].append((a, ln))
    length = np.linalg.norm(x[E[:, 0]] - x[E[:, 1]], axis=1)
    act = set(E[length > skin.relax_from * rest].ravel().tolist())
    for _ in range(RELAX_RINGS):
        act |= {j for v in act for j, _ in nbrs[v]}
    idx = np.array(sorted(act), dtype=np.int64)
    if not len(idx):
        return
    for _ in range(RELAX_ROUNDS):
        for _ in range(RELAX_SWEEPS):
            for v in idx:
                want = [(x[j] + ln * (x[v] - x[j]) / np.linalg.norm(x[v] - x[j]), ln ** -2.0)
                        for j, ln in nbrs[v]]
                w = np.array([wt for _, wt in want])
                m = (np.array([p for p, _ in want]) * w[:, None]).sum(axis=0) / w.sum() - x[v]
                x[v] += m - (m @ n[v]) * n[v]
        for k, field in enumerate(fields):
            sel = idx[skin.sheet[idx] == k]
            x[sel], n[sel], res[sel] = _project(field, layer.c, x[sel], n[sel], skin.tol,
                                                skin.max_step[sel], skin.bracket[sel], layer,
                                                skin.skeleton[sel])


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products of (..., 4) quaternions (w, x, y, z)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw],
                    axis=-1)


def mat_to_quat(R: np.ndarray) -> np.ndarray:
    """NumPy oracle of :func:`flesh.carry._mat_to_quat`: unit quaternions (F, 4) (w, x, y,
    z) of rotation matrices (F, 3, 3), w >= 0.

    Shepperd's method: from the largest of ``1 + tr``, ``1 + 2 R_ii - tr`` (4w^2, 4x^2,
    4y^2, 4z^2, the largest at least 1), so the square root is never of a small number.
    """
    R = np.asarray(R, dtype=float).reshape(-1, 3, 3)
    tr = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    cand = np.stack([tr, R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]], axis=1)
    k = np.argmax(cand, axis=1)
    q = np.empty((len(R), 4))
    w = k == 0
    s = 2.0 * np.sqrt(np.maximum(1.0 + tr[w], 0.0))  # 4w
    q[w] = np.stack([0.25 * s, (R[w, 2, 1] - R[w, 1, 2]) / s, (R[w, 0, 2] - R[w, 2, 0]) / s,
                     (R[w, 1, 0] - R[w, 0, 1]) / s], axis=1)
    for i in (1, 2, 3):
        m = k == i
        a, b, c = i - 1, i % 3, (i + 1) % 3  # the axis and the two after it
        s = 2.0 * np.sqrt(np.maximum(1.0 + 2.0 * R[m, a, a] - tr[m], 0.0))  # 4 q_a
        qi = np.empty((int(m.sum()), 4))
        qi[:, 0] = (R[m, c, b] - R[m, b, c]) / s
        qi[:, 1 + a] = 0.25 * s
        qi[:, 1 + b] = (R[m, b, a] + R[m, a, b]) / s
        qi[:, 1 + c] = (R[m, c, a] + R[m, a, c]) / s
        q[m] = qi
    q *= np.where(q[:, :1] < 0.0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def frame_motions(pos0, mat0, pos, mat) -> tuple[np.ndarray, np.ndarray]:
    """NumPy oracle of :func:`flesh.carry.frame_motions`: the rigid motion of each frame from
    its rest pose, as a unit dual quaternion.

    Args:
        pos0, mat0: (F, 3) rest positions, m, and (F, 3, 3) rest rotations of the frames.
        pos, mat: the same now.

    Returns:
        ((F, 4) real parts, (F, 4) dual parts), (w, x, y, z), of ``x -> R x + t`` with
        ``R = mat mat0^T`` and ``t = pos - R pos0``.
    """
    R = np.einsum("fij,fkj->fik", mat, mat0)
    t = pos - np.einsum("fij,fj->fi", R, pos0)
    q = mat_to_quat(R)
    d = 0.5 * _qmul(np.concatenate([np.zeros((len(t), 1)), t], axis=1), q)
    return q, d


def carry(skin, layer):
    """NumPy oracle of the tracked skin's carry before projection: rigid with each vertex's
    frame, or its frames' motions blended as dual quaternions (``skin.blend``, from the rest
    frames ``skin._rest_frames``). Returns ((V, 3) m, (V, 3) unit)."""
    if skin.blend is None:
        M = layer.frame_mat[skin.vframe]
        return (np.einsum("vij,vj->vi", M, skin.local) + layer.frame_pos[skin.vframe],
                np.einsum("vij,vj->vi", M, skin.normal_local))
    fr, w, x0, n0 = skin.blend
    real, dual = frame_motions(*skin._rest_frames, layer.frame_pos, layer.frame_mat)
    x, n = dq_blend(real, dual, fr, w, x0, n0)
    return x, n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def dq_blend(real: np.ndarray, dual: np.ndarray, frames: np.ndarray, weights: np.ndarray,
          x0: np.ndarray, n0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """NumPy oracle of :func:`flesh.carry.blend_into`: rest points and normals carried by
    their frames' motions blended as dual quaternions (normals not normalised).

    Args:
        real, dual: (F, 4) the frames' motions (:func:`frame_motions`).
        frames: (M, K) int64 frames of each point; weights: (M, K), rows summing to 1.
        x0: (M, 3) rest world points, m; n0: (M, 3) their rest unit normals.

    Returns:
        ((M, 3) carried points, m; (M, 3) carried unit normals).
    """
    qk, dk = real[frames], dual[frames]  # (M, K, 4)
    sign = np.where(np.einsum("mkj,mj->mk", qk, qk[:, 0]) < 0, -1.0, 1.0)  # one hemisphere
    w = weights * sign
    qr = np.einsum("mk,mkj->mj", w, qk)
    qd = np.einsum("mk,mkj->mj", w, dk)
    norm = np.linalg.norm(qr, axis=1, keepdims=True)
    qr, qd = qr / norm, qd / norm
    t = 2.0 * _qmul(qd, qr * np.array([1.0, -1.0, -1.0, -1.0]))[:, 1:]
    R = Rotation.from_quat(qr[:, [1, 2, 3, 0]]).as_matrix()
    return np.einsum("mij,mj->mi", R, x0) + t, np.einsum("mij,mj->mi", R, n0)


def _project(field, c, x, d_all, tol, max_step, bracket, layer, skel):
    """Newton with backtracking, then bracket + bisection along d_all (one sheet's field),
    then, where that finds no crossing, along the direction to the vertex's own skeleton
    ``skel`` up to where its kernel peaks."""
    from flesh.polygonize import (
        _GRAD_TINY,
        TRACK_NEWTON_ITERS,
    )

    x = x.copy()
    todo = np.arange(len(x))
    xp = x.copy()
    step = np.zeros_like(x)
    prev = np.full(len(x), np.inf)
    for _ in range(TRACK_NEWTON_ITERS):
        f, g = field(x[todo])
        gg = np.einsum("ij,ij->i", g, g)
        done = (gg >= _GRAD_TINY) & (np.abs(f - c) < tol * np.sqrt(gg))
        keep = ~(done | (gg < _GRAD_TINY))
        todo, f, g, gg = todo[keep], f[keep], g[keep], gg[keep]
        if not len(todo):
            break
        worse = np.abs(f - c) >= prev[todo]  # a crease: halve the last step
        w, ok = todo[worse], todo[~worse]
        step[w] *= 0.5
        prev[ok] = np.abs(f[~worse] - c)
        xp[ok] = x[ok]
        st = ((f[~worse] - c) / gg[~worse])[:, None] * g[~worse]
        ln = np.linalg.norm(st, axis=1)
        step[ok] = st * np.minimum(1.0, max_step[ok] / np.maximum(ln, 1e-300))[:, None]
        x[todo] = xp[todo] - step[todo]
    f, g = field(x)
    gn = np.linalg.norm(g, axis=1)
    fail = ~((gn * gn >= _GRAD_TINY) & (np.abs(f - c) < tol * gn))
    if fail.any():
        i = np.nonzero(fail)[0]
        x0, f0 = x[i], f[i] - c
        t, found = _bracket(field, c, x0, f0, d_all[i], bracket[i])
        d = d_all[i].copy()
        lost = np.nonzero(~found)[0]
        for s in np.unique(skel[i][lost]):
            q = lost[skel[i][lost] == s]
            dist, grad, _ = skeleton_distance(layer.prims[layer.prim_skel == s],
                                              layer.e[s], x0[q])
            half = np.maximum(dist - layer.eps[s], 0.0)
            q = q[half > 0]
            t[q], found[q] = _bracket(field, c, x0[q], f0[q], -grad[half > 0], half[half > 0])
            d[q] = -grad[half > 0]
        x[i] = x0 + t[:, None] * d
        f[i], g[i] = field(x[i])
        gn = np.linalg.norm(g, axis=1)
    n = -g / np.maximum(gn, 1e-300)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        res = np.where(gn > 0, np.abs(f - c) / np.maximum(gn, 1e-300),
                       np.where(f == c, 0.0, np.inf))
    return x, n, res


def _bracket(field, c, x0, f0, d, L):
    """Bracket f = c along +-d up to L (+ side first) from x0 (f - c = f0 there), then
    bisect: ((m,) t, 0 where none was found; (m,) found)."""
    from flesh.polygonize import _TRACK_BISECTIONS, _TRACK_BRACKET_SAMPLES

    m = len(x0)
    t_in, t_out, found = np.zeros(m), np.zeros(m), np.zeros(m, dtype=bool)
    for sgn in (1.0, -1.0):
        f_prev, t_prev = f0.copy(), np.zeros(m)
        for j in range(1, _TRACK_BRACKET_SAMPLES + 1):
            t = sgn * L * j / _TRACK_BRACKET_SAMPLES
            fj = field(x0 + t[:, None] * d)[0] - c
            hit = ~found & ((fj >= 0) != (f_prev >= 0))
            t_in = np.where(hit, np.where(fj >= 0, t, t_prev), t_in)
            t_out = np.where(hit, np.where(fj >= 0, t_prev, t), t_out)
            found |= hit
            f_prev, t_prev = fj, t
    for _ in range(_TRACK_BISECTIONS):
        tm = 0.5 * (t_in + t_out)
        inside = field(x0 + tm[:, None] * d)[0] >= c
        t_in = np.where(inside, tm, t_in)
        t_out = np.where(inside, t_out, tm)
    return np.where(found, 0.5 * (t_in + t_out), 0.0), found


# -- local volumes (section 4.1) -----------------------------------------------------------
def _owned(lv, layer, pts, rays):
    """(m,) bool: points on rays are in their piece's Voronoi region (unclipped rays: all)."""
    from flesh.skeletons import prim_sdf_batch

    R = lv.rays
    out = np.ones(len(pts), dtype=bool)
    for i, r in enumerate(rays):
        o0, o1 = R.own0[r], R.own1[r]
        if o0 < 0:
            continue
        s = R.skel[r]
        own = min(prim_sdf_batch(layer.prims[q], pts[i:i + 1])[0][0] for q in range(o0, o1 + 1))
        other = [prim_sdf_batch(layer.prims[q], pts[i:i + 1])[0][0]
                 for q in range(R.pstart[s], R.pstart[s + 1]) if q < o0 or q > o1]
        out[i] = (min(other) if other else np.inf) - own >= 0.0
    return out


def march_volumes(lv, layer):
    """NumPy oracle of :meth:`flesh.volume.LocalVolumes.compute` (cold): every ray marched
    in equal steps on the deformed field of :func:`part_field` (section 3) and the undeformed
    territories, its first exit bisected to the same tolerance.

    Returns:
        (n_skeletons,) volumes, m^3.
    """
    from flesh.volume import _MARCH_OVERSHOOT

    R = lv.rays
    M = layer.frame_mat[R.frame]
    o = np.einsum("nij,nj->ni", M, R.orig) + layer.frame_pos[R.frame]
    u = np.einsum("nij,nj->ni", M, R.dirs)
    tmax = R.tbase + R.tscale * (layer.R - layer.e + layer.eps)[R.skel]
    h = np.maximum(tmax, 0.0) / lv.n_march
    kmax = _MARCH_OVERSHOOT * lv.n_march
    vol = np.zeros(layer.n_skeletons)
    for p in layer.parts:
        idx = np.concatenate([np.arange(R.start[s], R.start[s + 1]) for s in p.skeletons])
        oo, uu, hh, sk = o[idx], u[idx], h[idx], R.skel[idx]

        def inside(tt, sel, oo=oo, uu=uu, sk=sk, p=p, idx=idx):
            pts = oo[sel] + tt[:, None] * uu[sel]
            f, _ = part_field(layer, pts, p.index)
            dom = layer.territories(pts, p.index)
            return (f >= layer.c) & (dom == sk[sel]) & _owned(lv, layer, pts, idx[sel])

        m = len(idx)
        tol = hh * 0.5 ** lv.n_bisect
        lo, hi = np.zeros(m), np.full(m, -1.0)
        ok = (hh > 0) & inside(np.zeros(m), np.arange(m))
        active = np.nonzero(ok)[0]
        for k in range(1, kmax + 1):
            if active.size == 0:
                break
            tt = k * hh[active]
            ins = inside(tt, active)
            lo[active[ins]] = tt[ins]
            hi[active[~ins]] = tt[~ins]
            active = active[ins]
        br = np.nonzero(ok & (hi >= 0))[0]
        for _ in range(4 * lv.n_bisect):
            br = br[hi[br] - lo[br] > tol[br]]
            if br.size == 0:
                break
            mid = 0.5 * (lo[br] + hi[br])
            ins = inside(mid, br)
            lo[br[ins]] = mid[ins]
            hi[br[~ins]] = mid[~ins]
        t = np.where(ok, np.where(hi >= 0, 0.5 * (lo + np.maximum(hi, 0)), lo), 0.0)
        np.add.at(vol, sk, R.weight[idx] * t ** R.power[idx])
    return vol


# -- friction (flesh.friction) ------------------------------------------------------------
def _friction_basis(n: np.ndarray) -> np.ndarray:
    """(3, 2) orthonormal basis of the plane normal to the unit vector n."""
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1)
    return np.stack([t1, np.cross(n, t1)], axis=1)


def patch_friction(mu: float, beta: float, gamma: float, h: float, x: np.ndarray,
                   n: np.ndarray, areas: np.ndarray, pressure: np.ndarray, vrel: np.ndarray,
                   Ainv: np.ndarray, anchor: np.ndarray | None):
    """Friction tractions of one patch (:mod:`flesh.friction`'s docstring), in NumPy.

    Args:
        mu: Coulomb coefficient (>= 0).
        beta, gamma: velocity and anchor gains (dimensionless; :func:`stable_gains`).
        h: timestep, s.
        x: (K, 3) samples, m. n: (K, 3) unit normals pushing side 1 away from side 2.
        areas: (K,) m^2. pressure: (K,) Pa.
        vrel: (K, 3) velocity of side 1 minus side 2 at the samples, m/s.
        Ainv: (3, 3) the sides' relative inverse inertia at the patch, 1/kg.
        anchor: (3,) the anchor s of the previous step (None: a new contact), m.

    Returns:
        (tau (K, 3) tractions on side 1 in Pa, new anchor (3,) m, mean slip speed m/s), or
        None when nothing can slide (no normal force, mu = 0, or both sides immobile).
    """
    load = areas * pressure
    N = float(load.sum())
    if not (mu > 0.0 and N > 0.0):
        return None
    c = load / N
    u = vrel - n * np.einsum("ij,ij->i", vrel, n)[:, None]  # tangential slip per sample
    nbar = c @ n
    nn = float(np.linalg.norm(nbar))
    if nn <= _TINY:
        return None
    nbar = nbar / nn
    B = _friction_basis(nbar)
    Ainv = np.asarray(Ainv, dtype=float)
    Att = B.T @ Ainv @ B
    if not float(np.trace(Ainv)) > 0.0:
        return None  # neither side can move
    floor = _MOBILITY_FLOOR * float(np.trace(Ainv))
    if not float(np.trace(Att)) > floor:  # mobile only along the normal: kinetic, per sample
        mag = np.linalg.norm(u, axis=1)
        tau = -(mu * pressure / np.where(mag > _TINY, mag, np.inf))[:, None] * u
        return tau, np.zeros(3), float(np.linalg.norm(c @ u))
    Mtt = np.linalg.inv(Att + floor * np.eye(2))
    Mt = B @ Mtt @ B.T
    s = np.zeros(3) if anchor is None else anchor - nbar * float(anchor @ nbar)
    Fs = (gamma / (h * h)) * (Mt @ s)
    fs = float(np.linalg.norm(Fs))
    if fs > mu * N:  # slipping: the anchor follows, on the edge of the friction cone
        s *= mu * N / fs
        Fs *= mu * N / fs
    tau = -(pressure / N)[:, None] * ((beta / h) * (u @ Mt.T) + Fs)
    tau -= n * np.einsum("ij,ij->i", tau, n)[:, None]
    mag = np.sqrt(np.einsum("ij,ij->i", tau, tau))
    lim = mu * pressure
    over = mag > lim
    if over.any():
        tau[over] *= (lim[over] / np.maximum(mag[over], _TINY))[:, None]
    ubar = c @ u
    s_new = s + h * ubar
    s_new -= nbar * float(s_new @ nbar)
    return tau, s_new, float(math.sqrt(float(ubar @ ubar)))


# -- section 3.1: the contact narrow phase's grids ----------------------------------------
def lattice(lo, hi, dims) -> np.ndarray:
    """The points of a contact grid: ``np.linspace`` axes, C order (M, 3)."""
    axes = [np.linspace(lo[a], hi[a], dims[a]) for a in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def fine_grid(f1, g1, f2, g2, pts, dims, c, rh, msp, min_inside):
    """The fine grid of :func:`flesh.contact._fine_kernel` between two layer groups from
    both fields at the grid points (f (M,), g (M, 3)): (counts (near, both, completed),
    near box (6,), mask (M,), done (M,), vol (M,) float32 with NaN where the kernel leaves it
    unwritten (not completed: outside done))."""
    n1, n2 = np.linalg.norm(g1, axis=1), np.linalg.norm(g2, axis=1)
    mask = f1 + n1 * msp >= c
    done = f1 + n1 * rh >= c
    near = done & (f2 + n2 * rh >= c)
    both = done & (f1 >= c) & (f2 >= c)
    box = (np.concatenate([pts[near].min(0), pts[near].max(0)]) if near.any()
           else np.array([np.inf] * 3 + [-np.inf] * 3))
    completed = near.any() and both.sum() >= min_inside
    vol = np.full(len(pts), np.nan, dtype=np.float32)
    vol[done] = (f1 - f2)[done]
    if completed:
        # marching cubes reads a point when a cell with a masked origin has it as a corner
        m3 = mask.reshape(dims)
        read = np.zeros(dims, dtype=bool)
        for di in range(2):
            for dj in range(2):
                for dk in range(2):
                    read[di:, dj:, dk:] |= m3[:dims[0] - di, :dims[1] - dj, :dims[2] - dk]
        rest = ~done
        vol[rest] = np.where(read.reshape(-1)[rest], (f1 - f2)[rest], 0.0)
    return (np.array([near.sum(), both.sum(), int(completed)]), box, mask, done, vol)


def fine_grid_rigid(f1, g1, sd, dims, c, rh, msp, min_inside, pts):
    """The fine grid of :mod:`flesh.contact` against an obstacle (``_rigid_sdf``,
    ``_rigid_tally``) from side 1's field (f1 (M,), g1 (M, 3)) and the obstacle's sdf (M,) at
    the grid points: (counts (near, both, completed), near box (6,), mask (M,), done (M,),
    vol (M,) float32 = the sdf)."""
    n1 = np.linalg.norm(g1, axis=1)
    done = sd - rh <= 0.0
    inside = f1 + n1 * msp >= c
    mask = done & inside
    near = done & (f1 + n1 * rh >= c)
    both = done & (f1 >= c) & (sd <= 0.0)
    box = (np.concatenate([pts[near].min(0), pts[near].max(0)]) if near.any()
           else np.array([np.inf] * 3 + [-np.inf] * 3))
    completed = near.any() and both.sum() >= min_inside
    vol = sd.astype(np.float32)
    if completed:
        # marching cubes reads the mask only at the origins of cells whose sdf changes sign
        # (or touches 0): there it is side 1's test too
        v = vol.reshape(dims)
        pos = np.zeros(tuple(np.asarray(dims) - 1), dtype=bool)
        neg = np.zeros_like(pos)
        for di in range(2):
            for dj in range(2):
                for dk in range(2):
                    w = v[di:dims[0] - 1 + di, dj:dims[1] - 1 + dj, dk:dims[2] - 1 + dk]
                    pos |= w >= 0.0
                    neg |= w <= 0.0
        change = np.zeros(dims, dtype=bool)
        change[:-1, :-1, :-1] = pos & neg
        mask |= change.reshape(-1) & inside
    return (np.array([near.sum(), both.sum(), int(completed)]), box, mask, done, vol)


# -- soft substances (flesh.substance) -------------------------------------------------------
def substance_forces(pos, vel, part, k, r0, rc, mu):
    """NumPy oracle of :meth:`flesh.substance.Substance.forces`: the pairs of one part closer
    than rc from ``scipy.spatial.cKDTree``, the forces summed with ``np.bincount``."""
    from scipy.spatial import cKDTree

    out = np.zeros_like(pos)
    pairs = cKDTree(pos).query_pairs(rc, output_type="ndarray")
    if len(pairs) == 0:
        return out
    pairs = pairs[part[pairs[:, 0]] == part[pairs[:, 1]]]
    i, j = pairs[:, 0], pairs[:, 1]
    d = pos[i] - pos[j]
    r = np.sqrt(np.einsum("ij,ij->i", d, d))
    keep = (r < rc) & (r > 1e-12)
    i, j, d, r = i[keep], j[keep], d[keep], r[keep]
    q = r / rc
    w = (1.0 - q * q) ** 2
    f = (k * (r0 - r) * w / r)[:, None] * d - (mu * w)[:, None] * (vel[i] - vel[j])
    for a in range(3):
        out[:, a] += np.bincount(i, f[:, a], minlength=len(pos))
        out[:, a] -= np.bincount(j, f[:, a], minlength=len(pos))
    return out


def side_motion(W, t0, t1, v, sk, x):
    """(weights (K, s), velocities (K, 3)) of one side of a patch: W's columns [t0, t1)
    normalised to sum 1 per sample (uniform where all are 0; one column: ones), and the
    weighted sum of the skeletons' velocity fields ``v_j + omega_j x (x - o_j)`` (rows
    v[sk[j]] = [v, omega, o]; None: zeros)."""
    w = W[:, t0:t1]
    if w.shape[1] == 1:
        wn = np.ones((len(w), 1))
    else:
        tot = w.sum(axis=1, keepdims=True)
        wn = np.where(tot > 0, w / np.maximum(tot, 1e-300), 1.0 / w.shape[1])
    out = np.zeros_like(x)
    if v is not None:
        for j, s in enumerate(sk):
            r = v[s]
            d = x - r[6:9]
            rot = np.stack([r[4] * d[:, 2] - r[5] * d[:, 1], r[5] * d[:, 0] - r[3] * d[:, 2],
                            r[3] * d[:, 1] - r[4] * d[:, 0]], axis=1)
            out += wn[:, j:j + 1] * (r[0:3] + rot)
    return wn, out


def patch_pressure(areas, depth, n, v1, v2, P, D, tau=None):
    """A contact patch's pressure and forces as NumPy writes them (section 3.1, the damping
    on the depth-weighted mean approach; section 3.3's load-weighted relative velocity):
    (pressure (K,), load (K,), fk (K, 3) with friction's ``areas tau`` added, total (3,),
    friction total (3,), relative velocity of side 2 (3,))."""
    wd = areas * depth
    dv = v2 - v1
    vbar = (wd @ dv) / max(float(wd.sum()), 1e-300)
    pressure = np.maximum(P * depth + D * (n @ vbar), 0.0)
    load = areas * pressure
    fk = load[:, None] * n
    ft = np.zeros(3)
    if tau is not None:
        fk = fk + areas[:, None] * tau
        ft = (areas[:, None] * tau).sum(axis=0)
    tot = load.sum()
    wn = load / tot if tot > 0 else np.full(len(areas), 1.0 / len(areas))
    return pressure, load, fk, fk.sum(axis=0), ft, wn @ dv


def inside_samples(rigid, c, f1, g1, f2, g2, W, x, areas):
    """The contact samples inside both objects, in order: (x, areas, depth, normal
    direction, W) where depth = f1 - c (between layers (f1 + f2)/2 - c) > 0 and area > 0;
    the direction g1 - g2 (rigid: g2)."""
    depth = f1 - c if rigid else 0.5 * (f1 + f2) - c
    keep = (depth > 0.0) & (areas > 0.0)
    gs = g2 if rigid else g1 - g2
    return x[keep], areas[keep], depth[keep], gs[keep], W[keep]


def skin_quality(layer, part, vertices, faces, vertex_skeleton, rest_edges, rest_length,
                 vertex_sheet, sheet_drops, sheet_cuts):
    """:func:`flesh.skin_quality.measure` in NumPy: each edge's midpoint and each triangle's
    centroid gathered sheet by sheet (the sheet of its first vertex), measured against that
    sheet's field; returns (max stretch, max midpoint, max centroid) in thicknesses."""
    from flesh.polygonize import sheet_bundle
    from flesh.skin_quality import _relative_distances, _worst

    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    E = np.asarray(rest_edges, dtype=np.int64)
    e_v = layer.e[vertex_skeleton]
    length = np.linalg.norm(v[E[:, 0]] - v[E[:, 1]], axis=1)
    stretch = float(np.max(length / np.maximum(rest_length, 1e-300)))
    es, fs = vertex_sheet[E[:, 0]], vertex_sheet[f[:, 0]]
    mid = cen = 0.0
    for k in np.unique(vertex_sheet):
        F = sheet_bundle(layer, part, sheet_drops[k], sheet_cuts[k])
        ie, it = np.flatnonzero(es == k), np.flatnonzero(fs == k)
        a, b = E[ie, 0], E[ie, 1]
        m = _worst(_relative_distances(F, 0.5 * (v[a] + v[b]), np.minimum(e_v[a], e_v[b])))
        a, b, d = f[it, 0], f[it, 1], f[it, 2]
        c = _worst(_relative_distances(F, (v[a] + v[b] + v[d]) / 3.0,
                                       np.minimum(e_v[a], np.minimum(e_v[b], e_v[d]))))
        mid = m if not m <= mid else mid
        cen = c if not c <= cen else cen
    return stretch, mid, cen


def surface_triangles(vol, mask, spacing, tlo):
    """Centroids (T, 3) and areas (T,) of the triangles of ``skimage.measure.marching_cubes``
    (level 0, masked, degenerate triangles kept) of vol, shifted by the grid origin tlo, or
    None where it finds no surface (it raises)."""
    from skimage.measure import marching_cubes

    try:
        verts, faces, _, _ = marching_cubes(vol, 0.0, spacing=spacing, mask=mask,
                                            allow_degenerate=True)
    except (ValueError, RuntimeError):
        return None
    a, b, d = (verts[faces[:, i]].astype(np.float64) + tlo for i in range(3))
    x = (a + b + d) / 3.0
    u, v = b - a, d - a
    nx = u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1]
    ny = u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2]
    nz = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    return x, 0.5 * np.sqrt(nx * nx + ny * ny + nz * nz)


def relative_poses(xpos, xquat, parent, bodies):
    """:func:`flesh.bodytree.relative_poses` in NumPy (the NumPy expressions it replaced):
    each body's pose in its parent's frame, ((M, 3), (M, 4) wxyz)."""
    from flesh.bodytree import _quat_mul
    from flesh.vec import rotate

    p = parent[bodies]
    qp_inv = xquat[p] * np.array([1.0, -1.0, -1.0, -1.0])
    pos = rotate(qp_inv, xpos[bodies] - xpos[p])
    quat = _quat_mul(qp_inv, xquat[bodies])
    return pos, quat / np.linalg.norm(quat, axis=1, keepdims=True)


def side_bodies(bodies, w, c, x, sign):
    """NumPy reference of :func:`flesh.friction.side_bodies` (its previous NumPy form): one
    side of a patch as (body ids, signed weights, points), NumPy's column sums and matmul,
    each body's columns added in column order as Python floats."""
    cw = c[:, None] * w  # (K, s)
    W = cw.sum(axis=0)
    ok = (W > 0) & (bodies > 0)
    if not ok.any():
        return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 3))
    Wk = W[ok]
    pts = (cw[:, ok].T @ x) / Wk[:, None]
    acc: dict = {}
    for b, wj, wp in zip(bodies[ok].tolist(), Wk.tolist(), (Wk[:, None] * pts).tolist(),
                         strict=True):
        t = acc.setdefault(b, [0.0, 0.0, 0.0, 0.0])
        t[0] += wj
        t[1] += wp[0]
        t[2] += wp[1]
        t[3] += wp[2]
    ub = sorted(acc)
    Wb = np.array([acc[b][0] for b in ub])
    Pb = np.array([acc[b][1:] for b in ub])
    return np.array(ub, dtype=np.int64), sign * Wb, Pb / Wb[:, None]


def march_surface(vol: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lewiner marching cubes of a fine grid at 0 over its masked cells
    (:func:`flesh.marching.march`), called step by step: what scikit-image's routine
    returns for ``mask`` (which it reads at a cell's far corner), bit for bit, and what
    :func:`flesh.contact._surface` marches in one call.

    Args:
        vol: (n0, n1, n2) float32, C order; mask: (n0, n1, n2) bool.

    Returns:
        ((V, 3) float32 vertices in index units, axis order; (3 T,) int64 faces, ascent order).
    """
    from flesh import marching

    # C order (argwhere's rows), as lewiner needs: the cells whose far corner is masked
    cells = np.ascontiguousarray(np.argwhere(mask[1:, 1:, 1:]))
    verts, faces = marching.march(vol, cells)  # views: used before the next march
    return verts.copy(), faces.reshape(-1).copy()
