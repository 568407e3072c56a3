#!/usr/bin/env python3
"""Density snapshots of a pmflow run as PNG (headless VTK + matplotlib).

    python postprocess/render_density.py OUTDIR [--times T ...] [--every N]
        [--source particles|mesh|both] [--field NAME] [--clim LO HI]
        [--size WxH] [--montage-size WxH] [--gif] [--no-montage] [--iso VALUE]

Reads OUTDIR/particles.pvd and/or OUTDIR/fields.pvd and writes into OUTDIR/png/:
  density_particles_<step>.png   particles coloured by their density (like Figure 1 of the paper)
  density_mesh_<step>.png        the mesh density field (DG, drawn cell by cell)
  montage.png                    up to 6 times side by side (particles if rendered, else mesh)
  montage_mesh.png               the same for the mesh field when both sources are rendered
  density_<source>.gif           with --gif: all rendered times as an animation
(with --field F other than density, F replaces "density" in the names: F_mesh_<step>.png,
F_montage.png, ...). With the default --source both, a source whose snapshots lack the field
(the particles have no pressure) is skipped with a note; an explicitly chosen source that
lacks it is an error naming the source that has it.

Colours: viridis over one fixed range for every image of the call: --clim LO HI if given, else
for density [rho_light, rho_heavy] from OUTDIR/case.toml ([fluid]), else the data range over
all the snapshots that are rendered (every source, every selected time; a vector field is
coloured by its magnitude). Drawn without lighting, so the lightest and heaviest fluid show
exactly the two ends of the colour map (check_png.py --density relies on this). The domain
keeps its true aspect ratio; the VTK image is rendered at exactly the pixel size it occupies in
the figure.

3D runs (a [mesh] domain of case.toml with three entries, or tetrahedra / points off the z = 0
plane in the first fields.pvd snapshot) are drawn from the mesh field only, per snapshot:
  density_iso_<step>.png         the isosurface density = (rho_light + rho_heavy)/2 (case.toml
                                 [fluid]; else the middle of the colour range; --iso VALUE sets
                                 it), coloured by height z over the domain's z range, inside the
                                 domain's outline, seen by one fixed camera for every snapshot
  density_slice_<step>.png       the plane y = mid-domain, coloured like the 2D mesh images
  montage_iso.png, montage_slice.png, density_iso.gif, density_slice.gif
(same renaming with --field). The default sizes are 800x1000 and 1800x1000 in 3D. Particles
are not drawn in 3D (millions of points); --source particles is then an error.

Exit code 2 with a one-line message when OUTDIR has no output, no rendered source has the
field, --clim is not a finite LO < HI, --source particles is asked for in 3D, or no OpenGL is
available.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from common import Fail, Snapshot, parse_size, prepare_headless_vtk, read_case, read_pvd, run_main

CMAP = "viridis"
MONTAGE_PANELS = 6
SIZES_2D = ("600x1000", "1400x1000")  # --size, --montage-size defaults
SIZES_3D = ("800x1000", "1800x1000")
ISO_CMAP = "plasma"  # the height colouring of the isosurface, distinct from the field's viridis
# From the domain centre towards the 3D camera: in front (-y), to the right (+x) and above (+z).
VIEW_DIRECTION = (0.55, -1.0, 0.5)


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("outdir", type=Path, help="output folder of `pmflow run`")
    p.add_argument("--times", type=float, nargs="+", metavar="T",
                   help="render the snapshots nearest to these times (default: all)")
    p.add_argument("--every", type=int, default=1, metavar="N",
                   help="render every N-th snapshot (ignored with --times)")
    p.add_argument("--source", choices=["particles", "mesh", "both"], default="both",
                   help="what to draw (default: both, where present)")
    p.add_argument("--size", help=f"snapshot PNG size WxH (default {SIZES_2D[0]}, "
                                   f"3D: {SIZES_3D[0]})")
    p.add_argument("--montage-size",
                   help=f"montage PNG size WxH (default {SIZES_2D[1]}, 3D: {SIZES_3D[1]})")
    p.add_argument("--gif", action="store_true", help="also write an animated GIF per source")
    p.add_argument("--no-montage", action="store_true", help="skip montage.png")
    p.add_argument("--field", default="density",
                   help="point array to colour by (default density; e.g. pressure, or psi for "
                        "scalar transport); with --source both, sources without it are skipped")
    p.add_argument("--clim", type=float, nargs=2, metavar=("LO", "HI"),
                   help="colour range (default: [rho_light, rho_heavy] of case.toml for "
                        "density, else the data range over all rendered snapshots)")
    p.add_argument("--iso", type=float, metavar="VALUE",
                   help="3D: the isosurface value (default: (rho_light + rho_heavy)/2 of "
                        "case.toml for density, else the middle of the colour range)")
    args = p.parse_args(argv)
    if args.every < 1:
        p.error("--every must be >= 1")
    if args.clim is not None:
        lo, hi = args.clim
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise Fail(f"--clim {lo:g} {hi:g}: need finite LO < HI")
    if args.iso is not None and not math.isfinite(args.iso):
        raise Fail(f"--iso {args.iso:g}: need a finite value")
    return args


def select(snapshots: list[Snapshot], times, every: int) -> list[Snapshot]:
    if not times:
        return snapshots[::every]
    picked = []
    for t in times:
        best = min(snapshots, key=lambda s: abs(s.time - t))
        if best not in picked:
            picked.append(best)
    return sorted(picked, key=lambda s: s.time)


def spread(items: list, n: int) -> list:
    """At most n items, evenly spaced, first and last included."""
    if len(items) <= n:
        return items
    return [items[round(k * (len(items) - 1) / (n - 1))] for k in range(n)]


class Layout:
    """Pixel boxes of a figure: one or more domain panels (left to right) and a colour bar."""

    LEFT, RIGHT, TOP, BOTTOM, GAP, BAR_W, BAR_GAP = 64, 120, 56, 52, 32, 22, 18

    def __init__(self, size: tuple[int, int], aspect: float, panels: int):
        w, h = size
        avail_w = w - self.LEFT - self.RIGHT - self.GAP * (panels - 1)
        avail_h = h - self.TOP - self.BOTTOM
        pw = avail_w / panels
        if avail_w < 8 * panels or avail_h < 8:
            raise Fail(f"figure size {w}x{h} is too small for {panels} panel(s)")
        if pw / avail_h > aspect:
            dh, dw = avail_h, max(1, round(avail_h * aspect))
        else:
            dw, dh = max(1, int(pw)), max(1, round(int(pw) / aspect))
        self.size, self.domain_px = (w, h), (dw, dh)
        used_w = panels * dw + (panels - 1) * self.GAP
        x0 = self.LEFT + (avail_w + self.GAP * (panels - 1) - used_w) // 2
        y0 = self.BOTTOM + (avail_h - dh) // 2  # from the bottom, matplotlib convention
        self.panels = [(x0 + k * (dw + self.GAP), y0) for k in range(panels)]
        self.bar = (x0 + used_w + self.BAR_GAP, y0, self.BAR_W, dh)

    def frac(self, x, y, bw, bh):
        w, h = self.size
        return [x / w, y / h, bw / w, bh / h]


def domain_bounds(case: dict, read_first) -> tuple[float, float, float, float]:
    """[mesh] domain of case.toml, else the bounds of `read_first()` (a snapshot)."""
    try:
        (x0, y0), (x1, y1) = case["mesh"]["domain"]
        return float(x0), float(x1), float(y0), float(y1)
    except (KeyError, TypeError, ValueError):
        b = read_first().bounds
        return b[0], b[1], b[2], b[3]


def point_arrays(pv, path: Path) -> list[str]:
    """Names of the point arrays of a .vtu file (reads only the file's header)."""
    try:
        return list(pv.get_reader(path).point_array_names)
    except Exception as e:  # VTK reader errors surface as various types
        raise Fail(f"cannot read {path}: {e}") from None


def field_range(pv, path: Path, field: str) -> tuple[float, float]:
    """(min, max) of the finite values of `field` in one snapshot (|v| for a vector field,
    as it is coloured); (inf, -inf) if there are none. Reads only that array."""
    import numpy as np

    try:
        reader = pv.get_reader(path)
        reader.disable_all_point_arrays()
        reader.enable_point_array(field)
        values = np.asarray(reader.read().point_data[field], dtype=float)
    except KeyError:
        raise Fail(f"{path}: no point array '{field}'") from None
    except Exception as e:  # VTK reader errors surface as various types
        raise Fail(f"cannot read {path}: {e}") from None
    if values.ndim > 1:
        values = np.linalg.norm(values, axis=1)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return math.inf, -math.inf
    return float(values.min()), float(values.max())


def colour_range(pv, case: dict, snapshots: list[Snapshot], field: str, clim):
    """The colour range of every image and where it comes from: --clim, else the fluids of
    case.toml for density, else the data range over all `snapshots` (the rendered ones)."""
    fluid = case.get("fluid", {}) if isinstance(case, dict) else {}
    if clim is not None:
        lo, hi = clim
        origin = "--clim"
    elif field == "density" and "rho_light" in fluid and "rho_heavy" in fluid:
        lo, hi = sorted((float(fluid["rho_light"]), float(fluid["rho_heavy"])))
        origin = "rho_light, rho_heavy of case.toml"
    else:
        lo, hi = math.inf, -math.inf
        for snap in snapshots:
            a, b = field_range(pv, snap.path, field)
            lo, hi = min(lo, a), max(hi, b)
        if lo > hi:
            raise Fail(f"'{field}' has no finite value in the {len(snapshots)} rendered "
                       f"snapshot(s); give the colour range with --clim LO HI")
        origin = f"data range of the {len(snapshots)} rendered snapshot(s)"
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise Fail(f"{field} colour range is not finite")
    if hi <= lo:
        lo, hi = lo - 0.5, hi + 0.5
    return (lo, hi), origin


class DomainRenderer:
    """Renders density on the domain [x0,x1]x[y0,y1] to images that show exactly the domain.

    With `depth` set, the data lie in the plane y = depth of a 3D domain and `bounds` are
    (x0, x1, z0, z1): the camera looks along +y with z up (x to the right)."""

    def __init__(self, pv, bounds, clim, field, depth: float | None = None):
        self.pv, self.bounds, self.clim, self.field = pv, bounds, clim, field
        self.depth = depth

    def render(self, kind: str, mesh, size: tuple[int, int]):
        """An RGB array of `size` (w, h) pixels showing exactly the domain."""
        pv = self.pv
        x0, x1, y0, y1 = self.bounds
        field = self.field
        if field not in mesh.point_data:
            raise Fail(f"no point array '{field}' in the {kind} data")
        pl = pv.Plotter(off_screen=True, window_size=size)
        try:
            pl.set_background("white")
            if kind == "particles":
                # A PolyData of bare points is much cheaper to draw than 1M VTK_VERTEX cells.
                cloud = pv.PolyData(mesh.points)
                cloud.point_data[field] = mesh.point_data[field]
                actor = pl.add_mesh(cloud, scalars=field, cmap=CMAP, clim=self.clim,
                                    style="points", point_size=1, lighting=False,
                                    render_points_as_spheres=False, show_scalar_bar=False)
            else:
                actor = pl.add_mesh(mesh, scalars=field, cmap=CMAP, clim=self.clim,
                                    lighting=False, show_scalar_bar=False,
                                    interpolate_before_map=True)
            cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
            if self.depth is None:
                pl.camera_position = [(cx, cy, 10.0 * max(x1 - x0, y1 - y0)), (cx, cy, 0.0),
                                      (0, 1, 0)]
            else:  # cy is the middle height
                far = self.depth - 10.0 * max(x1 - x0, y1 - y0)
                pl.camera_position = [(cx, far, cy), (cx, self.depth, cy), (0, 0, 1)]
            pl.camera.parallel_projection = True
            pl.camera.parallel_scale = (y1 - y0) / 2
            pl.renderer.ResetCameraClippingRange()
            if kind == "particles":
                # Square points big enough to leave few holes: 2.5x the mean spacing in
                # pixels (a pixel stays uncovered with probability ~exp(-6)).
                spacing = math.sqrt(size[0] * size[1] / max(1, mesh.n_points))
                actor.prop.point_size = min(12, max(1, math.ceil(2.5 * spacing)))
            pl.render()
            return pl.screenshot(return_img=True)
        finally:
            pl.close()


def draw_figure(plt, layout: Layout, panels, bounds, clim, titles, suptitle, out: Path,
                field: str = "density", axes: tuple[str, str] | None = ("x", "y"),
                cmap: str = CMAP):
    """One PNG: the domain images (pixel exact), axes in domain units, a colour bar.

    `axes` names the horizontal and vertical axes; None draws the images without axes (3D
    views). The colour bar shows `cmap` over `clim`, labelled `field`."""
    import matplotlib as mpl

    x0, x1, y0, y1 = bounds
    w, h = layout.size
    fig = plt.figure(figsize=(w / 100, h / 100), dpi=100)
    dw, dh = layout.domain_px
    for k, ((px, py), img, title) in enumerate(zip(layout.panels, panels, titles)):
        ax = fig.add_axes(layout.frac(px, py, dw, dh))
        ax.imshow(img, extent=(x0, x1, y0, y1), origin="upper", interpolation="nearest",
                  aspect="auto")
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_title(title, fontsize=11)
        if axes is None:
            ax.set_axis_off()
            continue
        ax.set_xlabel(axes[0])
        ax.set_xticks([x0, (x0 + x1) / 2, x1])
        ax.xaxis.set_major_formatter(mpl.ticker.FormatStrFormatter("%g"))
        if k == 0:
            ax.set_ylabel(axes[1])
        else:
            ax.tick_params(labelleft=False)
    cax = fig.add_axes(layout.frac(*layout.bar))
    sm = mpl.cm.ScalarMappable(norm=mpl.colors.Normalize(*clim), cmap=cmap)
    fig.colorbar(sm, cax=cax, label=field)
    if suptitle:
        # Just above the panel titles, so a short montage row stays one block.
        bottom = min(layout.panels[0][1] + dh + 30, h - 24)
        fig.suptitle(suptitle, fontsize=12, y=bottom / h, va="bottom")
    fig.savefig(out, dpi=100)
    plt.close(fig)


def resize(image, size: tuple[int, int]):
    """`image` (RGB array) resampled to `size` (w, h) with a Lanczos filter."""
    import numpy as np
    from PIL import Image

    if image.shape[1::-1] == size:
        return image
    return np.asarray(Image.fromarray(image).resize(size, Image.Resampling.LANCZOS))


def write_gif(frames: list[Path], out: Path):
    from PIL import Image

    images = [Image.open(f).convert("RGB") for f in frames]
    pal = [im.quantize(colors=255, method=Image.Quantize.MEDIANCUT) for im in images]
    pal[0].save(out, save_all=True, append_images=pal[1:], duration=600, loop=0)


class View:
    """One kind of image drawn per snapshot of a source, with its montage and GIF.

    `render(mesh, (w, h))` gives the RGB panel image and a note on what it shows;
    `draw(layout, images, titles, out)` writes a figure of one or more panels."""

    def __init__(self, label: str, montage_name: str, aspect: float, render, draw):
        self.label, self.montage_name, self.aspect = label, montage_name, aspect
        self.render, self.draw = render, draw


def render_views(pv, png: Path, field: str, snapshots: list[Snapshot], views: list[View],
                 size, montage_size, args):
    """Renders every view of every snapshot (each snapshot read once), then the montages
    (up to MONTAGE_PANELS times) and, with --gif, the animations."""
    in_montage = [] if args.no_montage else spread(snapshots, MONTAGE_PANELS)
    single = {v.label: Layout(size, v.aspect, 1) for v in views}
    montage = {v.label: Layout(montage_size, v.aspect, len(in_montage)) if in_montage else None
               for v in views}
    montage_images = {v.label: [] for v in views}
    frames = {v.label: [] for v in views}
    for snap in snapshots:
        start = time.perf_counter()
        try:
            mesh = pv.read(snap.path)
        except Exception as e:  # VTK reader errors surface as various types
            raise Fail(f"cannot read {snap.path}: {e}") from None
        for view in views:
            layout = single[view.label]
            image, what = view.render(mesh, layout.domain_px)
            out = png / f"{field}_{view.label}_{snap.tag}.png"
            view.draw(layout, [image], [f"t = {snap.time:.4g}"], out)
            frames[view.label].append(out)
            if snap in in_montage:
                # Resampled, not rendered again: a second VTK render of 1M points at another
                # window size costs seconds; the pure-colour regions stay exact.
                montage_images[view.label].append(
                    (snap, resize(image, montage[view.label].domain_px)))
            print(f"{out}  ({what}, {time.perf_counter() - start:.2f} s)")
            start = time.perf_counter()
        del mesh
    for view in views:
        if montage[view.label] is not None:
            pairs = montage_images[view.label]
            view.draw(montage[view.label], [img for _, img in pairs],
                      [f"t = {s.time:.4g}" for s, _ in pairs], png / view.montage_name)
            print(png / view.montage_name)
        if args.gif and frames[view.label]:
            gif = png / f"{field}_{view.label}.gif"
            write_gif(frames[view.label], gif)
            print(gif)


def case_domain(case: dict) -> list[tuple[float, float]] | None:
    """The [mesh] domain of case.toml as (lo, hi) per axis (two or three axes), else None."""
    try:
        lo, hi = case["mesh"]["domain"]
        if len(lo) != len(hi) or len(lo) not in (2, 3):
            return None
        return [(float(a), float(b)) for a, b in zip(lo, hi)]
    except (KeyError, TypeError, ValueError):
        return None


def geometry(pv, path: Path):
    """The points and cells of a snapshot, without its point arrays."""
    try:
        reader = pv.get_reader(path)
        reader.disable_all_point_arrays()
        return reader.read()
    except Exception as e:  # VTK reader errors surface as various types
        raise Fail(f"cannot read {path}: {e}") from None


def is_3d(pv, case: dict, series: dict) -> bool:
    """A 3D run: the case domain has three entries, or the first snapshot (of the mesh, else
    of the particles) has tetrahedra or points off the z = 0 plane."""
    import numpy as np

    domain = case_domain(case)
    if domain is not None and len(domain) == 3:
        return True
    snaps = series["mesh"] or series["particles"]
    grid = geometry(pv, snaps[0].path)
    if grid.n_points == 0:
        return False
    z = np.asarray(grid.points)[:, 2]
    tetra = hasattr(grid, "celltypes") and bool(np.any(grid.celltypes == pv.CellType.TETRA))
    return tetra or bool(np.any(z != 0.0))


def iso_value(case: dict, field: str, clim, iso) -> tuple[float, str]:
    """The isosurface value and where it comes from: --iso, else for density the mean of the
    two fluid densities of case.toml, else the middle of the colour range."""
    fluid = case.get("fluid", {}) if isinstance(case, dict) else {}
    if iso is not None:
        return iso, "--iso"
    if field == "density" and "rho_light" in fluid and "rho_heavy" in fluid:
        return ((float(fluid["rho_light"]) + float(fluid["rho_heavy"])) / 2,
                "(rho_light + rho_heavy)/2 of case.toml")
    return (clim[0] + clim[1]) / 2, "middle of the colour range"


class IsoRenderer:
    """The isosurface field = value, coloured by height z over [z0, z1], in the outline of the
    domain box (x0, x1, y0, y1, z0, z1), seen by a fixed parallel camera along VIEW_DIRECTION
    that frames the box (so every snapshot is seen the same way). `aspect` is the width over
    the height of that view."""

    MARGIN = 0.04  # of the larger side of the projected box, on every side

    def __init__(self, pv, box, field: str, value: float):
        import numpy as np

        self.pv, self.box, self.field, self.value = pv, box, field, value
        x0, x1, y0, y1, z0, z1 = box
        back = np.array(VIEW_DIRECTION, dtype=float)
        back /= np.linalg.norm(back)
        right = np.cross(-back, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, -back)
        corners = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)])
        u, v = corners @ right, corners @ up
        pad = self.MARGIN * max(np.ptp(u), np.ptp(v))
        width, height = np.ptp(u) + 2 * pad, np.ptp(v) + 2 * pad
        self.aspect = float(width / height)
        self.scale = float(height / 2)
        self.centre = corners.mean(axis=0)
        self.camera = self.centre + 10.0 * max(x1 - x0, y1 - y0, z1 - z0) * back
        self.up = up

    def surface(self, mesh):
        """The isosurface of the snapshot `mesh` (a vector field: of its magnitude)."""
        import numpy as np

        if self.field not in mesh.point_data:
            raise Fail(f"no point array '{self.field}' in the mesh data")
        values = np.asarray(mesh.point_data[self.field], dtype=float)
        if values.ndim > 1:
            values = np.linalg.norm(values, axis=1)
        return self.continuous(mesh, values).contour([self.value], scalars="iso",
                                                     compute_scalars=False)

    def continuous(self, mesh, values):
        """The snapshot's discontinuous field (every cell has its own vertices) as the continuous
        field of its vertex averages on the merged mesh, as the contour diagnostics of pmflow
        take it: the isosurface of a DG field cell by cell breaks up wherever the level falls
        between two cells' values."""
        import numpy as np

        points = np.asarray(mesh.points, dtype=float)
        x0, x1, y0, y1, z0, z1 = self.box
        tol = 1e-9 * max(x1 - x0, y1 - y0, z1 - z0)
        _, first, inverse = np.unique(np.round(points / tol).astype(np.int64), axis=0,
                                      return_index=True, return_inverse=True)
        inverse = inverse.ravel()
        counts = np.bincount(inverse)
        average = np.bincount(inverse, weights=values) / counts
        cells = mesh.cells_dict.get(self.pv.CellType.TETRA)
        if cells is None:
            raise Fail("a 3D snapshot without tetrahedra")
        grid = self.pv.UnstructuredGrid({self.pv.CellType.TETRA: inverse[cells]}, points[first])
        grid.point_data["iso"] = average
        return grid

    def render(self, mesh, size: tuple[int, int]):
        pv = self.pv
        surface = self.surface(mesh)
        pl = pv.Plotter(off_screen=True, window_size=size)
        try:
            pl.set_background("white")
            pl.add_mesh(pv.Box(self.box).outline(), color="black", line_width=1)
            if surface.n_cells:
                surface.point_data["z"] = surface.points[:, 2]
                pl.add_mesh(surface, scalars="z", cmap=ISO_CMAP, clim=self.box[4:],
                            show_scalar_bar=False)
            pl.camera_position = [tuple(self.camera), tuple(self.centre), tuple(self.up)]
            pl.camera.parallel_projection = True
            pl.camera.parallel_scale = self.scale
            pl.renderer.ResetCameraClippingRange()
            pl.render()
            image = pl.screenshot(return_img=True)
        finally:
            pl.close()
        return image, f"{mesh.n_cells} cells, isosurface {surface.n_cells} triangles"


