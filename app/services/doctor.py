"""``dualguide doctor``: whether this machine has what the study server needs.

Each check answers OK, WARN (works, but worth knowing), SKIP (not configured) or FAIL
with what to install or change. A FAIL means a study would break on this machine (no
clips without EGL rendering and H.264 encoding, no answers saved without the database
or free disk); ``dualguide doctor`` then exits non-zero. The checks:

- package data: the templates, static files, migrations, oracles and preference pools
  are where the installed package finds them (``importlib.resources``);
- EGL rendering: a tiny ``mujoco.Renderer`` draws a frame off-screen (``MUJOCO_GL=egl``),
  in a child process, since a broken GL stack can crash it;
- OpenCV: ``cv2`` imports (robosuite's tasks need it; it loads libGL and GLib);
- H.264 encoding: PyAV's ``libx264`` encodes a few frames;
- database: the configured URL connects and its schema is at the code's migration;
- free disk: the data folder is writable and has at least ``min_free_gb`` free;
- Ray: importable, and its cluster reachable, when the server is set to use it.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from pydantic import ValidationError

from app.core.config import Settings

#: Debian packages of MuJoCo's off-screen renderer (EGL on Mesa), as scripts/dev.sh installs them.
EGL_PACKAGES = ("libegl1", "libgles2", "libegl-mesa0", "libgl1-mesa-dri")
#: Debian packages that OpenCV's import needs (libGL.so.1, GLib), as scripts/dev.sh installs them.
OPENCV_PACKAGES = ("libgl1", "libglib2.0-0")
#: The Ray version the server is tested with (pyproject.toml pins it).
RAY_VERSION = "2.60.0"
DEFAULT_MIN_FREE_GB = 1.0

_RENDER = """
import os, sys
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
import mujoco
model = mujoco.MjModel.from_xml_string(
    "<mujoco><worldbody><light pos='0 0 1'/>"
    "<geom type='sphere' size='0.1' rgba='1 0 0 1'/></worldbody></mujoco>"
)
renderer = mujoco.Renderer(model, 32, 32)
data = mujoco.MjData(model)
mujoco.mj_forward(model, data)
renderer.update_scene(data)
frame = renderer.render()
renderer.close()
assert frame.shape == (32, 32, 3) and frame.any(), "the frame is blank"
print(f"mujoco {mujoco.__version__}, MUJOCO_GL={os.environ['MUJOCO_GL']}")
"""


@dataclass(frozen=True)
class Check:
    """One check's outcome: ``status`` OK / WARN / SKIP / FAIL, what was found, the fix."""

    name: str
    status: str
    detail: str
    fix: str = ""

    @property
    def failed(self) -> bool:
        return self.status == "FAIL"


def apt(packages: tuple[str, ...]) -> str:
    return f"apt-get install {' '.join(packages)}"


def _child(code: str, timeout: float = 120.0) -> tuple[bool, str]:
    """Run ``code`` in a fresh interpreter of this environment: (succeeded, last line)."""
    try:
        done = subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            timeout=timeout,
            env={**os.environ, "PYTHONWARNINGS": "ignore"},
        )
    except subprocess.TimeoutExpired:
        return False, f"no answer within {timeout:.0f} s"
    lines = (done.stdout if done.returncode == 0 else done.stderr).strip().splitlines()
    last = lines[-1] if lines else f"exit status {done.returncode}"
    if done.returncode < 0:
        last = f"killed by signal {-done.returncode} ({last})"
    return done.returncode == 0, last


def check_package_data() -> Check:
    from importlib.resources import files

    import dualguide_data

    missing = []
    for name in dualguide_data.NAMES:
        try:
            if not dualguide_data.resource(name).exists():
                missing.append(name)
        except (OSError, RuntimeError, ValueError) as exc:
            missing.append(f"{name} ({exc})")
    oracles = sorted(p.name for p in (files("learners.evaluative") / "oracles").iterdir())
    pools = sorted(p.name for p in (files("learners.preference") / "pools").iterdir())
    n_oracles = sum(name.endswith(".zip") for name in oracles)
    n_pools = sum(name.endswith(".npz.xz") for name in pools)
    if not n_oracles:
        missing.append("the oracles (learners/evaluative/oracles)")
    if "manifest.json" not in pools or not n_pools:
        missing.append("the preference pools (learners/preference/pools)")
    where = dualguide_data.resource("templates").parent
    if missing:
        return Check(
            "package data",
            "FAIL",
            f"missing: {', '.join(missing)}",
            "reinstall dualguide (pip install --force-reinstall dualguide-*.whl; in a "
            "checkout: pip install -e .)",
        )
    return Check(
        "package data",
        "OK",
        f"templates, static files, migrations, {n_oracles} oracles, {n_pools} pools ({where})",
    )


def check_egl() -> Check:
    ok, line = _child(_RENDER)
    if ok:
        return Check("EGL rendering", "OK", f"off-screen frame drawn ({line})")
    return Check(
        "EGL rendering",
        "FAIL",
        f"mujoco cannot render off-screen: {line}",
        f"{apt(EGL_PACKAGES)} (Debian), and leave MUJOCO_GL unset or set it to egl",
    )


