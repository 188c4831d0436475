"""Masked marching cubes, compiled: scikit-image's Lewiner variant, vertex for vertex.

The narrow band (:func:`flesh.polygonize.skin_arrays`) hands marching cubes a volume of
~500k points of which ~13k cells change sign. ``skimage.measure.marching_cubes`` with a
mask scans every cell's mask entry, and per visited cell it also interpolates a gradient
and a value for every vertex, which the skin does not read (its normals are the field's
analytic gradient). The contact surface (:func:`flesh.contact._surface`) marches its
fine grids' masked cells with it too. :func:`lewiner` visits a list of cells and computes
the same vertices and faces, in the same order and to the same bits, and nothing else: the
same case table,
ambiguity tests and tilings (Lewiner et al. 2003, "Efficient implementation of Marching
Cubes' cases with topological guarantees"), read from scikit-image's own lookup tables
(:func:`tables`), the same vertex interpolation in float64 rounded to float32, and the
same vertex numbering (one vertex per crossed edge, numbered in the order the cells, in C
order, first meet it). tests/test_marching.py holds it to scikit-image's output bit for bit.

Bit identity means following scikit-image's implementation of the cases
(``skimage/measure/_marching_cubes_lewiner_cy.pyx``, BSD-3-Clause, (c) the scikit-image
team) step for step; its tables are read from the installed package, not copied here.
Measured on the 128^3 bench character: 6.50 -> 0.90 ms against scikit-image's masked call.

Must not import mujoco or rerun.
"""

from __future__ import annotations

import threading

import numba as nb
import numpy as np
from skimage.measure import _marching_cubes_lewiner as _skl
from skimage.measure import _marching_cubes_lewiner_luts as _luts

from flesh.layout import INLINED, NOT_INLINED, MCTables, MCWork

_NBI = dict(cache=True, **INLINED, error_model="numpy")
_NBC = dict(cache=True, **NOT_INLINED, error_model="numpy")  # called, not inlined
_EPS = float(np.spacing(1.0))  # the tables' tests' tolerance (scikit-image's FLT_EPSILON)

# the tilings, in the order of MCTables.tile_off (cases 10 and 12: their five in one order)
_TILINGS = ("1", "2", "3_1", "3_2", "4_1", "4_2", "5", "6_1_1", "6_1_2", "6_2", "7_1", "7_2",
            "7_3", "7_4_1", "7_4_2", "8", "9", "10_1_1", "10_1_1_", "10_1_2", "10_2", "10_2_",
            "11", "12_1_1", "12_1_1_", "12_1_2", "12_2", "12_2_", "13_1", "13_1_", "13_2",
            "13_2_", "13_3", "13_3_", "13_4", "13_5_1", "13_5_2", "14")
(_T1, _T2, _T3_1, _T3_2, _T4_1, _T4_2, _T5, _T6_1_1, _T6_1_2, _T6_2, _T7_1, _T7_2, _T7_3,
 _T7_4_1, _T7_4_2, _T8, _T9, _T10_1_1, _T10_1_1_, _T10_1_2, _T10_2, _T10_2_, _T11,
 _T12_1_1, _T12_1_1_, _T12_1_2, _T12_2, _T12_2_, _T13_1, _T13_1_, _T13_2, _T13_2_, _T13_3,
 _T13_3_, _T13_4, _T13_5_1, _T13_5_2, _T14) = range(len(_TILINGS))
# the cases without a test: case -> (tiling, triangles)
_PLAIN = {1: (_T1, 1), 2: (_T2, 2), 5: (_T5, 3), 8: (_T8, 2), 9: (_T9, 4), 11: (_T11, 4),
          14: (_T14, 4)}
# corners (cube numbering: 0 (0,0,0), 1 (1,0,0), 2 (1,1,0), 3 (0,1,0), then 4-7 one layer up)
# A, B, C, D of each face test 1..6
_FACE_CORNERS = ((0, 0, 0, 0), (0, 4, 5, 1), (1, 5, 6, 2), (2, 6, 7, 3), (3, 7, 4, 0),
                 (0, 3, 2, 1), (4, 7, 6, 5))