def views_3d(pv, plt, case: dict, box, clim, args) -> list[View]:
    """The isosurface and mid-plane slice views of a 3D run."""
    x0, x1, y0, y1, z0, z1 = box
    field = args.field
    value, origin = iso_value(case, field, clim, args.iso)
    print(f"{field} isosurface at {value:.6g} ({origin})")
    iso = IsoRenderer(pv, box, field, value)
    ymid = (y0 + y1) / 2
    plane = (x0, x1, z0, z1)
    flat = DomainRenderer(pv, plane, clim, field, depth=ymid)
    prefix = "" if field == "density" else f"{field}_"

    def render_slice(mesh, size):
        cut = mesh.slice(normal="y", origin=((x0 + x1) / 2, ymid, (z0 + z1) / 2))
        return flat.render("mesh", cut, size), f"slice {cut.n_cells} polygons"

    def draw_iso(layout, images, titles, out):
        draw_figure(plt, layout, images, (0.0, 1.0, 0.0, 1.0), box[4:], titles,
                    f"{field} = {value:.4g}, coloured by height", out, "z", axes=None,
                    cmap=ISO_CMAP)

    def draw_slice(layout, images, titles, out):
        draw_figure(plt, layout, images, plane, clim, titles, f"{field} (y = {ymid:.4g})",
                    out, field, axes=("x", "z"))

    return [View("iso", f"{prefix}montage_iso.png", iso.aspect, iso.render, draw_iso),
            View("slice", f"{prefix}montage_slice.png", (x1 - x0) / (z1 - z0), render_slice,
                 draw_slice)]


