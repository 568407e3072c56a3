"""Shared helpers of the pmflow postprocess scripts: output-folder reading, errors, GL checks.

Only the standard library is imported at module level, so that the checks below run (and
fail with a clear message) before numpy, matplotlib or VTK are loaded.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import importlib.util
import os
import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

APT_HINT = "apt-get install -y --no-install-recommends libegl1 libgl1-mesa-dri"
PIP_HINT = "pip install -r postprocess/requirements.txt"


class Fail(Exception):
    """A user-facing error: printed as one line, exit code 2."""


def run_main(main) -> None:
    """Runs `main()` and turns `Fail` into `error: ...` on stderr with exit code 2."""
    prog = Path(sys.argv[0]).name
    try:
        code = main()
    except Fail as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        sys.exit(130)
    sys.exit(code or 0)


def parse_size(text: str) -> tuple[int, int]:
    """'800x600' -> (800, 600)."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise Fail(f"bad size {text!r}, expected WIDTHxHEIGHT such as 600x1000") from None
    if w < 16 or h < 16 or w > 16384 or h > 16384:
        raise Fail(f"size {text!r} out of range (16..16384 pixels per side)")
    return w, h


@dataclass
class Snapshot:
    time: float
    path: Path

    @property
    def tag(self) -> str:
        """Trailing digits of the file stem ('fields_000100' -> '000100'), else the stem."""
        stem = self.path.stem
        digits = len(stem) - len(stem.rstrip("0123456789"))
        return stem[-digits:] if digits else stem


def read_pvd(pvd: Path) -> list[Snapshot]:
    """The snapshots listed in a .pvd whose files exist, in time order; [] if no .pvd."""
    if not pvd.is_file():
        return []
    try:
        root = ET.parse(pvd).getroot()
    except ET.ParseError as e:
        raise Fail(f"{pvd}: not a valid .pvd file ({e})") from None
    snapshots = []
    for ds in root.iter("DataSet"):
        try:
            t = float(ds.attrib["timestep"])
            f = pvd.parent / ds.attrib["file"]
        except (KeyError, ValueError):
            raise Fail(f"{pvd}: DataSet without a numeric timestep and a file") from None
        if f.is_file():
            snapshots.append(Snapshot(t, f))
        else:
            print(f"warning: {pvd.name} lists {f}, which does not exist; skipped", file=sys.stderr)
    snapshots.sort(key=lambda s: s.time)
    return snapshots


def read_case(outdir: Path) -> dict:
    """The resolved case.toml of a run, or {} if absent or unreadable."""
    path = outdir / "case.toml"
    if not path.is_file():
        return {}
    try:
        return tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, OSError) as e:
        print(f"warning: cannot read {path}: {e}; using data ranges instead", file=sys.stderr)
        return {}


def _loadable(name: str) -> bool:
    try:
        ctypes.CDLL(name)
        return True
    except OSError:
        return False


_PROBE = """
import pyvista as pv
pl = pv.Plotter(off_screen=True, window_size=(64, 64))
pl.add_mesh(pv.Plane(), color="red", lighting=False)
img = pl.screenshot(return_img=True)
pl.close()
assert img is not None and img.shape[:2] == (64, 64) and img.max() > 0, "blank probe image"
print("ok")
"""


def prepare_headless_vtk(probe: bool = True) -> None:
    """Chooses a headless VTK window (EGL first) and checks that rendering works.

    Must run before pyvista/vtk are imported. A missing GL library makes VTK segfault, so the
    libraries are looked up with ctypes first, and one tiny render runs in a subprocess, so that
    a crash becomes an error message (Fail) instead of exit 139.
    """
    if importlib.util.find_spec("pyvista") is None:
        raise Fail(f"pyvista is not installed for {sys.executable}: {PIP_HINT}")
    user_window = os.environ.get("VTK_DEFAULT_OPENGL_WINDOW")
    if not user_window:
        if _loadable("libEGL.so.1") or _loadable("libEGL.so"):
            os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkEGLRenderWindow"
        elif ctypes.util.find_library("OSMesa") or _loadable("libOSMesa.so.8"):
            os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkOSOpenGLRenderWindow"
        elif not (os.environ.get("DISPLAY") and _loadable("libGL.so.1")):
            raise Fail(f"no OpenGL library found (need libEGL.so.1 and Mesa drivers): {APT_HINT}")
    if not probe or os.environ.get("PMFLOW_SKIP_GL_PROBE"):
        return
    try:
        r = subprocess.run(
            [sys.executable, "-c", _PROBE],
            env=os.environ.copy(),
            capture_output=True,
            text=True,
            timeout=300,
        )
    except subprocess.TimeoutExpired:
        raise Fail("test render with VTK hung for 300 s (broken OpenGL setup?)") from None
    if r.returncode != 0:
        window = os.environ.get("VTK_DEFAULT_OPENGL_WINDOW") or "default window"
        if user_window:
            window += ", from VTK_DEFAULT_OPENGL_WINDOW"
        if r.returncode < 0 or r.returncode >= 128:
            sig = -r.returncode if r.returncode < 0 else r.returncode - 128
            how = f"crashed with signal {sig}"
        else:
            last = (r.stderr.strip().splitlines() or ["?"])[-1]
            how = f"failed: {last}"
        raise Fail(f"VTK test render ({window}) {how}; install the OpenGL libraries: {APT_HINT}")
