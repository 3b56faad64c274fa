"""The FMI and C-library targets of docs/fmi.md sec. 7, measured on the installed package.

* export of ``controller.fmu`` (from a rig controller file and from the comfort design, whose
  filter is designed over the mass box on the way) and of ``plant.fmu``, wall time;
* CPU time per communication step of ``controller.fmu`` in a C host (benches/c/fmu_host.c:
  set the four measurements, read the demand, doStep at 1 kHz), and of ``susp_rig_step``
  of the C library in the same host;
* the Rust figure to compare with is ``cargo bench --bench rig`` (``rig/step``, and
  ``rig/capi_step`` for the C entry point called from Rust).

Usage: ``python benches/fmi.py [--n 2000000]`` (needs ``cc``).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import tempfile
import time
import zipfile
from pathlib import Path

from suspension.fmi import export_controller, export_plant, header_path, library_path
from suspension.rig import RigController
from suspension.sensors import Sensors
from suspension.synthesis import comfort_design


def _timed(f, *a, **kw):  # noqa: ANN001, ANN002, ANN003
    t0 = time.perf_counter()
    out = f(*a, **kw)
    return out, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2_000_000, help="communication steps of the C host")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="suspension-fmi-bench-"))
    design = comfort_design()
    _, t_design = _timed(export_controller, design, tmp / "from_design.fmu")
    rig = RigController.from_design(design, Sensors())
    rig.save(tmp / "rig.json")
    from suspension.rig import load_rig

    ctrl, t_rig = _timed(lambda: export_controller(load_rig(tmp / "rig.json"), tmp / "controller.fmu"))
    _, t_plant = _timed(export_plant, tmp / "plant.fmu")
    print(f"export controller.fmu from a rig file   {t_rig * 1e3:8.1f} ms")
    print(f"export controller.fmu from the design   {t_design * 1e3:8.1f} ms (the filter designed on the way)")
    print(f"export plant.fmu                        {t_plant * 1e3:8.1f} ms")

    unz = tmp / "unz"
    with zipfile.ZipFile(ctrl) as z:
        z.extractall(unz)
        guid = z.read("modelDescription.xml").decode().split('guid="', 1)[1].split('"', 1)[0]
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise SystemExit("benches/fmi.py needs a C compiler (cc)")
    lib = tmp / "lib"
    lib.mkdir()
    shutil.copyfile(library_path(), lib / "libsuspension.so")
    exe = tmp / "fmu_host"
    src = Path(__file__).parent / "c" / "fmu_host.c"
    cmd = [cc, "-O2", "-std=c99", "-D_POSIX_C_SOURCE=200809L", "-I", str(header_path().parent), str(src)]
    cmd += ["-L", str(lib), "-lsuspension", f"-Wl,-rpath,{lib}", "-ldl", "-o", str(exe)]
    subprocess.run(cmd, check=True)
    binary = unz / "binaries" / "linux64" / "suspension_controller.so"
    out = subprocess.run(
        [str(exe), str(binary), (unz / "resources").as_uri(), guid, str(tmp / "rig.json"), str(args.n)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    figures = dict(line.split() for line in out.splitlines() if line)
    print(f"controller.fmu doStep in a C host        {float(figures['fmu_step_ns']):8.1f} ns CPU per step")
    print(f"susp_rig_step in a C host                {float(figures['capi_step_ns']):8.1f} ns CPU per step")
    print(json.dumps({"n": args.n, **{k: float(v) for k, v in figures.items()}}))
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
