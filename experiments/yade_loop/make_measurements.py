"""Write one MEASUREMENTS.toml per hidden effect of the YADE data (``LIQUEFY_YADE_DATA`` or
../shared/data/yade beside the checkout): sigma3 and e0 from each file's first line, 100 and 300 kPa
for calibration, 200 kPa for validation.

    python experiments/yade_loop/make_measurements.py [--out experiments/yade_loop/data]

Then, per effect: ``liquefy diagnose experiments/yade_loop/MODEL.toml
experiments/yade_loop/data/<effect>/MEASUREMENTS.toml --out out/yade_<effect>``.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
EFFECTS = ("plain", "rolling", "cohesion", "hertz")
ROLES = {100: "calibration", 200: "validation", 300: "calibration"}
HEADER = re.compile(r"#\s*YADE\s+(\w+)\s+N=(\d+)\s+sigma3=([\d.]+)\s*kPa\s+e0=([\d.]+)")


def data_folder() -> Path:
    d = Path(os.environ.get("LIQUEFY_YADE_DATA", HERE.parents[2] / "shared" / "data" / "yade"))
    if not (d / "README.md").is_file():
        sys.exit(f"make_measurements: the YADE data folder {d} is not there: set LIQUEFY_YADE_DATA")
    return d


def write(effect: str, src: Path, out: Path) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    lines = [f'title = "YADE 2023.02a drained triaxial, hidden: {effect}"',
             "[material]", "density = 2660.0", "diameters = [0.04, 0.05, 0.06, 0.075]",
             "passing = [0.0, 0.3, 0.7, 1.0]", 'by = "number"', ""]
    for s3 in sorted(ROLES):
        f = src / f"{effect}_{s3}.csv"
        m = HEADER.match(f.open().readline())
        if m is None or m.group(1) != effect or float(m.group(3)) != s3:
            sys.exit(f"make_measurements: {f}: first line is not '# YADE {effect} N=... sigma3={s3} kPa e0=...'")
        shutil.copyfile(f, out / f.name)
        lines += ["[[tests]]", f'name = "s{s3}"', 'kind = "drained_triaxial"', f"sigma3 = {s3}e3",
                  f"e0 = {float(m.group(4))}", f'curve = "{f.name}"',
                  'columns = { axial_strain = "axial_strain", q = "q_kPa", volumetric_strain = "volumetric_strain" }',
                  'units = { q = "kPa" }', f'role = "{ROLES[s3]}"', ""]
    p = out / "MEASUREMENTS.toml"
    p.write_text("\n".join(lines))
    return p


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE / "data")
    a = ap.parse_args(argv)
    src = data_folder()
    for e in EFFECTS:
        print(write(e, src, a.out / e))


if __name__ == "__main__":
    main()