def check_opencv() -> Check:
    ok, line = _child("import cv2; print(f'cv2 {cv2.__version__}')")
    if ok:
        return Check("OpenCV", "OK", f"{line} imports (robosuite's tasks)")
    return Check(
        "OpenCV",
        "FAIL",
        f"cv2 does not import: {line}",
        f"{apt(OPENCV_PACKAGES)} (Debian); keep robosuite's opencv-python, "
        "not opencv-python-headless beside it",
    )


def check_h264() -> Check:
    fix = (
        "pip install --force-reinstall 'av>=14' (PyPI's PyAV wheels bundle libx264; a PyAV "
        "built from source needs an FFmpeg with libx264)"
    )
    try:
        import av
        import numpy as np

        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "probe.mp4"
            with av.open(str(out), mode="w", options={"movflags": "+faststart"}) as container:
                stream = container.add_stream("libx264", rate=10)
                stream.width, stream.height, stream.pix_fmt = 64, 48, "yuv420p"
                for i in range(5):
                    image = np.full((48, 64, 3), 40 * i, dtype=np.uint8)
                    for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")):
                        container.mux(packet)
                for packet in stream.encode():
                    container.mux(packet)
            size = out.stat().st_size
    except Exception as exc:  # noqa: BLE001 (any failure is the answer)
        return Check("H.264 encoding", "FAIL", f"PyAV cannot encode H.264: {exc}", fix)
    return Check(
        "H.264 encoding", "OK", f"PyAV {av.__version__} libx264 ({size} bytes for 5 frames)"
    )


def _shown(url: str) -> str:
    from sqlalchemy.engine import make_url

    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # noqa: BLE001 (an unparsable URL is shown as its scheme only)
        return url.split(":", 1)[0] + ":..."


def database_fix(url: str, error: str) -> str:
    """What to do about a database URL that does not connect."""
    scheme = url.split(":", 1)[0].lower()
    if "no such module" in error.lower() or "can't load plugin" in error.lower():
        return (
            "use a driver dualguide installs: postgresql+psycopg://USER:PASSWORD@HOST:PORT/DB "
            "(psycopg 3) or sqlite:///PATH; leave DUALGUIDE_DATABASE_URL empty for SQLite "
            "in the data folder"
        )
    if scheme.startswith("postgresql"):
        return (
            "check DUALGUIDE_DATABASE_URL (postgresql+psycopg://USER:PASSWORD@HOST:PORT/DB): "
            "that PostgreSQL runs there, the database exists and the user may connect "
            "(Debian: apt-get install postgresql; createdb)"
        )
    if scheme.startswith("sqlite"):
        return "make the database file's folder exist and writable, or fix DUALGUIDE_DATABASE_URL"
    return (
        "set DUALGUIDE_DATABASE_URL to postgresql+psycopg://USER:PASSWORD@HOST:PORT/DB or "
        "sqlite:///PATH (empty: SQLite in the data folder)"
    )


def check_database(settings: Settings, data_dir: Path) -> Check:
    from sqlalchemy import create_engine
    from sqlalchemy.engine import make_url

    from app.db import alembic_config, migration_head

    url = settings.database_url or f"sqlite:///{data_dir / 'dualguide.db'}"
    shown = _shown(url)
    try:
        parsed = make_url(url)
    except Exception as exc:  # noqa: BLE001
        return Check(
            "database", "FAIL", f"not a database URL: {shown} ({exc})", database_fix(url, "")
        )
    if parsed.get_backend_name() == "sqlite" and parsed.database and parsed.database != ":memory:":
        file = Path(parsed.database)
        if not file.exists():
            parent = next((p for p in file.parents if p.exists()), None)
            if parent is None or not os.access(parent, os.W_OK):
                return Check(
                    "database",
                    "FAIL",
                    f"{shown}: the file does not exist and {parent} is not writable",
                    database_fix(url, ""),
                )
            return Check(
                "database", "OK", f"{shown} not created yet (the server creates it on start)"
            )
    from alembic.runtime.migration import MigrationContext
    from alembic.script import ScriptDirectory

    args = {"connect_timeout": 5} if parsed.get_backend_name() == "postgresql" else {}
    try:
        engine = create_engine(parsed, connect_args=args)
    except Exception as exc:  # noqa: BLE001 (an unknown driver, a bad argument)
        error = f"{type(exc).__name__}: {exc}"
        return Check("database", "FAIL", f"{shown}: {error}", database_fix(url, error))
    try:
        with engine.connect() as conn:
            current = MigrationContext.configure(conn).get_current_revision()
    except Exception as exc:  # noqa: BLE001
        error = str(getattr(exc, "orig", exc)).strip().splitlines()
        message = error[0] if error else type(exc).__name__
        return Check(
            "database", "FAIL", f"cannot connect to {shown}: {message}", database_fix(url, message)
        )
    finally:
        engine.dispose()
    head = migration_head()
    if current == head:
        return Check("database", "OK", f"{shown} connects, schema at migration {head}")
    if current is None:
        return Check("database", "OK", f"{shown} connects, empty (the server creates the schema)")
    known = {
        rev.revision for rev in ScriptDirectory.from_config(alembic_config(url)).walk_revisions()
    }
    if current in known:
        return Check(
            "database",
            "WARN",
            f"{shown} at migration {current}, this code's is {head}",
            "the server migrates it on start (dualguide serve)",
        )
    return Check(
        "database",
        "FAIL",
        f"{shown} at migration {current}, unknown to this code (head {head}): made by a newer "
        "dualguide?",
        "install the dualguide version that made this database, or point "
        "DUALGUIDE_DATABASE_URL at another one",
    )


