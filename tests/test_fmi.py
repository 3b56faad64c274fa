"""The FMUs and the C library against FMPy, an FMI importer no one here wrote (docs/fmi.md).

References: ``simulate`` of the same plant, controller and road, bit for bit (the co-simulation
takes the core's step sequence: the plant stepped at dt with the road's slope of each step, the
controller at every N-th step with the noise the core draws), and FMPy's own validation.
"""

from __future__ import annotations

import ctypes
import dataclasses
import json
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.validation import validate_fmu

from suspension import HydraulicActuator, MasterSlave, QuarterCar, _core, roads, simulate
from suspension.controllers import ValveCommand
from suspension.fmi import export_controller, export_library, export_plant, library_path
from suspension.rig import RigController, sensor_noise
from suspension.sensors import Sensors
from suspension.synthesis import comfort_design

DT = 1e-4
DESIGN = comfort_design()


class Opened:
    """An FMU instantiated through FMPy, with its log collected."""

    def __init__(self, path: Path, tmp: Path, name: str = "x") -> None:
        self.md = fmpy.read_model_description(str(path))
        self.dir = fmpy.extract(str(path), unzipdir=str(tmp / f"unzip-{path.stem}-{name}"))
        self.log: list[tuple[int, str]] = []

        def logger(env, inst, status, cat, msg):
            self.log.append((status, msg.decode()))

        self._logger = fmi2CallbackLoggerTYPE(logger)
        cb = fmi2CallbackFunctions()
        cb.logger = self._logger
        self.cb = cb
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )

    def start(self, **params: float) -> Opened:
        self.fmu.instantiate(callbacks=self.cb)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        if params:
            self.set(**params)
        self.fmu.exitInitializationMode()
        return self

    def set(self, **values: float) -> None:
        self.fmu.setReal([self.vr[k] for k in values], list(values.values()))

    def get(self, *names: str) -> list[float]:
        return self.fmu.getReal([self.vr[k] for k in names])


@pytest.fixture(scope="module")
def road() -> np.ndarray:
    return _core.iso8608_profile("C", 20.0, DT, 20001, 7)


def _rig(noise_free: bool) -> RigController:
    rig = RigController.from_design(DESIGN, Sensors())
    return dataclasses.replace(rig, sensors=Sensors(noise=[0.0] * 4)) if noise_free else rig


def test_fmpy_validates_both_fmus_without_a_problem(tmp_path):
    c = export_controller(DESIGN, tmp_path / "controller.fmu")
    p = export_plant(tmp_path / "plant.fmu")
    v = export_plant(tmp_path / "valve.fmu", drive="valve")
    for f in (c, p, v):
        assert validate_fmu(str(f)) == [], f
    with zipfile.ZipFile(c) as z:
        names = set(z.namelist())
        md = z.read("modelDescription.xml").decode()
    assert {"binaries/linux64/suspension_controller.so", "resources/rig.json", "resources/fmu.json"} <= names
    assert "gamma" in md and "certified" in md.lower()


def test_the_binary_does_not_need_python(tmp_path):
    lib = library_path()
    undefined = subprocess.run(["nm", "-D", "--undefined-only", str(lib)], capture_output=True, text=True, check=True)
    assert not [s for s in undefined.stdout.split() if s.startswith("Py") or s.startswith("_Py")]
    needed = subprocess.run(["readelf", "-d", str(lib)], capture_output=True, text=True, check=True).stdout
    assert "libpython" not in needed


def test_fmpy_simulate_fmu_runs_each(tmp_path):
    c = export_controller(DESIGN, tmp_path / "controller.fmu")
    p = export_plant(tmp_path / "plant.fmu", drive="valve")
    rc = fmpy.simulate_fmu(str(c), stop_time=0.05, step_size=1e-3, output_interval=1e-3)
    assert np.isfinite(rc["demand"]).all() and rc["time"][-1] == pytest.approx(0.05)
    t = np.arange(0, 0.1 + DT / 2, DT)
    inp = np.array([(ti, 1e-4 * np.sin(60 * ti)) for ti in t], dtype=[("time", float), ("valve_command", float)])
    rp = fmpy.simulate_fmu(str(p), stop_time=0.1, step_size=DT, output_interval=DT, input=inp)
    # a valve command of 0.1 mm moves the actuator: the body lifts
    assert np.isfinite(rp["x1"]).all() and np.abs(rp["force"]).max() > 10.0