def main_3d(pv, plt, args, case: dict, series: dict, png: Path):
    outdir: Path = args.outdir
    if args.source == "particles":
        raise Fail(f"{outdir} is a 3D run: particles are not rendered in 3D (millions of "
                   f"points); use --source mesh (the default renders the mesh)")
    if not series["mesh"]:
        raise Fail(f"{outdir} is a 3D run without fields.pvd snapshots (particles are not "
                   f"rendered in 3D)")
    arrays = point_arrays(pv, series["mesh"][0].path)
    if args.field not in arrays:
        raise Fail(f"no point array '{args.field}' to render (fields.pvd has "
                   f"{', '.join(arrays) or 'none'})")
    if args.source == "both" and series["particles"]:
        print("note: 3D run: particles.pvd is not rendered (millions of points); drawing the "
              "mesh field", file=sys.stderr)
    size = parse_size(args.size or SIZES_3D[0])
    montage_size = parse_size(args.montage_size or SIZES_3D[1])
    domain = case_domain(case)
    if domain is not None and len(domain) == 3:
        box = tuple(v for axis in domain for v in axis)
    else:
        box = tuple(geometry(pv, series["mesh"][0].path).bounds)
    if not all(box[2 * k + 1] > box[2 * k] for k in range(3)):
        raise Fail(f"3D domain {box} has an empty extent")
    chosen = select(series["mesh"], args.times, args.every)
    clim, origin = colour_range(pv, case, chosen, args.field, args.clim)
    print(f"{args.field} colour range [{clim[0]:.6g}, {clim[1]:.6g}] ({origin})")
    png.mkdir(exist_ok=True)
    views = views_3d(pv, plt, case, box, clim, args)
    render_views(pv, png, args.field, chosen, views, size, montage_size, args)
    return 0


