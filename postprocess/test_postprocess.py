"""Tests of the postprocess scripts on small synthetic run folders (no solver needed).

    postprocess/.venv/bin/python -m unittest discover -s postprocess -v

Each test builds its run folder in a temporary directory: fields.pvd + fields/*.vtu (a DG-like
triangle mesh with density, velocity and pressure), particles.pvd + particles/*.vtu (density
and velocity only, as pmflow writes them), diagnostics.csv (the two-phase columns) and
case.toml. The 3D run folder (make_run_3d) holds a tetrahedral box instead, with the arrays
and files laid out the same way. The scripts run as subprocesses with this interpreter, GL probe
included.
"""

from __future__ import annotations

import fcntl
import os
import re
import subprocess
import sys
import tempfile
import time
import unittest
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402

PY = sys.executable
HEADER = ("step,time,dt,mass,mass_rel_change,local_mass_residual,rho_min,rho_max,div_u_max,"
          "kinetic_energy,bubble_y,spike_y,particles,wall_s")
TIMES = [0.0, 0.5, 1.0]
DOMAIN = (1.0, 2.0)  # [0,1] x [0,2]
LATE_PRESSURE = 10.0  # max of the pressure at the last snapshot only (t = 0: at most 1)
VIRIDIS_TOP = np.array([253, 231, 37])  # viridis(1.0)


def run(script: str, *args, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([PY, str(HERE / script), *map(str, args)], capture_output=True,
                          text=True, timeout=timeout)


def csv_row(step: int, t: float, mass_rel_change: float = 0.0, residual: float = 2e-14) -> str:
    values = [step, t, 1e-2, 4.0, mass_rel_change, residual, 1.0, 3.0, 1e-14, 1e-8,
              1.1 + 0.1 * t, 0.9 - 0.1 * t, 200, 0.01 * step]
    return ",".join(repr(float(v)) if not isinstance(v, int) else str(v) for v in values)


def write_pvd(path: Path, files: list[str]) -> None:
    sets = "\n".join(f'    <DataSet timestep="{t:e}" group="" part="0" file="{f}"/>'
                     for t, f in zip(TIMES, files))
    path.write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1" '
                    f'byte_order="LittleEndian">\n  <Collection>\n{sets}\n  </Collection>\n'
                    '</VTKFile>\n')


def make_run(root: Path, rows: int = 20, mass_rel_change: float = 0.0) -> Path:
    """A small two-phase-like output folder; the pressure reaches LATE_PRESSURE only at the
    last snapshot (at t = 0 it lies in [0, 1])."""
    import pyvista as pv

    out = root / "run"
    (out / "fields").mkdir(parents=True)
    (out / "particles").mkdir()
    lx, ly = DOMAIN
    nx, ny = 4, 8
    points, cells = [], []
    for j in range(ny):
        for i in range(nx):
            x0, x1 = lx * i / nx, lx * (i + 1) / nx
            y0, y1 = ly * j / ny, ly * (j + 1) / ny
            for tri in (((x0, y0), (x1, y0), (x1, y1)), ((x0, y0), (x1, y1), (x0, y1))):
                base = len(points)
                points.extend((x, y, 0.0) for x, y in tri)  # DG: own vertices per triangle
                cells.append([3, base, base + 1, base + 2])
    points = np.array(points)
    mesh = pv.UnstructuredGrid(np.array(cells).ravel(),
                               np.full(len(cells), pv.CellType.TRIANGLE), points)
    rng = np.random.default_rng(1)
    ppos = np.column_stack([rng.uniform(0, lx, 2000), rng.uniform(0, ly, 2000), np.zeros(2000)])
    field_files, particle_files = [], []
    for k, t in enumerate(TIMES):
        y = points[:, 1]
        mesh.point_data["density"] = np.where(y > ly / 2, 3.0, 1.0)
        mesh.point_data["velocity"] = np.zeros((len(points), 3))
        top = LATE_PRESSURE if k == len(TIMES) - 1 else 1.0
        mesh.point_data["pressure"] = top * y / ly
        name = f"fields/fields_{k * 50:06d}.vtu"
        mesh.save(out / name)
        field_files.append(name)
        cloud = pv.PolyData(ppos).cast_to_unstructured_grid()
        cloud.point_data["density"] = np.where(ppos[:, 1] > ly / 2, 3.0, 1.0)
        cloud.point_data["velocity"] = np.zeros((len(ppos), 3))
        name = f"particles/particles_{k * 50:06d}.vtu"
        cloud.save(out / name)
        particle_files.append(name)
    write_pvd(out / "fields.pvd", field_files)
    write_pvd(out / "particles.pvd", particle_files)
    (out / "case.toml").write_text(
        'name = "synthetic"\nmodel = "two_phase"\n\n[mesh]\n'
        f"domain = [[0.0, 0.0], [{lx}, {ly}]]\ncells = [{nx}, {ny}]\n\n"
        "[fluid]\nrho_light = 1.0\nrho_heavy = 3.0\n")
    lines = [HEADER] + [csv_row(s, s * 0.05, mass_rel_change) for s in range(1, rows + 1)]
    (out / "diagnostics.csv").write_text("\n".join(lines) + "\n")
    return out