def check_disk(data_dir: Path, min_free_gb: float) -> Check:
    import shutil

    where = next((p for p in (data_dir, *data_dir.parents) if p.exists()), Path("/"))
    free_gb = shutil.disk_usage(where).free / 1e9
    if not os.access(where, os.W_OK | os.X_OK):
        return Check(
            "free disk",
            "FAIL",
            f"{where} is not writable (the data folder {data_dir} holds the database, clips "
            "and checkpoints)",
            "make it writable for the server's user, or choose --data-dir / DUALGUIDE_DATA_DIR",
        )
    detail = f"{free_gb:.1f} GB free for {data_dir}"
    if where != data_dir:
        detail += " (not created yet)"
    if free_gb < min_free_gb:
        return Check(
            "free disk",
            "FAIL",
            f"{detail}: under the {min_free_gb:g} GB needed for clips and checkpoints",
            "free some space there, or choose a data folder on a larger disk "
            "(--data-dir / DUALGUIDE_DATA_DIR)",
        )
    return Check("free disk", "OK", f"{detail}, {min_free_gb:g} GB needed")


def _reachable(address: str) -> str | None:
    """None if ``HOST:PORT`` takes a TCP connection, else why not."""
    host, _, port = address.rpartition(":")
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=5):
            return None
    except (OSError, ValueError) as exc:
        return str(exc)


def check_ray(settings: Settings) -> Check:
    if settings.executor != "ray":
        return Check("Ray", "SKIP", "not used (DUALGUIDE_EXECUTOR=local)")
    fix = f"pip install 'ray=={RAY_VERSION}' (dualguide's pinned, tested version)"
    ok, line = _child("import ray; print(ray.__version__)")
    if not ok:
        return Check("Ray", "FAIL", f"ray does not import: {line}", fix)
    if line != RAY_VERSION:
        warn = f"ray {line}, tested with {RAY_VERSION}"
        return Check("Ray", "WARN", warn, fix)
    address = settings.ray_address
    if not address:
        return Check("Ray", "OK", f"ray {line}; the server starts a local Ray")
    if address != "auto" and not address.startswith("ray://"):
        problem = _reachable(address)
        if problem:
            return Check(
                "Ray",
                "FAIL",
                f"the Ray cluster at {address} does not answer: {problem}",
                "start its head (ray start --head --port PORT) or fix DUALGUIDE_RAY_ADDRESS",
            )
    join = (
        f"import ray; ray.init(address={address!r}, logging_level='ERROR', log_to_driver=False)"
        "; print(f\"{ray.cluster_resources().get('CPU', 0):g} CPUs\")"
    )
    ok, joined = _child(join, timeout=90)
    if not ok:
        return Check(
            "Ray",
            "FAIL",
            f"cannot join the Ray cluster at {address}: {joined}",
            f"start it with ray {RAY_VERSION} or fix DUALGUIDE_RAY_ADDRESS",
        )
    return Check("Ray", "OK", f"ray {line}; the cluster at {address} has {joined}")


def run_checks(
    data_dir: Path | None = None, min_free_gb: float = DEFAULT_MIN_FREE_GB
) -> Iterator[Check]:
    """Every check, in order (each one's failure is reported, never raised)."""
    try:
        settings = Settings(**({"data_dir": data_dir} if data_dir is not None else {}))
    except ValidationError as exc:
        problems = "; ".join(e["msg"] for e in exc.errors())
        yield Check("settings", "FAIL", problems, "fix the DUALGUIDE_* settings named above")
        return
    folder = settings.data_dir.expanduser().resolve()
    checks: list[tuple[str, Callable[[], Check]]] = [
        ("package data", check_package_data),
        ("EGL rendering", check_egl),
        ("OpenCV", check_opencv),
        ("H.264 encoding", check_h264),
        ("database", lambda: check_database(settings, folder)),
        ("free disk", lambda: check_disk(folder, min_free_gb)),
        ("Ray", lambda: check_ray(settings)),
    ]
    for name, check in checks:
        try:
            yield check()
        except Exception as exc:  # noqa: BLE001 (a check that breaks is a failed check)
            yield Check(name, "FAIL", f"the check itself failed: {type(exc).__name__}: {exc}")
