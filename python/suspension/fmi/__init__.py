"""The controller and the plant for other tools: FMI 2.0 co-simulation FMUs and a C library (docs/fmi.md).

* :func:`export_controller` writes ``controller.fmu``: the observer-based master of a design or
  a :class:`~suspension.rig.RigController` (rust/estimator.rs), at its sample rate;
* :func:`export_plant` writes ``plant.fmu``: the quarter car with the hydraulic actuator and,
  optionally, the adaptive slave at the actuator (rust/plant.rs);
* :func:`export_library` copies the C library ``libsuspension.so`` and its header
  ``suspension.h`` (rust/capi.rs): the same binary, without Python.

The binary is built with the wheel (build.rs); exporting needs no Rust toolchain.
"""

from __future__ import annotations

from .export import BINARY, export_controller, export_library, export_plant, header_path, library_path

__all__ = ["export_controller", "export_plant", "export_library", "library_path", "header_path", "BINARY"]