# the interior test along a reference edge e: t = v[a] / (v[a] - v[b] + eps) on the edge
# (a, b), and B, C, D interpolated at t along three parallel edges (p, q): v[p] + (v[q] - v[p]) t
_INNER = ((0, 1, 3, 2, 7, 6, 4, 5), (1, 2, 0, 3, 4, 7, 5, 6), (2, 3, 1, 0, 5, 4, 6, 7),
          (3, 0, 2, 1, 6, 5, 7, 4), (4, 5, 7, 6, 3, 2, 0, 1), (5, 6, 4, 7, 0, 3, 1, 2),
          (6, 7, 5, 4, 1, 0, 2, 3), (7, 4, 6, 5, 2, 1, 3, 0), (0, 4, 3, 7, 2, 6, 1, 5),
          (1, 5, 0, 4, 3, 7, 2, 6), (2, 6, 1, 5, 0, 4, 3, 7), (3, 7, 2, 6, 1, 5, 0, 4))
# the cube corner at offset (dx, dy, dz), indexed dz 4 + dy 2 + dx
_AT_OFFSET = (0, 1, 3, 2, 4, 5, 7, 6)

_TABLES: list = []


def tables() -> MCTables:
    """scikit-image's Lewiner tables as one :class:`~flesh.layout.MCTables` (made once)."""
    if _TABLES:
        return _TABLES[0]
    arr = {}
    for name in ("CASES", "TEST3", "TEST4", "TEST6", "TEST7", "TEST10", "TEST12", "TEST13",
                 "SUBCONFIG13") + tuple("TILING" + t for t in _TILINGS):
        arr[name] = _skl._to_array(getattr(_luts, name)).astype(np.int64)
    edges = np.zeros((13, 6), dtype=np.int64)
    for a, rel in enumerate((_skl.EDGETORELATIVEPOSX, _skl.EDGETORELATIVEPOSY,
                             _skl.EDGETORELATIVEPOSZ)):
        edges[:12, 2 * a:2 * a + 2] = rel
    tiles = [arr["TILING" + t] for t in _TILINGS]
    off = np.cumsum([0] + [t.size for t in tiles])[:-1]
    l1 = [t.shape[1] if t.ndim == 2 else t.shape[1] * t.shape[2] for t in tiles]
    l2 = [1 if t.ndim == 2 else t.shape[2] for t in tiles]
    plain = np.zeros((15, 2), dtype=np.int64)
    for case, (tile, nt) in _PLAIN.items():
        plain[case] = tile, nt
    T = MCTables(edges, arr["CASES"], plain, arr["TEST3"], arr["TEST4"], arr["TEST6"],
                 arr["TEST7"], arr["TEST10"], arr["TEST12"], arr["TEST13"], arr["SUBCONFIG13"],
                 np.concatenate([t.ravel() for t in tiles]), np.asarray(off, dtype=np.int64),
                 np.asarray(l1, dtype=np.int64), np.asarray(l2, dtype=np.int64),
                 np.array(_FACE_CORNERS, dtype=np.int64), np.array(_INNER, dtype=np.int64),
                 np.array(_AT_OFFSET, dtype=np.int64))
    _TABLES.append(T)
    return T


_BUFFERS = threading.local()  # per thread, by name: reused buffers, grown as needed


