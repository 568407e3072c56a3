#!/usr/bin/env python3
"""Checks rendered PNGs (used by CI): exists, exact size, not blank, and for density images
both fluid colours present.

    python postprocess/check_png.py FILE... --size WxH [--density] [--min-colors N]
        [--min-fraction F]

A PNG passes if it opens, is WxH pixels, has at least --min-colors distinct colours (default
16) and no single colour covers more than 98% of it. With --density it must also show both
ends of the viridis colour range, i.e. the lightest and the heaviest fluid as render_density.py
draws them: each within ±3 per channel on at least --min-fraction of the pixels (default
0.02; the colour bar alone covers far less). Prints one line per file and a summary line;
the exit code is 1 if any file fails, 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from common import Fail, parse_size, run_main

# viridis(0) and viridis(1) as 8-bit RGB (matplotlib and VTK's 256-entry lookup table).
VIRIDIS_MIN = (68, 1, 84)
VIRIDIS_MAX = (253, 231, 37)
TOLERANCE = 3


def check(path: Path, size, density: bool, min_colors: int, min_fraction: float) -> str | None:
    """None if `path` passes, else the reason it fails."""
    import numpy as np
    from PIL import Image, UnidentifiedImageError

    if not path.is_file():
        return "missing"
    try:
        with Image.open(path) as im:
            im.load()
            if im.format != "PNG":
                return f"not a PNG ({im.format})"
            rgb = np.asarray(im.convert("RGB"))
    except (UnidentifiedImageError, OSError) as e:
        return f"unreadable ({e})"
    h, w = rgb.shape[:2]
    if (w, h) != size:
        return f"size {w}x{h}, expected {size[0]}x{size[1]}"
    flat = rgb.reshape(-1, 3)
    packed = (flat[:, 0].astype(np.uint32) << 16) | (flat[:, 1].astype(np.uint32) << 8) | flat[:, 2]
    values, counts = np.unique(packed, return_counts=True)
    if len(values) < min_colors:
        return f"only {len(values)} distinct colours (blank?)"
    if counts.max() > 0.98 * len(packed):
        return f"one colour covers {counts.max() / len(packed):.1%} of the image (blank?)"
    if density:
        for name, colour in (("lightest-fluid", VIRIDIS_MIN), ("heaviest-fluid", VIRIDIS_MAX)):
            close = np.all(np.abs(flat.astype(np.int16) - np.array(colour)) <= TOLERANCE, axis=1)
            fraction = close.mean()
            if fraction < min_fraction:
                return (f"{name} colour {colour} on {fraction:.2%} of the pixels "
                        f"(need {min_fraction:.0%}): both fluids not shown")
    return None


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("files", type=Path, nargs="+", metavar="FILE")
    p.add_argument("--size", required=True, help="expected size WxH")
    p.add_argument("--density", action="store_true",
                   help="require both ends of the viridis range (density images)")
    p.add_argument("--min-colors", type=int, default=16)
    p.add_argument("--min-fraction", type=float, default=0.02)
    args = p.parse_args(argv)
    size = parse_size(args.size)
    try:
        import numpy  # noqa: F401
        import PIL  # noqa: F401
    except ImportError:
        raise Fail("numpy and pillow are needed: pip install -r postprocess/requirements.txt") from None
    failed = 0
    for f in args.files:
        reason = check(f, size, args.density, args.min_colors, args.min_fraction)
        print(f"{'ok  ' if reason is None else 'FAIL'} {f}" + ("" if reason is None else f": {reason}"))
        failed += reason is not None
    print(f"check_png: {len(args.files) - failed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    run_main(lambda: main(sys.argv[1:]))
