"""The trajectory pools shipped inside the package, so that every machine learns from one pool.

A pool collected afresh differs from machine to machine (MuJoCo and Box2D round
differently on another CPU, and the trajectories drift apart), so committed alignments
would not reproduce, and the study server's first preference trial would spend a minute
collecting. The pools that RESULTS.md and the study use (Table 5's 120 trajectories,
pool seed 0, the preset horizon) are therefore shipped in ``learners/preference/pools/``
with a ``manifest.json`` giving each file's pool version, SHA-256, size, feature and
scene-graph names; :func:`learners.preference.pool.load_or_collect_pool` prefers them.
``dualguide preference-pool --task T --ship`` collects and writes one afresh.

The file format is columnar so that it compresses well and loads without pickle: one
``.npz`` (``allow_pickle=False``) compressed with xz, holding every step of every
trajectory stacked (``states``, ``actions``, ``abstract_states``, ``phi``,
``env_rewards``; ``lengths`` splits them), and the environment snapshots (dataclasses,
as ``sim`` takes them) flattened into one stacked array per leaf field, with their
structure as JSON. A snapshot whose structure differs from the first one's is refused
at writing, not guessed at. NumPy scalars in a snapshot come back as the Python
scalars of equal value (``prev_shaping``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import io
import json
import lzma
from importlib.resources import files
from pathlib import Path
from typing import Any

import numpy as np

from learners.preference.trajectory import Trajectory, TrajectoryPool

# the shipped pools: package data of learners.preference (in the wheel as in the checkout)
SHIPPED_DIR = Path(str(files("learners.preference") / "pools"))
MANIFEST = "manifest.json"
FORMAT = 1
_ARRAYS = ("states", "actions", "abstract_states", "phi", "env_rewards")


class ShippedPoolError(RuntimeError):
    """A shipped pool is missing, altered or stale; the message says how to refresh it."""


def pool_name(task: str, n: int, seed: int, horizon: int, version: int) -> str:
    """The name of a pool, as in the cache: ``<task>_n<n>_h<horizon>_seed<seed>_v<version>``."""
    return f"{task}_n{n}_h{horizon}_seed{seed}_v{version}"


def read_manifest(folder: Path = SHIPPED_DIR) -> dict[str, Any]:
    """The manifest of the shipped pools (an empty one if there is none)."""
    path = Path(folder) / MANIFEST
    if not path.exists():
        return {"format": FORMAT, "pools": {}}
    return json.loads(path.read_text())


def shipped_entry(name: str, folder: Path = SHIPPED_DIR) -> dict[str, Any] | None:
    """The manifest entry of a pool, or None when that pool is not shipped."""
    return read_manifest(folder)["pools"].get(name)


def sha256(path: Path) -> str:
    """Hex SHA-256 of a file."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def load_shipped(name: str, feature_names: list[str], folder: Path = SHIPPED_DIR) -> TrajectoryPool:
    """The shipped pool ``name``, its checksum and feature names checked against the manifest."""
    entry = shipped_entry(name, folder)
    if entry is None:
        raise ShippedPoolError(f"no shipped pool {name!r} in {Path(folder) / MANIFEST}")
    path = Path(folder) / entry["file"]
    refresh = f"`dualguide preference-pool --task {entry['task']} --ship`"
    if not path.exists():
        raise ShippedPoolError(f"shipped pool file {path} is missing; reinstall or run {refresh}")
    digest = sha256(path)
    if digest != entry["sha256"]:
        raise ShippedPoolError(
            f"shipped pool {path} has SHA-256 {digest}, but {MANIFEST} says "
            f"{entry['sha256']} (altered, truncated, or a Git LFS pointer); restore the file "
            f"from the repository or run {refresh} and commit both files"
        )
    if list(entry["feature_names"]) != list(feature_names):
        raise ShippedPoolError(
            f"shipped pool {name} has features {entry['feature_names']}, but the task now has "
            f"{feature_names}; run {refresh} (and rerun the preference results)"
        )
    return decode(path.read_bytes())


