"""Helpers for the FMU tests (test_fmu.py) and the example script.

Locates target/fmu/ConcreteMPS.fmu, and wraps fmpy's low-level FMU2Slave so a
test can capture the FMU's log messages and drive it step by step.
"""

import math
import os
import pathlib
from ctypes import byref

import fmpy
from fmpy import read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

# Coarse spacing and short times keep every test fast (the physics is not under test here).
COARSE_SPACING = 0.03


def fmu_path():
    """$CONCRETE_MPS_ROOT/target/fmu/ConcreteMPS.fmu, else relative to this file."""
    root = os.environ.get("CONCRETE_MPS_ROOT")
    if root:
        base = pathlib.Path(root)
    else:
        base = pathlib.Path(__file__).resolve().parents[2]
    return base / "target" / "fmu" / "ConcreteMPS.fmu"


class Slave:
    """One FMU instance through fmpy's FMU2Slave, with its log messages kept in `messages`."""

    def __init__(self, unzipdir, model_description, name="instance", guid=None):
        self.md = model_description
        self.vr = {v.name: v.valueReference for v in model_description.modelVariables}
        self.messages = []  # (status, text)
        self.fmu = FMU2Slave(
            guid=guid or model_description.guid,
            unzipDirectory=str(unzipdir),
            modelIdentifier=model_description.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self._callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks.logger = self._logger
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        # Native proxy: formats the printf-style message before it reaches Python.
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(byref(self._callbacks))
        self.fmu.instantiate(callbacks=self._callbacks)
        self.freed = False
        self.time = 0.0

    def _log(self, env, instance_name, status, category, message):
        self.messages.append((status, message.decode("utf-8", "replace")))

    def last_error(self):
        errors = [m for s, m in self.messages if s >= 3]
        return errors[-1] if errors else ""

    def init(self, start=0.0, **values):
        self.fmu.setupExperiment(startTime=start)
        self.fmu.enterInitializationMode()
        self.set(**values)
        self.fmu.exitInitializationMode()
        self.time = start

    def set(self, **values):
        for name, value in values.items():
            vr = [self.vr[name]]
            if isinstance(value, str):
                self.fmu.setString(vr, [value])
            elif isinstance(value, bool):
                self.fmu.setBoolean(vr, [value])
            else:
                self.fmu.setReal(vr, [float(value)])

    def step(self, h):
        self.fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
        self.time += h

    def advance(self, t_end, h):
        n = int(round((t_end - self.time) / h))
        for _ in range(n):
            self.step(h)

    def outputs(self):
        """Every output of the model description, as a tuple (compared bit for bit by the tests)."""
        by_type = {"Real": [], "Integer": [], "Boolean": []}
        for v in self.md.modelVariables:
            if v.causality == "output":
                by_type[v.type].append(v.valueReference)
        assert sum(map(len, by_type.values())) >= 12, by_type
        r = self.fmu.getReal(by_type["Real"])
        n = self.fmu.getInteger(by_type["Integer"])
        b = self.fmu.getBoolean(by_type["Boolean"])
        return tuple(r) + tuple(n) + tuple(b)

    def get(self, name):
        return self.fmu.getReal([self.vr[name]])[0]

    def free(self):
        """fmi2FreeInstance, once: fmpy's freeInstance also unloads the library, so a
        second call (a test that frees early, then the fixture) would call into
        unmapped code and crash the interpreter, not the FMU."""
        if not self.freed:
            self.freed = True
            self.fmu.freeInstance()


def integral_of_recorded_rate(result):
    """Integral of pour_rate over a simulate_fmu result. fmpy applies the inputs
    at t_k, steps to t_(k+1) and records there, so row k+1 holds the rate used
    over [t_k, t_(k+1)]."""
    t = result["time"]
    q = result["pour_rate"]
    return sum(q[k + 1] * (t[k + 1] - t[k]) for k in range(len(t) - 1))


def is_close_rel(a, b, rel):
    return math.isclose(a, b, rel_tol=rel)
