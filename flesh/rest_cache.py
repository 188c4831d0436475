"""A disk cache of tracked skins' rest meshes, so a run does not rebuild one it built before.

Building the default character's rest mesh (marching cubes of the part, a sheet per group
against the groups it must not blend with, chords split: :mod:`flesh.sheets`) takes about
0.9 s, a third of a warm ``flesh run``'s start, and its result depends only on the layer at
rest and on flesh's code. It is stored, like Numba's compiled kernels, beside the package
(``flesh/__pycache__/rest_meshes``; ``~/.cache/flesh`` where the package is read-only) or in
``$FLESH_CACHE_DIR``, one ``.npz`` per mesh, named
by a SHA-256 over everything the build reads:

* the layer at rest: world primitives, kernels, translations eps, isovalue, the blending
  graph (groups, adjacency), the part;
* the build's settings (resolution, refinement tolerance);
* the code: the source of every module of the package, and the NumPy and scikit-image
  versions (marching cubes).

A changed scene or a changed line of flesh misses the cache and rebuilds. A layer with
contact deformations installed (section 3: their partners are other layers and obstacles,
not in the key) is built without the cache. A file that does
not load (truncated, another format) is rebuilt and replaced; a cache directory that cannot
be written leaves the run uncached, never failed.

Must not import mujoco or rerun.
"""

from __future__ import annotations

import hashlib
import logging
import os
import tempfile
import zipfile
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path

import numpy as np

from flesh.field import Layer
from flesh.sheets import Sheets

log = logging.getLogger(__name__)

CACHE_ENV = "FLESH_CACHE_DIR"
"""Environment variable naming the cache directory (an empty value disables the cache)."""

_FORMAT = 1  # bump when what is stored changes
KEEP = 64  # entries kept: the earliest written beyond these go when one is added (edits add keys)
_PACKAGE = Path(__file__).resolve().parent


def cache_dir() -> Path | None:
    """Where rest meshes are cached: ``$FLESH_CACHE_DIR`` if set (None if set empty), else
    ``flesh/__pycache__/rest_meshes`` beside the package, or, where the package cannot be
    written (a system-wide install), ``$XDG_CACHE_HOME/flesh/rest_meshes`` (default
    ``~/.cache``), as Numba falls back for its kernels."""
    env = os.environ.get(CACHE_ENV)
    if env is not None:
        return Path(env).expanduser() if env else None
    if os.access(_PACKAGE, os.W_OK):
        return _PACKAGE / "__pycache__" / "rest_meshes"
    home = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(home) / "flesh" / "rest_meshes"


@lru_cache(maxsize=1)
def _code_digest() -> bytes:
    """SHA-256 of the package's sources and of the libraries the build's output depends on."""
    import skimage

    h = hashlib.sha256()
    for path in sorted(_PACKAGE.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    h.update(f"numpy {np.__version__} skimage {skimage.__version__} {_FORMAT}".encode())
    return h.digest()


def rest_key(layer: Layer, part: int, resolution: int, refine: float) -> str:
    """The cache key of a part's rest mesh: a hex SHA-256 (see the module docstring)."""
    h = hashlib.sha256(_code_digest())
    p = layer.parts[part]
    g = layer.graph
    for a in (layer.prims, layer.prim_skel, layer.kern, layer.eps, layer.skel_group,
              g.adjacency, p.groups, p.skeletons):
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    h.update(repr((float(layer.c), int(part), int(resolution), float(refine),
                   g.group_names)).encode())
    return h.hexdigest()


# what a cached entry holds: a plain mesh, or the sheets of flesh.sheets
_SHEET_ARRAYS = ("vertices", "normals", "faces", "skeleton", "sheet", "drops", "conflicts")


def _save(path: Path, mesh: Sheets | tuple[np.ndarray, np.ndarray]) -> None:
    if isinstance(mesh, Sheets):
        arrays = {k: getattr(mesh, k) for k in _SHEET_ARRAYS}
        arrays["open_edges"] = np.array(mesh.open_edges)
        if mesh.cuts is not None:
            arrays["cuts"] = mesh.cuts
    else:
        arrays = {"vertices": mesh[0], "faces": mesh[1]}
    path.parent.mkdir(parents=True, exist_ok=True)
    # written whole, then renamed: a reader never sees half a file, two writers one each
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(f, **arrays)  # the character: 1.36 MB -> 0.46 MB, 4 -> 9 ms
        os.chmod(tmp, 0o644)  # as Numba's cache files: readable by whoever runs the package
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    entries = sorted(path.parent.glob("*.npz"), key=lambda q: q.stat().st_mtime)
    for old in entries[:-KEEP]:
        old.unlink(missing_ok=True)


def _load(path: Path) -> Sheets | tuple[np.ndarray, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        if "sheet" not in z.files:
            return z["vertices"], z["faces"]
        return Sheets(*(z[k] for k in _SHEET_ARRAYS), int(z["open_edges"]),
                      z["cuts"] if "cuts" in z.files else None)


def cached_rest_mesh(layer: Layer, part: int, resolution: int, refine: float,
                     build: Callable[[], Sheets | tuple[np.ndarray, np.ndarray]]):
    """A part's rest mesh from the cache, or ``build()`` and cache it.

    Args:
        layer: the layer at rest. part: part index.
        resolution, refine: the build's settings (part of the key).
        build: makes the mesh: a :class:`~flesh.sheets.Sheets` or ``(vertices, faces)``.

    Returns:
        What ``build`` returns (loaded arrays are equal to it bit for bit).
    """
    root = cache_dir()
    if root is None or layer.deform.rows.shape[0]:  # deformed: partners outside the key
        return build()
    path = root / f"{rest_key(layer, part, resolution, refine)}.npz"
    if path.is_file():
        try:
            mesh = _load(path)
            log.debug("part %r: rest mesh loaded from %s", layer.parts[part].name, path)
            return mesh
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
            log.warning("rest mesh cache %s unreadable (%s); rebuilding it", path, e)
    mesh = build()
    try:
        _save(path, mesh)
    except OSError as e:
        log.debug("rest mesh not cached (%s): %s", path, e)
    return mesh