def ship(pool: TrajectoryPool, name: str, folder: Path = SHIPPED_DIR) -> dict[str, Any]:
    """Write ``pool`` as the shipped pool ``name`` and record it in the manifest."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.npz.xz"
    tmp = path.with_suffix(".tmp")
    tmp.write_bytes(encode(pool))
    tmp.replace(path)
    entry = {
        "file": path.name,
        "task": pool.task,
        "n": len(pool),
        "seed": pool.meta.get("seed"),
        "horizon": pool.meta.get("horizon"),
        "version": pool.meta.get("version"),
        "sha256": sha256(path),
        "bytes": path.stat().st_size,
        "steps": int(sum(len(t) for t in pool.trajectories)),
        "successes": int(sum(bool(t.success) for t in pool.trajectories)),
        "feature_names": list(pool.feature_names),
        "scene_graph_names": list(pool.scene_graph_names),
    }
    manifest = read_manifest(folder)
    manifest["format"] = FORMAT
    manifest["pools"][name] = entry
    manifest["pools"] = dict(sorted(manifest["pools"].items()))
    (folder / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    return entry


# -- the columnar encoding -----------------------------------------------------------------
def encode(pool: TrajectoryPool) -> bytes:
    """The pool as xz-compressed ``.npz`` bytes (see the module docstring)."""
    trajs = pool.trajectories
    arrays: dict[str, np.ndarray] = {
        k: np.concatenate([np.asarray(getattr(t, k)) for t in trajs]) for k in _ARRAYS
    }
    arrays["lengths"] = np.array([len(t) for t in trajs], dtype=np.int64)
    arrays["success"] = np.array([bool(t.success) for t in trajs])
    arrays["policy"] = np.array([t.policy for t in trajs], dtype=str)
    snaps = [s for t in trajs for s in t.snapshots or []]
    structure = None
    if snaps:
        structure = _structure(snaps[0])
        leaves: list[list[Any]] = [[] for _ in range(_count(structure))]
        for s in snaps:
            if _structure(s) != structure:
                raise ShippedPoolError(f"snapshots of {pool.task} differ in structure: {s!r}")
            for i, leaf in enumerate(_leaves(s)):
                leaves[i].append(leaf)
        for i, values in enumerate(leaves):
            arrays.update(_stack(f"snap{i}", values))
    header = {
        "format": FORMAT,
        "task": pool.task,
        "feature_names": list(pool.feature_names),
        "scene_graph_names": list(pool.scene_graph_names),
        "meta": pool.meta,
        "snapshot_structure": structure,
    }
    arrays["header"] = np.array(json.dumps(header))
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return lzma.compress(buf.getvalue(), preset=9 | lzma.PRESET_EXTREME)


def decode(data: bytes) -> TrajectoryPool:
    """Inverse of :func:`encode`."""
    with np.load(io.BytesIO(lzma.decompress(data)), allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(str(arrays["header"]))
    if header["format"] != FORMAT:
        raise ShippedPoolError(f"pool file format {header['format']}, this code reads {FORMAT}")
    lengths = arrays["lengths"]
    bounds = np.concatenate([[0], np.cumsum(lengths)])
    structure = header["snapshot_structure"]
    snaps: list[Any] = []
    if structure is not None:
        columns = [_column(arrays, f"snap{i}") for i in range(_count(structure))]
        snaps = [_build(structure, iter([c[k] for c in columns])) for k in range(bounds[-1])]
    trajectories = []
    for i in range(len(lengths)):
        a, b = int(bounds[i]), int(bounds[i + 1])
        trajectories.append(
            Trajectory(
                **{k: arrays[k][a:b] for k in _ARRAYS},
                snapshots=snaps[a:b],
                success=bool(arrays["success"][i]),
                policy=str(arrays["policy"][i]),
            )
        )
    return TrajectoryPool(
        header["task"],
        trajectories,
        header["feature_names"],
        header["scene_graph_names"],
        header["meta"],
    )


def _structure(x: Any) -> Any:
    """The shape of a snapshot as JSON: containers with their keys, leaves by kind."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        cls = type(x)
        fields = [(f.name, _structure(getattr(x, f.name))) for f in dataclasses.fields(x)]
        return {"dataclass": f"{cls.__module__}:{cls.__qualname__}", "fields": fields}
    if isinstance(x, dict):
        return {"dict": [(k, _structure(v)) for k, v in x.items()]}
    if isinstance(x, (tuple, list)):
        return {type(x).__name__: [_structure(v) for v in x]}
    if isinstance(x, np.ndarray):
        return {"array": [x.dtype.str, x.ndim]}  # the shape may change (robosuite's gripper)
    if isinstance(x, (bool, np.bool_)):
        return "bool"
    if isinstance(x, (int, np.integer)):
        return "int"
    if isinstance(x, (float, np.floating)):
        return "float"
    if isinstance(x, str):
        return "str"
    if x is None:
        return "none"
    raise ShippedPoolError(f"cannot encode a snapshot field of type {type(x).__name__}")