def scratch(name: str, n: int, dtype) -> np.ndarray:
    """A reused 1-D buffer of ``n`` items (contents undefined) kept per thread under
    ``name``: fresh large arrays each call cost page faults (~2 us each here)."""
    buf = getattr(_BUFFERS, name, None)
    if buf is None or buf.size < n:
        buf = np.empty(n + n // 4, dtype=dtype)
        setattr(_BUFFERS, name, buf)
    return buf[:n]


def march(vol: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`lewiner` into buffers kept per thread (fresh ones each call cost page faults:
    the narrow band marches ~13k cells a frame, contact a few grids a step).

    Args:
        vol: (n0, n1, n2) float32, C order; cells: (K, 3) int64 min corners in C order.

    Returns:
        ((V, 3) float32 vertices in index units, axis order; (F, 3) int64 faces, ascent
        order): views of the buffers, valid until this thread's next call.
    """
    n0, n1, n2 = vol.shape
    k = max(len(cells), 1)
    W = MCWork(scratch("mc_layers", 8 * n1 * n2, np.int64).reshape(2, 4 * n1 * n2),
               scratch("mc_verts", 39 * k, np.float32).reshape(13 * k, 3),
               scratch("mc_faces", 36 * k, np.int64), scratch("mc_v", 8, np.float64),
               scratch("mc_n", 2, np.int64))
    nv, nf = lewiner(vol, cells, tables(), W)
    return W.verts[:nv], W.faces[:3 * nf].reshape(nf, 3)


def work(nx: int, ny: int, cells: int) -> MCWork:
    """Buffers of :func:`lewiner` for a volume of ``(nz, ny, nx)`` points and at most
    ``cells`` listed cells (each makes at most 13 vertices and 12 triangles)."""
    return MCWork(np.empty((2, 4 * nx * ny), dtype=np.int64),
                  np.empty((13 * cells, 3), dtype=np.float32),
                  np.empty(36 * cells, dtype=np.int64), np.empty(8), np.zeros(2, dtype=np.int64))


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def lewiner(vol, cells, T, W):
    """Marching cubes of ``vol`` at 0 over the listed cells: the vertices and faces of
    ``skimage.measure.marching_cubes(vol, 0.0, mask=mask, gradient_direction="ascent")``,
    bit for bit, where ``mask`` marks each listed cell at its max corner.

    Args:
        vol: (n0, n1, n2) float32, read at the listed cells' corners only.
        cells: (K, 3) int64 the cells' min corners, in C order (increasing ``(i n1 + j)
            n2 + k``), each once.
        T: :func:`tables`; W: :func:`work` for ``(n0, n1, n2)`` and at least K cells.

    Returns:
        (V, F): ``W.verts[:V]`` the vertices (grid index units, axis order), ``W.faces[:3 F]``
        the triangles' vertex indices, three a triangle (outward for ``vol`` larger inside).

    Compiled without reference counting: a bundle's array read in a loop would count a
    reference at every read.
    """
    n2 = vol.shape[2]
    for a in range(2):
        for i in range(W.layers.shape[1]):
            W.layers[a, i] = -1
    W.n[0] = 0
    W.n[1] = 0
    v = W.v
    z_cur = np.int64(-2)
    start = np.int64(0)  # vertices made before the current layer of cells
    start_prev = np.int64(0)  # ... before the previous one
    for q in range(cells.shape[0]):
        z, y, x = cells[q, 0], cells[q, 1], cells[q, 2]
        if z != z_cur:  # a new layer: the previous one is z - 1's, or none was listed
            start_prev = start if z == z_cur + 1 else W.n[0]
            start = W.n[0]
            z_cur = z
        index = _corners(vol, z, y, x, v)
        case = T.cases[index, 0]
        if case > 0:
            config = T.cases[index, 1]
            tile, sub, nt = _tiling(case, config, v, T)
            _emit(tile, config, sub, nt, z, y, x, n2, start_prev, start, T, W)
    return W.n[0], W.n[1] // 3


@nb.njit(**_NBI)
def _corners(vol, z, y, x, v):
    """The cube's eight corner values into v (cube numbering) and its case index."""
    v[0] = vol[z, y, x]
    v[1] = vol[z, y, x + 1]
    v[2] = vol[z, y + 1, x + 1]
    v[3] = vol[z, y + 1, x]
    v[4] = vol[z + 1, y, x]
    v[5] = vol[z + 1, y, x + 1]
    v[6] = vol[z + 1, y + 1, x + 1]
    v[7] = vol[z + 1, y + 1, x]
    index = 0
    for i in range(8):
        if v[i] > 0.0:
            index += 1 << i
    return index


@nb.njit(**_NBI)
def _tiling(case, config, v, T):
    """(tiling, sub-tiling, triangles) of a cube of the given case and configuration."""
    if T.plain[case, 1] > 0:
        return T.plain[case, 0], 0, T.plain[case, 1]
    return _ambiguous(case, config, v, T)


@nb.njit(**_NBC)
def _ambiguous(case, config, v, T):
    """:func:`_tiling` of the cases with face or interior tests (3, 4, 6, 7, 10, 12, 13):
    called, not inlined (they are rare on a smooth surface, and each inlined copy of the
    tests cost seconds of a first run's compilation). Integer arguments of the calls below
    are ``np.int64``, not literals: a literal compiles a specialisation of its own."""
    if case == 3:
        if _face(v, T.test3[config], T):
            return _T3_2, 0, 4
        return _T3_1, 0, 2
    if case == 4:
        if _internal(v, T, case, config, np.int64(0), T.test4[config]):
            return _T4_1, 0, 2
        return _T4_2, 0, 6
    if case == 6:
        if _face(v, T.test6[config, 0], T):
            return _T6_2, 0, 5
        if _internal(v, T, case, config, np.int64(0), T.test6[config, 1]):
            return _T6_1_1, 0, 3
        return _T6_1_2, 0, 9
    if case == 7:
        return _case7(config, v, T)
    if case == 10 or case == 12:
        return _case10_12(case, config, v, T)
    return _case13(config, v, T)


@nb.njit(**_NBI)
def _case7(config, v, T):
    s = _face_bits(v, T.test7, config, np.int64(3), T)
    if s == 0:
        return _T7_1, 0, 3
    if s == 7:
        if _internal(v, T, np.int64(7), config, np.int64(7), T.test7[config, 3]):
            return _T7_4_2, 0, 9
        return _T7_4_1, 0, 5
    if s == 1 or s == 2 or s == 4:
        return _T7_2, s // 2, 5  # 0, 1, 2
    if s == 3:
        return _T7_3, 0, 9
    if s == 5:
        return _T7_3, 1, 9
    return _T7_3, 2, 9


@nb.njit(**_NBI)
def _case10_12(case, config, v, T):
    test = T.test10 if case == 10 else T.test12
    base = _T10_1_1 if case == 10 else _T12_1_1  # then X_1_1_, X_1_2, X_2, X_2_
    a = _face(v, test[config, 0], T)
    b = _face(v, test[config, 1], T)
    if a and b:
        return base + 1, 0, 4
    if a:
        return base + 3, 0, 8
    if b:
        return base + 4, 0, 8
    if _internal(v, T, case, config, np.int64(0), test[config, 2]):
        return base, 0, 4
    return base + 2, 0, 8


@nb.njit(**_NBI)
def _case13(config, v, T):
    s = T.sub13[_face_bits(v, T.test13, config, np.int64(6), T)]
    if s == 0:
        return _T13_1, 0, 4
    if 1 <= s <= 6:
        return _T13_2, s - 1, 6
    if 7 <= s <= 18:
        return _T13_3, s - 7, 10
    if 19 <= s <= 22:
        return _T13_4, s - 19, 12
    if 23 <= s <= 26:
        if _internal(v, T, np.int64(13), config, s - 23, T.test13[config, 6]):
            return _T13_5_1, s - 23, 6
        return _T13_5_2, s - 23, 10
    if 27 <= s <= 38:
        return _T13_3_, s - 27, 10
    if 39 <= s <= 44:
        return _T13_2_, s - 39, 6
    if s == 45:
        return _T13_1_, 0, 4
    return _T1, 0, 0  # an impossible configuration: no triangle (as scikit-image)


@nb.njit(**_NBI)
def _face_bits(v, test, config, n, T):
    """The face tests ``test[config, :n]`` as the bits of a sub-configuration."""
    s = 0
    for k in range(n):
        if _face(v, test[config, k], T):
            s += 1 << k
    return s


@nb.njit(**_NBI)
def _face(v, face, T):
    """Whether the face test ``face`` (+-1..6: which face, and the sign) holds."""
    c = T.face_corners
    f = abs(face)
    A, B, C, D = v[c[f, 0]], v[c[f, 1]], v[c[f, 2]], v[c[f, 3]]
    ac_bd = A * C - B * D
    if -_EPS < ac_bd < _EPS:
        return face >= 0
    return face * A * ac_bd >= 0


@nb.njit(**_NBC)
def _internal(v, T, case, config, sub, s):
    """Lewiner's interior test of an ambiguous cube (``s``: its sign and the tested face)."""
    At, Bt, Ct, Dt = 0.0, 0.0, 0.0, 0.0
    if case == 4 or case == 10:
        a = (v[4] - v[0]) * (v[6] - v[2]) - (v[7] - v[3]) * (v[5] - v[1])
        b = v[2] * (v[4] - v[0]) + v[0] * (v[6] - v[2]) - v[1] * (v[7] - v[3]) \
            - v[3] * (v[5] - v[1])
        t = -b / (2.0 * a + _EPS)
        if t < 0 or t > 1:
            return s > 0
        At = v[0] + (v[4] - v[0]) * t
        Bt = v[3] + (v[7] - v[3]) * t
        Ct = v[2] + (v[6] - v[2]) * t
        Dt = v[1] + (v[5] - v[1]) * t
    else:
        if case == 6:
            edge = T.test6[config, 2]
        elif case == 7:
            edge = T.test7[config, 4]
        elif case == 12:
            edge = T.test12[config, 3]
        else:
            edge = T.tiling[T.tile_off[_T13_5_1] + config * T.tile_l1[_T13_5_1]
                            + sub * T.tile_l2[_T13_5_1]]
        if 0 <= edge < 12:
            e = T.inner
            a, b = v[e[edge, 0]], v[e[edge, 1]]
            t = a / (a - b + _EPS)
            Bt = v[e[edge, 2]] + (v[e[edge, 3]] - v[e[edge, 2]]) * t
            Ct = v[e[edge, 4]] + (v[e[edge, 5]] - v[e[edge, 4]]) * t
            Dt = v[e[edge, 6]] + (v[e[edge, 7]] - v[e[edge, 6]]) * t
    return _internal_sign(At, Bt, Ct, Dt, s)


@nb.njit(**_NBI)
def _internal_sign(At, Bt, Ct, Dt, s):
    test = (At >= 0) + 2 * (Bt >= 0) + 4 * (Ct >= 0) + 8 * (Dt >= 0)
    if test == 5:
        return s > 0 if At * Ct - Bt * Dt < _EPS else False
    if test == 10:
        return s > 0 if At * Ct - Bt * Dt >= _EPS else False
    if test == 7 or test == 11 or test >= 13:
        return s < 0
    return s > 0


@nb.njit(**_NBI)
def _emit(tile, config, sub, nt, z, y, x, nx, start_prev, start, T, W):
    """The tiling's triangles: each corner's vertex (made on first use) into W.faces."""
    base = T.tile_off[tile] + config * T.tile_l1[tile] + sub * T.tile_l2[tile]
    nf = W.n[1]
    for k in range(3 * nt):
        W.faces[nf + k] = _vertex(T.tiling[base + k], z, y, x, nx, start_prev, start, T, W)
    W.n[1] = nf + 3 * nt


@nb.njit(**_NBI)
def _vertex(vi, z, y, x, nx, start_prev, start, T, W):
    """The index of the vertex on edge ``vi`` (0-11; 12 the cube's centre) of the cube at
    (z, y, x), made now if no cube has made it. A cube owns four slots of its layer's row:
    its edges 0, 3, 8 and its centre; the slots of the layer above (edges 4-7) are the next
    layer's cubes' 0 and 3. A slot's entry is valid if made since its layer was reached."""
    i = nx * y + x
    upper = vi >= 4 and vi < 8
    w = vi - 4 if upper else vi
    j = 0
    if w < 4:
        if w == 1:
            i += 1
            j = 1
        elif w == 2:
            i += nx
        elif w == 3:
            j = 1
    elif w < 12:
        j = 2
        if w == 9:
            i += 1
        elif w == 10:
            i += nx + 1
        elif w == 11:
            i += nx
    else:
        j = 3
    layer = (z + 1) % 2 if upper else z % 2
    slot = 4 * i + j
    k = W.layers[layer, slot]
    if k >= (start if upper else start_prev):
        return k
    k = W.n[0]
    _interpolate(vi, z, y, x, T, W.v, W.verts, k)
    W.layers[layer, slot] = k
    W.n[0] = k + 1
    return k


@nb.njit(**_NBI)
def _interpolate(vi, z, y, x, T, v, out, k):
    """The vertex on edge vi (12: the centre) by inverse-distance weights of the corners'
    values, in float64, stored as float32 in axis order (z, y, x)."""
    if vi == 12:
        w0, w1, w2, w3 = _weight(v[0]), _weight(v[1]), _weight(v[2]), _weight(v[3])
        w4, w5, w6, w7 = _weight(v[4]), _weight(v[5]), _weight(v[6]), _weight(v[7])
        fx = 0.0 + 0.0 * w0 + w1 + w2 + 0.0 * w3 + 0.0 * w4 + w5 + w6 + 0.0 * w7
        fy = 0.0 + 0.0 * w0 + 0.0 * w1 + w2 + w3 + 0.0 * w4 + 0.0 * w5 + w6 + w7
        fz = 0.0 + 0.0 * w0 + 0.0 * w1 + 0.0 * w2 + 0.0 * w3 + w4 + w5 + w6 + w7
        ff = 0.0 + w0 + w1 + w2 + w3 + w4 + w5 + w6 + w7
    else:
        e = T.edges
        x1, x2, y1, y2, z1, z2 = e[vi, 0], e[vi, 1], e[vi, 2], e[vi, 3], e[vi, 4], e[vi, 5]
        t1 = _weight(v[T.at_offset[4 * z1 + 2 * y1 + x1]])
        t2 = _weight(v[T.at_offset[4 * z2 + 2 * y2 + x2]])
        fx = 0.0 + x1 * t1 + x2 * t2
        fy = 0.0 + y1 * t1 + y2 * t2
        fz = 0.0 + z1 * t1 + z2 * t2
        ff = 0.0 + t1 + t2
    out[k, 0] = np.float32(z + 1.0 * fz / ff)
    out[k, 1] = np.float32(y + 1.0 * fy / ff)
    out[k, 2] = np.float32(x + 1.0 * fx / ff)


@nb.njit(**_NBI)
def _weight(a):
    return 1.0 / (_EPS + abs(a))