def main(argv=None):
    args = parse_args(argv)
    outdir: Path = args.outdir
    for text in (args.size, args.montage_size):
        if text is not None:
            parse_size(text)
    if not outdir.is_dir():
        raise Fail(f"{outdir} is not a folder")
    series = {
        "particles": read_pvd(outdir / "particles.pvd"),
        "mesh": read_pvd(outdir / "fields.pvd"),
    }
    wanted = ["particles", "mesh"] if args.source == "both" else [args.source]
    present = [s for s in wanted if series[s]]
    what = {"particles": "particles.pvd", "mesh": "fields.pvd"}
    if not present:
        names = " or ".join(what[s] for s in wanted)
        raise Fail(f"{outdir} has no output to render (no {names} listing existing snapshots)")

    prepare_headless_vtk()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pyvista as pv

    case = read_case(outdir)
    png = outdir / "png"
    if is_3d(pv, case, series):
        return main_3d(pv, plt, args, case, series, png)
    size = parse_size(args.size or SIZES_2D[0])
    montage_size = parse_size(args.montage_size or SIZES_2D[1])

    # The sources whose snapshots hold the field (the particles carry density and velocity
    # only; the mesh also pressure).
    arrays = {s: point_arrays(pv, series[s][0].path) for s in ("particles", "mesh") if series[s]}
    sources = [s for s in present if args.field in arrays[s]]
    if not sources:
        lacking = "; ".join(f"{what[s]} has {', '.join(arrays[s]) or 'none'}" for s in present)
        others = [s for s in arrays if s not in present and args.field in arrays[s]]
        hint = f"; {what[others[0]]} has it: use --source {others[0]}" if others else ""
        raise Fail(f"no point array '{args.field}' to render ({lacking}){hint}")
    for s in present:
        if s not in sources:
            print(f"note: {what[s]} has no point array '{args.field}' "
                  f"({', '.join(arrays[s]) or 'none'}); rendering {' and '.join(sources)} only",
                  file=sys.stderr)

    png.mkdir(exist_ok=True)

    chosen = {kind: select(series[kind], args.times, args.every) for kind in sources}
    first = series["mesh"][0].path if series["mesh"] else series["particles"][0].path
    bounds = domain_bounds(case, lambda: pv.read(first))
    clim, origin = colour_range(pv, case, [s for k in sources for s in chosen[k]], args.field,
                                args.clim)
    print(f"{args.field} colour range [{clim[0]:.6g}, {clim[1]:.6g}] ({origin})")
    x0, x1, y0, y1 = bounds
    aspect = (x1 - x0) / (y1 - y0)
    renderer = DomainRenderer(pv, bounds, clim, args.field)
    Layout(size, aspect, 1)  # a size too small fails before anything is drawn

    prefix = "" if args.field == "density" else f"{args.field}_"
    for kind in sources:
        label = "particles" if kind == "particles" else "mesh"
        name = f"{prefix}montage.png" if kind == sources[0] else f"{prefix}montage_{label}.png"

        def render(mesh, px, kind=kind):
            what = f"{mesh.n_points} particles" if kind == "particles" else f"{mesh.n_cells} cells"
            return renderer.render(kind, mesh, px), what

        def draw(layout, images, titles, out, label=label):
            draw_figure(plt, layout, images, bounds, clim, titles, f"{args.field} ({label})",
                        out, args.field)

        view = View(label, name, aspect, render, draw)
        render_views(pv, png, args.field, chosen[kind], [view], size, montage_size, args)
    return 0


if __name__ == "__main__":
    run_main(lambda: main(sys.argv[1:]))
