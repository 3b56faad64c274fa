"""The FMI and C-library targets of docs/fmi.md sec. 7, measured on the installed package.

* export of ``controller.fmu`` (from a rig controller file and from the comfort design, whose
  filter is designed over the mass box on the way) and of ``plant.fmu``, wall time;
* CPU time per communication step of ``controller.fmu`` in a C host (benches/c/fmu_host.c:
  set the four measurements, read the demand, doStep at 1 kHz), and of ``susp_rig_step``
  of the C library in the same host;
* the Rust figure to compare with is ``cargo bench --bench rig`` (``rig/step``, and
  ``rig/capi_step`` for the C entry point called from Rust).

* ``--accuracy``: the two FMUs in closed loop with the plant stepped at the controller's period
  h (the road velocity held at its mean over each period) against ``simulate`` on 10 s of ISO C
  at 20 m/s (comfort design, default sensors and noise): the figures of docs/fmi.md sec. 4
  (stepped at dt the loop is ``simulate`` bit for bit, tests/test_fmi.py).

* ``--long``: the two FMUs for 60 s at the vertex (1168, 89) on ISO D at 20 m/s with the filter of
  the nominal car: bit for bit with ``simulate``, and against the passive car.

Usage: ``python benches/fmi.py [--n 2000000] [--accuracy] [--long]`` (needs ``cc`` and, for
``--accuracy``, FMPy).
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


def _timed(f, *a, **kw):
    t0 = time.perf_counter()
    out = f(*a, **kw)
    return out, time.perf_counter() - t0


def _open(path: Path, tmp: Path):
    import fmpy
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(str(path))
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=fmpy.extract(str(path), unzipdir=str(tmp / path.stem)),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=path.stem,
    )
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


def accuracy(t_end: float = 10.0) -> None:
    """The co-simulation at the controller's period against ``simulate`` (docs/fmi.md sec. 4)."""
    import numpy as np

    from suspension import MasterSlave, _core, roads, simulate
    from suspension.rig import sensor_noise

    dt, every = 1e-4, 10
    n = round(t_end / dt)
    tmp = Path(tempfile.mkdtemp(prefix="suspension-fmi-accuracy-"))
    design = comfort_design()
    rig = RigController.from_design(design, Sensors())
    slave = MasterSlave(design)
    road = _core.iso8608_profile("C", 20.0, dt, n + 1, 7)
    ref = simulate(controller=slave, road=roads.profile(road, dt), t_end=n * dt, dt=dt, delay=design.delay, sensors=rig)
    plant, pv = _open(export_plant(tmp / "plant.fmu", slave=slave), tmp)
    ctrl, cv = _open(export_controller(rig, tmp / "controller.fmu"), tmp)
    noise, sig = sensor_noise(rig.sensors, 0, 0), list(rig.sensors.signals)
    h = every * dt
    got = []
    for j in range(n // every):
        k = j * every
        plant.setReal([pv["road_height"], pv["road_velocity"]], [road[k], (road[k + every] - road[k]) / h])
        out = plant.getReal([pv[s] for s in [*sig, "flow_lo", "flow_hi", "delivered_flow"]])
        y = [out[i] + v for i, v in enumerate(noise.next())]
        ctrl.setReal([cv[s] for s in [*sig, "flow_lo", "flow_hi", "delivered_flow"]], y + out[len(sig) :])
        plant.setReal([pv["demand"], pv["demand_next"]], ctrl.getReal([cv["demand"], cv["demand_next"]]))
        got.append(plant.getReal([pv["x1"], pv["body_acc"]]))
        ctrl.doStep(k * dt, h)
        plant.doStep(k * dt, h)
    g = np.array(got)
    x1, acc = ref.states[:n:every, 0], ref.body_acc[:n:every]
    rms = lambda a: float(np.sqrt(np.mean(a**2)))  # noqa: E731
    print(f"plant at h = {h * 1e3:g} ms, {t_end:g} s of ISO C at 20 m/s, against simulate:")
    print(f"  RMS body acceleration  {rms(g[:, 1]) / rms(acc):.4f}x")
    print(f"  RMS deflection         {rms(g[:, 0]) / rms(x1):.4f}x")
    print(f"  max |deflection difference| / max |deflection|  {np.abs(g[:, 0] - x1).max() / np.abs(x1).max():.3f}")
    shutil.rmtree(tmp, ignore_errors=True)


def long_run(t_end: float = 60.0) -> None:
    """The two FMUs for ``t_end`` at the mass box's heavy-body, light-wheel vertex (1168, 89) on ISO D at
    20 m/s, the filter designed at the nominal car (off the plant's model), both stepped at dt: the
    final state against ``simulate`` bit for bit, and the run against the passive car."""
    from suspension import MasterSlave, QuarterCar, _core, roads, simulate
    from suspension.controllers import Passive
    from suspension.rig import sensor_noise

    dt, every = 1e-4, 10
    n = round(t_end / dt)
    tmp = Path(tempfile.mkdtemp(prefix="suspension-fmi-long-"))
    car, design = QuarterCar(ms=1168.0, mu=89.0), comfort_design()
    rig = RigController.from_design(design, Sensors())  # the filter of the nominal car
    slave = MasterSlave(design)
    road = _core.iso8608_profile("D", 20.0, dt, n + 1, 11)
    prof = roads.profile(road, dt)
    kw = {"t_end": n * dt, "dt": dt, "decimate": 100}
    ref = simulate(car, controller=slave, road=prof, delay=design.delay, sensors=rig, allow_unverified=True, **kw)
    pas = simulate(car, controller=Passive(), road=prof, **kw)
    t0 = time.perf_counter()
    plant, pv = _open(export_plant(tmp / "plant.fmu", car=car, slave=slave), tmp)
    ctrl, cv = _open(export_controller(rig, tmp / "controller.fmu"), tmp)
    noise, sig = sensor_noise(rig.sensors, 0, 0), list(rig.sensors.signals)
    names = [*sig, "flow_lo", "flow_hi", "delivered_flow"]
    p_in, p_out, p_dem = (
        [pv["road_height"], pv["road_velocity"]],
        [pv[s] for s in names],
        [pv["demand"], pv["demand_next"]],
    )
    c_in, c_dem = [cv[s] for s in names], [cv["demand"], cv["demand_next"]]
    for k in range(n):
        plant.setReal(p_in, [road[k], (road[k + 1] - road[k]) / dt])
        if k % every == 0:
            o = plant.getReal(p_out)
            c_vals = [o[j] + v for j, v in enumerate(noise.next())] + o[len(sig) :]
            ctrl.setReal(c_in, c_vals)
            plant.setReal(p_dem, ctrl.getReal(c_dem))
            ctrl.doStep(k * dt, every * dt)
        plant.doStep(k * dt, dt)
    x = plant.getReal([pv[f"x{i}"] for i in range(1, 7)])
    m, mp = ref.metrics, pas.metrics
    print(
        f"{t_end:g} s at (1168, 89) on ISO D at 20 m/s, filter at the nominal car ({time.perf_counter() - t0:.1f} s):"
    )
    print(f"  final state of the FMUs equal to simulate's bit for bit: {x == list(ref.states[-1])}")
    print(
        f"  diverged: {ref.diverged}; Wk RMS {m.wk_rms / mp.wk_rms:.3f}x passive; max deflection "
        f"{m.max_deflection * 1e3:.1f} mm (passive {mp.max_deflection * 1e3:.1f}); max tire-load ratio "
        f"{m.max_tire_ratio:.3f} (passive {mp.max_tire_ratio:.3f})"
    )
    shutil.rmtree(tmp, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2_000_000, help="communication steps of the C host")
    ap.add_argument("--accuracy", action="store_true", help="only the co-simulation at h against simulate")
    ap.add_argument("--long", action="store_true", help="only the 60 s co-simulation at a vertex, off-model")
    args = ap.parse_args()
    if args.accuracy:
        accuracy()
        return
    if args.long:
        long_run()
        return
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