DOMAIN_3D = (1.0, 1.0, 2.0)  # [0,1] x [0,1] x [0,2]
CELLS_3D = (6, 6, 12)  # cubes per axis, 6 tetrahedra each; ny even: y = 1/2 runs along faces
# The six tetrahedra of a unit cube around its main diagonal 0 -> 7 (corner k at the bits of
# k: x = k & 1, y = k & 2, z = k & 4), the split of `cuboid` in src/mesh/structured.rs.
RAMP_3D = 0.1
KUHN = [(0, 1, 3, 7), (0, 1, 5, 7), (0, 2, 3, 7), (0, 2, 6, 7), (0, 4, 5, 7), (0, 4, 6, 7)]


def interface_3d(x, y, t):
    """Height of the synthetic interface: heavy fluid above it, a wave growing with t."""
    return DOMAIN_3D[2] / 2 + (0.1 + 0.25 * t) * np.cos(2 * np.pi * x) * np.cos(2 * np.pi * y)


def density_3d(x, y, z, t):
    """1 below the interface, 3 above, a linear ramp over RAMP_3D on either side."""
    return 2.0 + np.clip((z - interface_3d(x, y, t)) / RAMP_3D, -1.0, 1.0)


def write_vtu(grid, path: Path) -> None:
    """`grid` as pmflow writes .vtu files (src/io/vtu.rs): raw appended arrays, UInt64
    headers, no compression."""
    import vtk

    w = vtk.vtkXMLUnstructuredGridWriter()
    w.SetFileName(str(path))
    w.SetInputData(grid)
    w.SetDataModeToAppended()
    w.EncodeAppendedDataOff()
    w.SetHeaderTypeToUInt64()
    w.SetCompressorTypeToNone()
    if w.Write() != 1:
        raise RuntimeError(f"cannot write {path}")