def test_plant_fmu_with_a_recorded_valve_command_is_simulate_bit_for_bit(tmp_path, road):
    n = 5000
    cmd = 2e-4 * np.sin(np.arange(n) * DT * 40.0)
    ref = simulate(controller=ValveCommand(cmd), road=roads.profile(road[: n + 1], DT), t_end=n * DT, dt=DT)
    f = Opened(export_plant(tmp_path / "plant.fmu", drive="valve"), tmp_path).start()
    xs = ["x1", "x2", "x3", "x4", "x5", "x6"]
    for k in range(n):
        f.set(road_height=road[k], road_velocity=(road[k + 1] - road[k]) / DT, valve_command=cmd[k])
        if k % 1000 == 0:
            assert f.get(*xs) == list(ref.states[k]), k
        f.fmu.doStep(k * DT, DT)
    assert f.get(*xs) == list(ref.states[n])


@pytest.mark.parametrize("noise_free", [True, False])
def test_cosimulation_of_the_two_fmus_is_simulate_with_sensors_bit_for_bit(tmp_path, road, noise_free):
    """plant.fmu (the slave inside) and controller.fmu on a recorded ISO C road at 20 m/s reproduce
    simulate(sensors=...) of the same design: every state, every master output."""
    n, every = 20000, 10
    rig = _rig(noise_free)
    slave = MasterSlave(DESIGN)
    ref = simulate(
        controller=slave, road=roads.profile(road[: n + 1], DT), t_end=n * DT, dt=DT, delay=DESIGN.delay, sensors=rig
    )
    plant = Opened(export_plant(tmp_path / "plant.fmu", slave=slave), tmp_path).start()
    ctrl = Opened(export_controller(rig, tmp_path / "controller.fmu"), tmp_path).start()
    noise = sensor_noise(rig.sensors, 0, 0)
    signals = list(rig.sensors.signals)
    u = []
    for k in range(n):
        plant.set(road_height=road[k], road_velocity=(road[k + 1] - road[k]) / DT)
        if k % every == 0:
            y = plant.get(*signals)
            lo, hi, vbar = plant.get("flow_lo", "flow_hi", "delivered_flow")
            nz = noise.next()
            ctrl.set(**{s: y[j] + nz[j] for j, s in enumerate(signals)}, flow_lo=lo, flow_hi=hi, delivered_flow=vbar)
            d, dn, um = ctrl.get("demand", "demand_next", "u_master")
            u.append(um)
            plant.set(demand=d, demand_next=dn)
            ctrl.fmu.doStep(k * DT, every * DT)
        plant.fmu.doStep(k * DT, DT)
    assert np.array_equal(np.array(u), ref.u_master[: n // every])  # the run also samples at t = n dt
    assert plant.get("x1", "x2", "x3", "x4", "x5", "x6") == list(ref.states[n])
    assert abs(ref.states[:, 0]).max() > 1e-3  # the road moved the car


def test_the_c_library_replays_a_python_run(tmp_path, road):
    """A C program links libsuspension.so, loads the rig controller file and replays its samples."""
    lib, hdr = export_library(tmp_path / "lib")
    rig = _rig(False)
    (tmp_path / "rig.json").write_text(rig.to_json())
    ys = np.random.default_rng(3).normal(size=(500, 4)) * np.array([1e-3, 0.5, 5.0, 2e4])
    np.savetxt(tmp_path / "y.txt", ys, fmt="%.17g")
    src = Path(__file__).parent / "c" / "replay.c"
    exe = tmp_path / "replay"
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "a C compiler (cc) is needed by this test"
    subprocess.run(
        [
            cc,
            "-O2",
            "-std=c99",
            "-I",
            str(hdr.parent),
            str(src),
            "-L",
            str(lib.parent),
            "-lsuspension",
            f"-Wl,-rpath,{lib.parent}",
            "-o",
            str(exe),
        ],
        check=True,
    )
    out = subprocess.run(
        [str(exe), str(tmp_path / "rig.json"), str(tmp_path / "y.txt")], capture_output=True, text=True, check=True
    ).stdout.split()
    want = [rig.step(y) for y in ys]
    assert [float(v) for v in out] == want


def _clib() -> ctypes.CDLL:
    lib = ctypes.CDLL(str(library_path()))
    lib.susp_last_error.restype = ctypes.c_char_p
    return lib


def test_bad_input_through_the_c_abi_is_an_error_with_a_message(tmp_path):
    lib = _clib()
    rig = _rig(False)
    text = rig.to_json().encode()
    h = ctypes.c_void_p()
    assert lib.susp_rig_from_json(text, len(text), ctypes.byref(h)) == 0
    y = (ctypes.c_double * 3)(0.0, 0.0, 0.0)
    u = ctypes.c_double()
    assert lib.susp_rig_step(h, y, 3, None, None, ctypes.byref(u)) == -1
    assert "must have 4" in lib.susp_last_error().decode()
    y4 = (ctypes.c_double * 4)(0.0, float("nan"), 0.0, 0.0)
    assert lib.susp_rig_step(h, y4, 4, None, None, ctypes.byref(u)) == -1
    assert "y[1]" in lib.susp_last_error().decode()
    assert lib.susp_rig_step(None, y4, 4, None, None, ctypes.byref(u)) == -1
    assert "null" in lib.susp_last_error().decode()
    assert lib.susp_rig_step(h, None, 4, None, None, ctypes.byref(u)) == -1
    lib.susp_rig_free(h)
    lib.susp_rig_free(None)
    assert lib.susp_panic_probe() == -1  # a panic inside an entry point is caught, not unwound into C
    assert "internal error" in lib.susp_last_error().decode()
    tampered = text.replace(b'"rate": 1000.0', b'"rate": 999.0', 1)
    assert tampered != text
    assert lib.susp_rig_from_json(tampered, len(tampered), ctypes.byref(h)) == -1
    assert "changed after it was written" in lib.susp_last_error().decode()
    assert lib.susp_rig_from_json(b"{", 1, ctypes.byref(h)) == -1
    assert lib.susp_rig_from_json(None, 0, ctypes.byref(h)) == -1


def test_bad_input_through_the_fmu_is_an_error_status_with_a_logged_reason(tmp_path):
    path = export_controller(_rig(False), tmp_path / "controller.fmu")
    f = Opened(path, tmp_path, "order")
    f.fmu.instantiate(callbacks=f.cb)
    with pytest.raises(FMICallException, match="fmi2DoStep"):
        f.fmu.doStep(0.0, 1e-3)  # before the initialization
    assert any("not allowed in state Instantiated" in m for _, m in f.log)
    f.fmu.setupExperiment(startTime=0.0)
    f.fmu.enterInitializationMode()
    f.fmu.exitInitializationMode()
    with pytest.raises(FMICallException):
        f.set(deflection=float("nan"))
    assert any("must be finite" in m for _, m in f.log)
    with pytest.raises(FMICallException):
        f.fmu.doStep(0.0, 1.5e-3)  # not a multiple of the 1 ms sample period
    assert any("not a whole multiple" in m for _, m in f.log)
    f.fmu.reset()  # out of the Error state
    f.fmu.freeInstance()
    # the raw ABI with null pointers: error statuses, no crash
    dll = ctypes.CDLL(str(Path(f.dir) / "binaries" / "linux64" / "suspension_controller.so"))
    dll.fmi2DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    assert dll.fmi2DoStep(None, 0.0, 1e-3, 1) == 3
    dll.fmi2Instantiate.restype = ctypes.c_void_p
    assert dll.fmi2Instantiate(None, 1, None, None, None, 0, 0) is None


def test_a_tampered_design_is_refused_at_instantiation(tmp_path):
    path = export_controller(_rig(False), tmp_path / "controller.fmu")
    bad = tmp_path / "tampered.fmu"
    with zipfile.ZipFile(path) as zi, zipfile.ZipFile(bad, "w") as zo:
        for item in zi.infolist():
            data = zi.read(item)
            if item.filename == "resources/rig.json":
                env = json.loads(data)
                env["rig"]["K"][0] *= 1.01
                data = json.dumps(env).encode()
            zo.writestr(item, data)
    f = Opened(bad, tmp_path, "tampered")
    with pytest.raises(Exception, match="instantiate"):
        f.fmu.instantiate(callbacks=f.cb)
    assert any("changed after it was written" in m for _, m in f.log), f.log


def test_plant_parameters_are_set_through_the_fmu(tmp_path):
    """A heavier body set as a parameter is the plant of that car (simulate of QuarterCar(ms=1168))."""
    car = QuarterCar(ms=1168.0)
    n = 3000
    cmd = np.full(n, 1e-4)
    ref = simulate(car, HydraulicActuator(), ValveCommand(cmd), roads.flat(), t_end=n * DT, dt=DT)
    f = Opened(export_plant(tmp_path / "plant.fmu", drive="valve"), tmp_path).start(ms=1168.0)
    f.set(valve_command=1e-4)
    f.fmu.doStep(0.0, n * DT)
    assert f.get("x1", "x3", "x5") == [ref.states[n][0], ref.states[n][2], ref.states[n][4]]
    with pytest.raises(FMICallException):
        f.set(ms=900.0)  # a fixed parameter after the initialization
    assert any("fixed parameter" in m for _, m in f.log)


def test_cli_exports_and_refuses_bad_input(tmp_path, capsys):
    from suspension.cli import main

    assert main(["export", "plant", "--out", str(tmp_path / "p.fmu"), "--quiet"]) == 0
    assert validate_fmu(str(tmp_path / "p.fmu")) == []
    rig = _rig(False)
    rig.save(tmp_path / "rig.json")
    assert main(["export", "controller", "--rig", str(tmp_path / "rig.json"), "--out", str(tmp_path / "c.fmu")]) == 0
    assert main(["export", "library", "--out", str(tmp_path / "lib")]) == 0
    assert main(["export", "controller", "--slave", "--out", str(tmp_path / "cs.fmu"), "--quiet"]) == 0
    assert validate_fmu(str(tmp_path / "cs.fmu")) == []
    assert (tmp_path / "lib" / "libsuspension.so").is_file() and (tmp_path / "lib" / "suspension.h").is_file()
    capsys.readouterr()
    assert (
        main(
            [
                "export",
                "controller",
                "--rig",
                str(tmp_path / "rig.json"),
                "--sensors",
                "deflection",
                "--out",
                str(tmp_path / "x.fmu"),
            ]
        )
        == 2
    )
    assert "--rig" in capsys.readouterr().err
    assert main(["export", "plant", "--out", str(tmp_path / "p.txt")]) == 2
    assert ".fmu" in capsys.readouterr().err
    assert main(["export", "plant", "--period", "0.00015", "--out", str(tmp_path / "q.fmu")]) == 2
    assert "period" in capsys.readouterr().err
    assert not (tmp_path / "q.fmu").exists()


class _Inputs(ctypes.Structure):
    _fields_ = [
        (n, ctypes.c_double) for n in ("road_height", "road_velocity", "valve_command", "demand", "demand_next")
    ]


class _Outputs(ctypes.Structure):
    _fields_ = [("x", ctypes.c_double * 6)] + [
        (n, ctypes.c_double)
        for n in (
            "body_acc",
            "wheel_acc",
            "tire_load_ratio",
            "load_pressure",
            "force",
            "valve_input",
            "tau_hat",
            "flow_lo",
            "flow_hi",
            "delivered_flow",
        )
    ]


def test_the_c_library_plant_is_simulate_bit_for_bit(tmp_path, road):
    """susp_plant_* on the plant file of plant.fmu, stepped at dt: simulate(ValveCommand) bit for bit."""
    with zipfile.ZipFile(export_plant(tmp_path / "valve.fmu", drive="valve")) as z:
        text = z.read("resources/plant.json")
    n = 2000
    cmd = 1e-4 * np.cos(np.arange(n) * DT * 25.0)
    ref = simulate(controller=ValveCommand(cmd), road=roads.profile(road[: n + 1], DT), t_end=n * DT, dt=DT)
    lib = _clib()
    lib.susp_plant_dt.restype = ctypes.c_double
    p = ctypes.c_void_p()
    assert lib.susp_plant_from_json(text, len(text), ctypes.byref(p)) == 0, lib.susp_last_error()
    assert lib.susp_plant_dt(p) == DT
    out = _Outputs()
    for k in range(n):
        inp = _Inputs(road[k], (road[k + 1] - road[k]) / DT, cmd[k], 0.0, 0.0)
        assert lib.susp_plant_set_inputs(p, ctypes.byref(inp)) == 0
        assert lib.susp_plant_advance(p, ctypes.c_uint64(1)) == 0
    assert lib.susp_plant_outputs(p, ctypes.byref(out)) == 0
    assert list(out.x) == list(ref.states[n])
    bad = _Inputs(0.0, float("inf"), 0.0, 0.0, 0.0)
    assert lib.susp_plant_set_inputs(p, ctypes.byref(bad)) == -1
    assert "road_velocity" in lib.susp_last_error().decode()
    assert lib.susp_plant_set_inputs(p, None) == -1
    lib.susp_plant_free(p)


def test_controller_fmu_with_the_slave_inside_drives_a_valve_plant_like_simulate(tmp_path, road):
    """controller.fmu with the slave inside (at dt) and plant.fmu driven by its valve command reproduce
    simulate(sensors=...) to rounding: the slave reads P_L (x5 = eta P_L is formed again) and the plant
    forms u - x6 from the command, each one rounding away from the core's loop (docs/fmi.md sec. 4)."""
    n, every = 20000, 10
    rig = _rig(False)
    slave = MasterSlave(DESIGN)
    ref = simulate(
        controller=slave, road=roads.profile(road[: n + 1], DT), t_end=n * DT, dt=DT, delay=DESIGN.delay, sensors=rig
    )
    plant = Opened(export_plant(tmp_path / "valve.fmu", drive="valve"), tmp_path).start()
    ctrl = Opened(export_controller(rig, tmp_path / "controller.fmu", slave=slave), tmp_path).start()
    assert ctrl.md.defaultExperiment.stepSize == str(DT) or float(ctrl.md.defaultExperiment.stepSize) == DT
    noise = sensor_noise(rig.sensors, 0, 0)
    signals = list(rig.sensors.signals)
    x1 = np.empty(n + 1)
    for k in range(n):
        plant.set(road_height=road[k], road_velocity=(road[k + 1] - road[k]) / DT)
        y = plant.get(*signals, "spool", "pressure", "piston_velocity")
        if k % every == 0:
            nz = noise.next()
            ctrl.set(**{s: y[j] + nz[j] for j, s in enumerate(signals)})
        ctrl.set(slave_spool=y[-3], slave_pressure=y[-2], slave_piston_velocity=y[-1])
        (u,) = ctrl.get("valve_command")
        plant.set(valve_command=u)
        x1[k] = y[0]
        ctrl.fmu.doStep(k * DT, DT)
        plant.fmu.doStep(k * DT, DT)
    x1[n] = plant.get("x1")[0]
    scale = np.abs(ref.states[:, 0]).max()
    assert np.abs(x1 - ref.states[:, 0]).max() <= 1e-10 * scale  # 7e-15 seen (2026-12-25)
    with pytest.raises(FMICallException):
        ctrl.fmu.doStep(n * DT, 1.5 * DT)  # not a whole number of the slave's dt
    assert any("slave's step dt" in m for _, m in ctrl.log)