def _children(structure: Any) -> list[Any]:
    if isinstance(structure, str) or "array" in structure:
        return []
    (kind,) = [k for k in structure if k != "dataclass"]
    items = structure[kind]
    return [v for _, v in items] if kind in ("fields", "dict") else items


def _count(structure: Any) -> int:
    if isinstance(structure, str) or "array" in structure:
        return 1
    return sum(_count(c) for c in _children(structure))


def _leaves(x: Any) -> list[Any]:
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return [v for f in dataclasses.fields(x) for v in _leaves(getattr(x, f.name))]
    if isinstance(x, dict):
        return [v for item in x.values() for v in _leaves(item)]
    if isinstance(x, (tuple, list)):
        return [v for item in x for v in _leaves(item)]
    return [x]


def _stack(key: str, values: list[Any]) -> dict[str, np.ndarray]:
    """One leaf field of every snapshot as arrays: stacked, or flat with the shapes."""
    first = values[0]
    if isinstance(first, np.ndarray):
        shapes = np.array([v.shape for v in values], dtype=np.int64).reshape(len(values), -1)
        if (shapes == shapes[0]).all():
            return {key: np.stack(values)}
        return {key: np.concatenate([v.ravel() for v in values]), f"{key}_shape": shapes}
    if isinstance(first, (bool, np.bool_)):
        return {key: np.array(values, dtype=bool)}
    if isinstance(first, (int, np.integer)):
        if all(-(2**63) <= int(v) < 2**63 for v in values):
            return {key: np.array(values, dtype=np.int64)}
        return {key: np.array([str(int(v)) for v in values])}  # e.g. PCG64's 128-bit state
    if isinstance(first, (float, np.floating)):
        return {key: np.array(values, dtype=np.float64)}
    if first is None:
        return {key: np.zeros(len(values), dtype=bool)}
    return {key: np.array(values, dtype=str)}


def _column(arrays: dict[str, np.ndarray], key: str) -> Any:
    """Inverse of :func:`_stack`: something indexed by step (a list, or stacked arrays)."""
    if f"{key}_shape" in arrays:
        shapes = arrays[f"{key}_shape"]
        sizes = np.prod(shapes, axis=1).astype(np.int64)
        ends = np.cumsum(sizes)
        flat = arrays[key]
        return [flat[e - n : e].reshape(sh) for e, n, sh in zip(ends, sizes, shapes, strict=True)]
    c = arrays[key]
    return c.tolist() if c.ndim == 1 else c  # scalars as Python values, converted once


def _build(structure: Any, leaves: Any) -> Any:
    if isinstance(structure, str):
        v = next(leaves)
        return {
            "bool": lambda: bool(v),
            "int": lambda: int(v),
            "float": lambda: float(v),
            "str": lambda: str(v),
            "none": lambda: None,
        }[structure]()
    if "array" in structure:
        return np.array(next(leaves))
    if "dataclass" in structure:
        module, qualname = structure["dataclass"].split(":")
        cls: Any = importlib.import_module(module)
        for part in qualname.split("."):
            cls = getattr(cls, part)
        return cls(**{k: _build(v, leaves) for k, v in structure["fields"]})
    if "dict" in structure:
        return {k: _build(v, leaves) for k, v in structure["dict"]}
    if "tuple" in structure:
        return tuple(_build(v, leaves) for v in structure["tuple"])
    return [_build(v, leaves) for v in structure["list"]]