def make_run_3d(root: Path) -> Path:
    """A 3D output folder: a box of CELLS_3D cubes split into tetrahedra with their own
    vertices (DG, as pmflow writes its fields), density 3 above interface_3d and 1 below,
    3-component velocity, pressure; 3D particles; case.toml with a 3D domain."""
    import pyvista as pv

    out = root / "run3d"
    (out / "fields").mkdir(parents=True)
    (out / "particles").mkdir()
    (lx, ly, lz), (nx, ny, nz) = DOMAIN_3D, CELLS_3D
    corner = np.array([[k & 1, (k >> 1) & 1, (k >> 2) & 1] for k in range(8)], dtype=float)
    points = []
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                cube = (corner + [i, j, k]) * [lx / nx, ly / ny, lz / nz]
                for tet in KUHN:
                    points.extend(cube[list(tet)])
    points = np.array(points)
    n = len(points) // 4
    cells = np.column_stack([np.full(n, 4), np.arange(4 * n).reshape(n, 4)]).ravel()
    mesh = pv.UnstructuredGrid(cells, np.full(n, pv.CellType.TETRA), points)
    rng = np.random.default_rng(1)
    ppos = rng.uniform(0, 1, (3000, 3)) * DOMAIN_3D
    field_files, particle_files = [], []
    x, y, z = points.T
    for k, t in enumerate(TIMES):
        mesh.point_data["density"] = density_3d(x, y, z, t)
        mesh.point_data["velocity"] = np.zeros((len(points), 3))
        mesh.point_data["pressure"] = (lz - z) * (1 + k)
        name = f"fields/fields_{k * 50:06d}.vtu"
        write_vtu(mesh, out / name)
        field_files.append(name)
        cloud = pv.PolyData(ppos).cast_to_unstructured_grid()
        cloud.point_data["density"] = density_3d(*ppos.T, t)
        cloud.point_data["velocity"] = np.zeros((len(ppos), 3))
        name = f"particles/particles_{k * 50:06d}.vtu"
        write_vtu(cloud, out / name)
        particle_files.append(name)
    write_pvd(out / "fields.pvd", field_files)
    write_pvd(out / "particles.pvd", particle_files)
    (out / "case.toml").write_text(
        'name = "synthetic_3d"\nmodel = "two_phase"\n\n[mesh]\n'
        f"domain = [[0.0, 0.0, 0.0], [{lx}, {ly}, {lz}]]\ncells = [{nx}, {ny}, {nz}]\n\n"
        "[fluid]\nrho_light = 1.0\nrho_heavy = 3.0\ngravity = [0.0, 0.0, -1.0]\n")
    lines = [HEADER] + [csv_row(s, s * 0.05) for s in range(1, 21)]
    (out / "diagnostics.csv").write_text("\n".join(lines) + "\n")
    return out


def figure_texts(fig) -> list[str]:
    import matplotlib.text

    return [t.get_text() for t in fig.findobj(matplotlib.text.Text) if t.get_text()]


class RunFolder(unittest.TestCase):
    def setUp(self):
        self._tmp = tempfile.TemporaryDirectory(prefix="pmflow_post_test_")
        self.addCleanup(self._tmp.cleanup)
        self.out = make_run(Path(self._tmp.name))


class RenderDensity(RunFolder):
    def test_pressure_with_default_source_renders_the_mesh(self):
        r = run("render_density.py", self.out, "--field", "pressure", "--size", "300x500",
                "--montage-size", "700x500")
        self.assertEqual(r.returncode, 0, r.stderr)
        png = self.out / "png"
        self.assertEqual(len(list(png.glob("pressure_mesh_*.png"))), len(TIMES), r.stdout)
        self.assertEqual(list(png.glob("pressure_particles_*.png")), [])
        self.assertTrue((png / "pressure_montage.png").is_file())
        self.assertIn("particles.pvd has no point array 'pressure'", r.stderr)

        # The colour range covers the value that only the last snapshot reaches.
        m = re.search(r"pressure colour range \[(\S+), (\S+)\]", r.stdout)
        self.assertIsNotNone(m, r.stdout)
        lo, hi = float(m[1]), float(m[2])
        self.assertLessEqual(lo, 0.0)
        self.assertGreaterEqual(hi, LATE_PRESSURE)
        # ... and the image shows it: over a range fitted to t = 0 ([0, 1]) the last snapshot
        # would be the top colour on 90 % of the domain (about a third of the figure).
        from PIL import Image

        last = sorted(png.glob("pressure_mesh_*.png"))[-1]
        img = np.asarray(Image.open(last).convert("RGB")).astype(int)
        top = (np.abs(img - VIRIDIS_TOP).sum(axis=2) < 30).mean()
        self.assertLess(top, 0.05, f"{last}: {top:.0%} of the pixels at the top colour")

    def test_explicit_source_without_the_field_names_the_one_with_it(self):
        r = run("render_density.py", self.out, "--field", "pressure", "--source", "particles")
        self.assertEqual(r.returncode, 2, r.stderr)
        lines = r.stderr.strip().splitlines()
        self.assertEqual(len(lines), 1, r.stderr)
        self.assertIn("fields.pvd has it: use --source mesh", lines[0])
        self.assertEqual(list(self.out.glob("png/*.png")), [])

    def test_clim_option(self):
        r = run("render_density.py", self.out, "--field", "pressure", "--source", "mesh",
                "--clim", "-1", "20", "--times", "0", "--no-montage", "--size", "300x500")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("pressure colour range [-1, 20] (--clim)", r.stdout)
        for bad in (["2", "1"], ["0", "nan"]):
            r = run("render_density.py", self.out, "--clim", *bad)
            self.assertEqual(r.returncode, 2, r.stderr)
            self.assertEqual(len(r.stderr.strip().splitlines()), 1, r.stderr)
            self.assertIn("--clim", r.stderr)


def saturated_fraction(path: Path) -> float:
    """Share of the pixels of a PNG that are clearly coloured (not white, grey or black)."""
    from PIL import Image

    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    return float((img.max(axis=2) - img.min(axis=2) > 60).mean())


class RenderDensity3D(unittest.TestCase):
    SIZE, MONTAGE_SIZE = "400x500", "900x500"

    def setUp(self):
        self._tmp = tempfile.TemporaryDirectory(prefix="pmflow_post_test_3d_")
        self.addCleanup(self._tmp.cleanup)
        self.out = make_run_3d(Path(self._tmp.name))

    def render(self, *args):
        return run("render_density.py", self.out, "--size", self.SIZE, "--montage-size",
                   self.MONTAGE_SIZE, *args)

    def check_png(self, size: str, files, density: bool):
        c = run("check_png.py", "--size", size, *(["--density"] if density else []), *files)
        self.assertEqual(c.returncode, 0, c.stdout + c.stderr)

    def test_isosurface_and_slice_per_snapshot_and_montages(self):
        r = self.render("--gif")
        self.assertEqual(r.returncode, 0, r.stderr)
        png = self.out / "png"
        tags = [f"{k * 50:06d}" for k in range(len(TIMES))]
        iso = [png / f"density_iso_{t}.png" for t in tags]
        slices = [png / f"density_slice_{t}.png" for t in tags]
        extra = [png / n for n in ("montage_iso.png", "montage_slice.png", "density_iso.gif",
                                   "density_slice.gif")]
        self.assertEqual(sorted(png.iterdir()), sorted(iso + slices + extra), r.stdout)
        self.assertIn("particles.pvd is not rendered", r.stderr)
        self.assertIn("density colour range [1, 3] (rho_light, rho_heavy of case.toml)",
                      r.stdout)
        self.assertIn("density isosurface at 2 ((rho_light + rho_heavy)/2 of case.toml)",
                      r.stdout)
        triangles = [int(n) for n in re.findall(r"isosurface (\d+) triangles", r.stdout)]
        self.assertEqual(len(triangles), len(TIMES), r.stdout)
        self.assertTrue(all(n > 0 for n in triangles), r.stdout)
        # Not blank; the slices and their montage show both fluids.
        self.check_png(self.SIZE, iso, density=False)
        self.check_png(self.MONTAGE_SIZE, [png / "montage_iso.png"], density=False)
        self.check_png(self.SIZE, slices, density=True)
        self.check_png(self.MONTAGE_SIZE, [png / "montage_slice.png"], density=True)
        # The isosurface itself is drawn, not only the outline and the colour bar (3.7 % of
        # a snapshot, 1.7 % of the montage with an empty isosurface; 7.6-9.1 % with it).
        for path in iso + [png / "montage_iso.png"]:
            self.assertGreater(saturated_fraction(path), 0.06, path)
        # The slice has no holes (y = 1/2 runs along cell faces): no white pixel in the panel.
        panel = self.slice_panel(slices[-1])
        white = (panel.min(axis=2) > 245).mean()
        self.assertLess(white, 0.001, f"{slices[-1]}: {white:.2%} white inside the panel")

    def slice_panel(self, path: Path):
        """The domain panel of a slice PNG (SIZE) as an RGB array, top row = top of the box."""
        from PIL import Image
        import render_density

        size = tuple(int(v) for v in self.SIZE.split("x"))
        layout = render_density.Layout(size, DOMAIN_3D[0] / DOMAIN_3D[2], 1)
        (px, py), (dw, dh) = layout.panels[0], layout.domain_px
        img = np.asarray(Image.open(path).convert("RGB")).astype(int)
        top = size[1] - py - dh  # the layout counts from the bottom
        return img[top:top + dh, px:px + dw]

    def test_slice_shows_x_to_the_right_and_z_up(self):
        import pyvista as pv

        path = self.out / "fields" / "fields_000000.vtu"
        mesh = pv.read(path)
        x, _, z = mesh.points.T
        mesh.point_data["density"] = np.where((x > 0.7) & (z > 1.5), 3.0, 1.0)
        write_vtu(mesh, path)
        r = self.render("--times", "0", "--no-montage")
        self.assertEqual(r.returncode, 0, r.stderr)
        panel = self.slice_panel(self.out / "png" / "density_slice_000000.png")
        h, w = panel.shape[:2]
        heavy, light = VIRIDIS_TOP, np.array([68, 1, 84])
        for (row, col), colour in (((h // 20, w - w // 20), heavy), ((h // 20, w // 20), light),
                                   ((h - h // 20, w - w // 20), light)):
            self.assertLess(np.abs(panel[row, col] - colour).sum(), 10, (row, col, colour))

    def test_isosurface_lies_on_the_interface(self):
        import pyvista as pv
        import render_density

        box = (0.0, DOMAIN_3D[0], 0.0, DOMAIN_3D[1], 0.0, DOMAIN_3D[2])
        mesh = pv.read(self.out / "fields" / "fields_000100.vtu")
        surface = render_density.IsoRenderer(pv, box, "density", 2.0).surface(mesh)
        self.assertGreater(surface.n_cells, 0)
        x, y, z = np.asarray(surface.points).T
        error = np.abs(z - interface_3d(x, y, TIMES[-1])).max()
        # Within a cell height of the interface (0.15 measured: the coarse cells cut the
        # steep wave), and across the whole box.
        self.assertLess(error, DOMAIN_3D[2] / CELLS_3D[2], f"max |z - interface| {error:.3g}")
        self.assertGreater(min(np.ptp(x), np.ptp(y)), 0.99)
        empty = render_density.IsoRenderer(pv, box, "density", 3.5).surface(mesh)
        self.assertEqual(empty.n_cells, 0)

    def test_isosurface_of_a_field_that_jumps_between_cells_is_one_sheet(self):
        # pmflow's density is discontinuous: a cell's values can all lie on one side of the
        # level and its neighbour's on the other. The isosurface is taken on the vertex
        # averages, so it stays one connected sheet instead of breaking up cell by cell.
        import pyvista as pv
        import render_density

        box = (0.0, DOMAIN_3D[0], 0.0, DOMAIN_3D[1], 0.0, DOMAIN_3D[2])
        mesh = pv.read(self.out / "fields" / "fields_000000.vtu")
        cells = mesh.cells_dict[pv.CellType.TETRA]
        centre_z = np.asarray(mesh.points)[cells].mean(axis=1)[:, 2]
        jump = np.where(centre_z > DOMAIN_3D[2] / 2, 3.0, 1.0)  # per cell, no ramp inside
        values = np.empty(mesh.n_points)
        values[cells.ravel()] = np.repeat(jump, 4)
        mesh.point_data["density"] = values
        surface = render_density.IsoRenderer(pv, box, "density", 2.0).surface(mesh)
        self.assertGreater(surface.n_cells, 0)
        self.assertEqual(surface.connectivity().point_data["RegionId"].max(), 0)
        self.assertGreater(min(np.ptp(surface.points[:, 0]), np.ptp(surface.points[:, 1])), 0.99)

    def test_particles_are_refused_in_3d(self):
        r = self.render("--source", "particles")
        self.assertEqual(r.returncode, 2, r.stderr)
        lines = r.stderr.strip().splitlines()
        self.assertEqual(len(lines), 1, r.stderr)
        self.assertIn("3D run", lines[0])
        self.assertIn("--source mesh", lines[0])
        self.assertFalse((self.out / "png").exists() and list((self.out / "png").iterdir()))

    def test_tetrahedra_make_it_3d_without_a_case_domain(self):
        (self.out / "case.toml").write_text('name = "synthetic_3d"\n')
        r = self.render("--field", "pressure", "--times", "1", "--no-montage", "--source",
                        "mesh")
        self.assertEqual(r.returncode, 0, r.stderr)
        png = self.out / "png"
        self.assertEqual(sorted(p.name for p in png.iterdir()),
                         ["pressure_iso_000100.png", "pressure_slice_000100.png"])
        self.assertIn("pressure colour range [0, 6] (data range of the 1 rendered snapshot(s))",
                      r.stdout)
        self.assertIn("pressure isosurface at 3 (middle of the colour range)", r.stdout)
        self.check_png(self.SIZE, sorted(png.glob("*.png")), density=False)


class PlotMass(RunFolder):
    def figure(self, data):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import plot_mass

        fig = plot_mass.mass_figure(plt, data, (800, 500))
        self.addCleanup(plt.close, fig)
        return fig

    def data(self, **columns):
        import plot_mass

        path = self.out / "diagnostics.csv"
        data = plot_mass.read_diagnostics(path)
        data.update(columns)
        return data

    def test_identically_zero_curve_is_named_in_the_legend(self):
        fig = self.figure(self.data())  # mass_rel_change is 0 at every step
        legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
        drift = [t for t in legend if "M(0)" in t]
        self.assertEqual(len(drift), 1, legend)
        self.assertIn("identically 0 (not drawn on log axis)", drift[0])
        # The same when no curve at all has a nonzero value.
        n = len(self.data()["time"])
        fig = self.figure(self.data(local_mass_residual=[0.0] * n))
        legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
        self.assertEqual(sum("identically 0 (not drawn on log axis)" in t for t in legend), 2,
                         legend)
        # A nonzero curve is drawn and says nothing of the kind.
        fig = self.figure(self.data(mass_rel_change=[1e-15 * (k + 1) for k in range(n)]))
        legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
        self.assertFalse(any("identically" in t for t in legend), legend)

    def test_eq14_labels(self):
        fig = self.figure(self.data())
        texts = figure_texts(fig)
        eq14 = [t for t in texts if "14" in t and "eq" in t.lower()]
        self.assertEqual(len(eq14), 1, texts)
        self.assertIn("the paper's eq. (14)", eq14[0])
        self.assertNotIn("relative", eq14[0])
        self.assertNotIn("relative mass change", fig.axes[0].get_ylabel())
        self.assertFalse([t for t in texts if "seed" in t.lower()], texts)

    def test_user_facing_text_says_the_papers_eq14(self):
        for path in [HERE / "README.md", *sorted(HERE.glob("*.py"))]:
            if path.name == Path(__file__).name:
                continue
            text = path.read_text()
            self.assertIsNone(re.search(r"\bseed", text, re.I), f"{path.name} says 'seed'")
            for m in re.finditer(r"eq(uation)?\.?\s*\(?14", text, re.I):
                before = text[max(0, m.start() - 12):m.start()]
                self.assertTrue(before.endswith("the paper's ") and m[0] == "eq. (14",
                                f"{path.name}: {text[m.start() - 30:m.end() + 10]!r}")

    def test_script_writes_the_plots(self):
        r = run("plot_mass.py", self.out, "--size", "800x500")
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertTrue((self.out / "png" / "mass_drift.png").is_file())
        self.assertTrue((self.out / "png" / "interface.png").is_file())
        c = run("check_png.py", "--size", "800x500", self.out / "png" / "mass_drift.png")
        self.assertEqual(c.returncode, 0, c.stdout + c.stderr)

    def test_row_being_written_is_ignored(self):
        with (self.out / "diagnostics.csv").open("a") as f:
            f.write(csv_row(21, 1.05)[:-3] + "e")  # same field count, cut mid-number
        r = run("plot_mass.py", self.out)
        self.assertEqual(r.returncode, 0, r.stderr)

    def test_follow_options_are_checked(self):
        for args in (["--follow", "--interval", "0"], ["--follow", "--timeout", "-1"],
                     ["--interval", "1"]):
            r = run("plot_mass.py", self.out, *args)
            self.assertEqual(r.returncode, 2, f"{args}: {r.stderr}")
            self.assertEqual(len(r.stderr.strip().splitlines()), 1, r.stderr)


class Follow(RunFolder):
    def lock_path(self) -> Path:
        path = self.out / ".pmflow.lock"
        path.write_text("4242\n")
        return path

    def follow(self, *extra) -> subprocess.Popen:
        p = subprocess.Popen([PY, str(HERE / "plot_mass.py"), "--follow", str(self.out),
                              "--interval", "0.2", *extra],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.addCleanup(lambda: p.poll() is None and p.kill())
        return p

    def finish(self, p: subprocess.Popen, within: float) -> tuple[str, str]:
        try:
            out, err = p.communicate(timeout=within)
        except subprocess.TimeoutExpired:
            p.kill()
            out, err = p.communicate()
            self.fail(f"--follow still running after {within} s: {out} {err}")
        self.assertEqual(p.returncode, 0, err)
        return out, err

    def test_ends_when_the_lock_is_free(self):
        lock = self.lock_path()
        before = lock.stat()
        out, _ = self.finish(self.follow(), within=60)
        self.assertIn("run ended", out)
        self.assertTrue((self.out / "png" / "mass_drift.png").is_file())
        after = lock.stat()
        self.assertEqual((before.st_mtime_ns, before.st_size), (after.st_mtime_ns, after.st_size))
        self.assertEqual(lock.read_text(), "4242\n")

    def test_ends_when_there_is_no_lock_file(self):
        out, _ = self.finish(self.follow(), within=60)
        self.assertIn("run ended", out)
        self.assertTrue((self.out / "png" / "mass_drift.png").is_file())

    def test_follows_while_the_lock_is_held(self):
        lock = self.lock_path()
        fd = os.open(lock, os.O_RDWR)
        self.addCleanup(os.close, fd)
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # the "run"
        png = self.out / "png" / "mass_drift.png"
        p = self.follow()
        deadline = time.monotonic() + 60
        while not png.is_file() and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.1)
        self.assertTrue(png.is_file(), "no first plot")
        time.sleep(2.0)  # ten intervals
        self.assertIsNone(p.poll(), f"--follow stopped while the lock is held: "
                                    f"{p.stdout.read() if p.poll() is not None else ''}")
        # A new row is drawn.
        first = png.stat().st_mtime_ns
        with (self.out / "diagnostics.csv").open("a") as f:
            f.write(csv_row(21, 1.05, mass_rel_change=3e-15) + "\n")
        deadline = time.monotonic() + 30
        while png.stat().st_mtime_ns == first and time.monotonic() < deadline:
            time.sleep(0.1)
        self.assertNotEqual(png.stat().st_mtime_ns, first, "not redrawn after a new row")
        self.assertIsNone(p.poll())
        fcntl.flock(fd, fcntl.LOCK_UN)  # the run ends
        out, _ = self.finish(p, within=30)
        self.assertIn("(running)", out)
        self.assertIn("step 21, t = 1.05:", out)  # the final redraw, no longer "(running)"
        self.assertIn("run ended", out)

    def test_timeout_bounds_following(self):
        lock = self.lock_path()
        fd = os.open(lock, os.O_RDWR)
        self.addCleanup(os.close, fd)
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        start = time.monotonic()
        _, err = self.finish(self.follow("--timeout", "1"), within=60)
        self.assertIn("--timeout 1 s reached", err)
        self.assertLess(time.monotonic() - start, 60)


if __name__ == "__main__":
    unittest.main()


class SpikeLag(RunFolder):
    def test_tables_of_a_run_and_refusal_of_an_empty_folder(self):
        runs = self.out.parent / "RUNS"
        runs.mkdir()
        r = run("spike_lag.py", runs)
        self.assertEqual(r.returncode, 1, r.stdout + r.stderr)
        self.assertIn("none of rt_coarse", r.stderr)
        (runs / "rt_coarse").symlink_to(self.out)
        r = run("spike_lag.py", runs)
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        # the contour positions of the synthetic diagnostics (spike_y = 0.9 - 0.1 t) at t = 1
        self.assertIn("Spike: contour", r.stdout)
        self.assertRegex(r.stdout, r"\| 20 × 80 \| 1 \| [0-9.]+ \| 0\.8000 \|")
