"""The drive's blocks as they exchange data on the wire, and the lock-step order.

Each block takes and returns exactly what its node publishes and subscribes (phase
quantities as float64 triples, speeds in rad/s, the estimator's rotor flux), so the
offline simulator (:mod:`imdrive_ros.sim`) and the ROS nodes call the same code with the
same inputs and produce the same floats.

Sample k closes like this (docs/design.md §7.1; one-sample controller delay):

1. plant: publishes the measured currents i_k (and the truth: theta_m, w_m, T_e, psi_r),
   having integrated [t_{k-1}, t_k) with the applied v_{k-1} and T_L,{k-1};
2. scenario: publishes w_m_ref,k and T_L,k;
3. estimator: ``correct(i_k)`` -> estimate k, then ``predict`` over [t_k, t_{k+1}) with
   the voltage stamped t_k (command v*_k by default; it already has it);
4. controller: from i_k, w_m_ref,k, the speed feedback (measured w_m,k, or w_m_hat,k when
   sensorless) and psi_r_hat,k, the command v*_{k+1} (stamped t_{k+1});
5. inverter: from v*_{k+1} and the measured i_k, the applied v_{k+1};
6. plant: integrates [t_k, t_{k+1}) with v_k and T_L,k.

With ``controller.delay = 0`` step 4 yields v*_k, step 5 v_k, and step 3's predict runs
after them. :data:`SAMPLE_ORDER` writes that order once: :func:`lockstep_sample` calls the
blocks in it, the fused loop of :mod:`.fused` runs the blocks' kernels in it. The signals recorded per sample are one table,
:data:`SIG` (:data:`COLUMNS`), filled by :func:`sample_row` in both paths.
"""

from __future__ import annotations

import operator
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ._kernels import jit
from .dsfoc import DSFOC, DSFOC_TELEMETRY
from .inverter import CurrentSensor, Inverter
from .machine import InductionMachine
from .observers import CurrentModelObserver, Estimate, Estimator, make_estimator
from .observers.base import ESTIMATE_OUT, estimate_vector
from .params import Params
from .scenario import PlantSpec
from .transforms import ab_to_abc, abc_to_ab

Phase3 = tuple[float, float, float]  # a phase triple (a, b, c) as on the wire
ZERO3: Phase3 = (0.0, 0.0, 0.0)


@dataclass(slots=True)
class PlantOutput:
    """What the plant publishes at t_k."""

    i_meas_abc: tuple[float, float, float]  # /motor/phase_currents
    theta_m: float  # /motor/joint_state position
    w_m: float  # /motor/joint_state velocity
    T_e: float  # /motor/joint_state effort
    psi_r_ab: complex  # /motor/rotor_flux x, y
    truth: np.ndarray | None = None  # the plant options' truth (machine.PLANT_TRUTH), None: off


class PlantBlock:
    """Machine + phase-current sensors; ``plant``: the scenario's plant options."""

    def __init__(
        self, params: Params, sensor: CurrentSensor | None = None, plant: PlantSpec | None = None
    ):
        self.T_s = params.drive.T_s
        self.machine = InductionMachine(
            params.motor, params.drive.plant_substeps, plant=plant, inverter=params.inverter
        )
        self.sensor = sensor or CurrentSensor()

    def output(self) -> PlantOutput:
        m = self.machine
        i_abc = ab_to_abc(m.i_s_ab)
        truth = m.truth() if m.has_truth else None
        return PlantOutput(self.sensor.measure(i_abc), m.theta_m, m.w_m, m.T_e, m.psi_r_ab, truth)

    def advance(self, v_abc: tuple[float, float, float], T_L: float) -> None:
        if self.machine.pwm:  # the switching inverter, from its command (§1.3)
            self.machine.step_abc(v_abc, T_L, self.T_s)
        else:
            self.machine.step(abc_to_ab(*v_abc), T_L, self.T_s)


class InverterBlock:
    """Voltage command -> applied phase voltages (dead-time sign from measured currents);
    over-current trip at ``inverter.trip_ratio * controller.I_max``. ``carrier``: the
    plant switches (scenario ``plant.pwm``, §1.3): the output is the command the legs
    switch from, after the injection and the limit, without the averaged dead time and
    device drop (the plant applies them, on its own current)."""

    def __init__(self, params: Params, carrier: bool = False):
        self.inverter = Inverter(
            params.inverter, params.drive.T_s, params.controller.I_max, ideal=carrier
        )

    @property
    def tripped(self) -> bool:
        return self.inverter.tripped

    @property
    def trip_message(self) -> str:
        return self.inverter.trip_message

    def step(self, v_ref_abc: Phase3, i_meas_abc: Phase3) -> Phase3:
        return self.inverter.step(v_ref_abc, i_meas_abc)


class EstimatorBlock:
    """Any estimator of the core behind the wire format."""

    def __init__(self, params: Params, estimator: Estimator | None = None):
        self.estimator = estimator or make_estimator(params)
        self.needs_speed = self.estimator.needs_speed

    def correct(self, i_meas_abc: Phase3, w_m_meas: float = float("nan")) -> Estimate:
        return self.estimator.correct(abc_to_ab(*i_meas_abc), w_m_meas)

    def predict(self, v_abc: Phase3) -> None:
        self.estimator.predict(abc_to_ab(*v_abc))

    def set_params(self, params: Params) -> None:
        """New estimator gains while running (states kept); only estimators with a
        ``set_params`` (the ASMO) can; ParameterError otherwise."""
        change = getattr(self.estimator, "set_params", None)
        if change is None:
            from .errors import ParameterError

            raise ParameterError(
                f"estimator.type = {params.estimator.type!r}: gains can change "
                "at run time only for the asmo (restart with a params file)"
            )
        change(params)


class ControllerBlock:
    """DSFOC on the wire: i_k, w_m_ref, speed feedback, psi_r_hat -> phase-voltage command.

    ``controller.flux_source = internal`` orients on the controller's own current-model
    observer driven by its speed feedback instead of the estimator's flux.
    """

    def __init__(self, params: Params):
        self.dsfoc = DSFOC(params)
        self.internal = (
            CurrentModelObserver(params) if params.controller.flux_source == "internal" else None
        )

    def step(
        self, i_meas_abc: Phase3, w_m_ref: float, w_m_fb: float, psi_r_hat_ab: complex
    ) -> Phase3:
        i_ab = abc_to_ab(*i_meas_abc)
        if self.internal is not None:
            psi_r_hat_ab = self.internal.correct(i_ab, w_m_fb).psi_r_ab
            self.internal.predict(0j)
        return self.dsfoc.step_abc(i_meas_abc, i_ab, w_m_ref, w_m_fb, psi_r_hat_ab)


@dataclass(slots=True)
class SampleIO:
    """Everything stamped t_k that crosses the wire in sample k."""

    plant: PlantOutput
    w_m_ref: float
    T_L: float
    estimate: Estimate
    v_ref_abc: tuple[float, float, float]  # /controller/voltage_command stamped t_k
    v_abc: tuple[float, float, float]  # /inverter/phase_voltages stamped t_k


class Drive:
    """The four blocks plus the voltages in flight between samples."""

    def __init__(
        self,
        params: Params,
        sensored: bool,
        sensor: CurrentSensor | None = None,
        plant: PlantSpec | None = None,
        blocks: Mapping[str, Params] | None = None,
    ):
        """``plant``: the scenario's plant options (:class:`.scenario.PlantSpec`);
        ``blocks``: the parameters of a block by its node's name (``plant``, ``inverter``,
        ``controller``, ``estimator``; :func:`~.params.load_node_params`) where they differ
        from ``params`` (docs/design.md §7.3)."""
        b = blocks or {}
        self.params = params
        self.sensored = sensored
        self.delay = b.get("controller", params).controller.delay
        est = b.get("estimator", params)
        self.use_applied = est.estimator.voltage_source == "applied"
        self.plant = PlantBlock(b.get("plant", params), sensor, plant)
        self.inverter = InverterBlock(b.get("inverter", params), carrier=self.plant.machine.pwm)
        self.estimator = EstimatorBlock(est)
        self.controller = ControllerBlock(b.get("controller", params))
        if self.estimator.needs_speed and not sensored:
            raise ValueError(
                f"estimator.type = {est.estimator.type!r} needs the measured "
                "speed: it cannot run a sensorless drive"
            )
        # Voltages stamped t_0: the zero command, and the inverter's answer to it.
        self.v_ref_next = ZERO3
        self.v_next = self.inverter.step(ZERO3, ZERO3)


# What the offline simulator records per sample (sim.SimResult.signals), in column order:
# the wire signals of SampleIO (plant output, scenario, command and applied voltages, the
# estimate), then the controller's telemetry (not on the wire). :func:`sample_row` fills it.
class Signals(NamedTuple):
    i_a: int = 0
    i_b: int = 1
    i_c: int = 2
    theta_m: int = 3
    w_m: int = 4
    T_e: int = 5
    psi_r_a: int = 6
    psi_r_b: int = 7
    w_m_ref: int = 8
    T_L: int = 9
    v_ref_a: int = 10
    v_ref_b: int = 11
    v_ref_c: int = 12
    v_a: int = 13
    v_b: int = 14
    v_c: int = 15
    w_m_hat: int = 16
    theta_m_hat: int = 17
    T_e_hat: int = 18
    psi_r_hat_a: int = 19
    psi_r_hat_b: int = 20
    i_s_hat_a: int = 21
    i_s_hat_b: int = 22
    psi_s_hat_a: int = 23
    psi_s_hat_b: int = 24
    R_r_hat: int = 25
    i_r_hat_a: int = 26
    i_r_hat_b: int = 27
    psi_s_abs: int = 28
    psi_s_ref: int = 29
    T_ref: int = 30
    i_d_ref: int = 31
    i_q_ref: int = 32
    i_d: int = 33
    i_q: int = 34
    w_e_hat: int = 35


SIG = Signals()


COLUMNS: tuple[str, ...] = SIG._fields


def sample_row_py(r, y, w_m_ref, T_L, v_ref, v, o, tele):
    """The recorded row of a sample into ``r`` (layout :data:`SIG`; a list or an array
    row): ``y`` the plant output (i_a, i_b, i_c measured, theta_m, w_m, T_e, psi_r alpha,
    beta), the scenario's w_m_ref and T_L, the command ``v_ref`` and applied ``v`` (abc),
    the estimate vector ``o`` (layout :data:`.observers.base.ESTIMATE_OUT`, what
    :class:`~.observers.base.Estimate` is made of) and the controller's telemetry ``tele``
    (layout :data:`.dsfoc.DSFOC_TELEMETRY`)."""
    r[SIG.i_a] = y[0]
    r[SIG.i_b] = y[1]
    r[SIG.i_c] = y[2]
    r[SIG.theta_m] = y[3]
    r[SIG.w_m] = y[4]
    r[SIG.T_e] = y[5]
    r[SIG.psi_r_a] = y[6]
    r[SIG.psi_r_b] = y[7]
    r[SIG.w_m_ref] = w_m_ref
    r[SIG.T_L] = T_L
    r[SIG.v_ref_a] = v_ref[0]
    r[SIG.v_ref_b] = v_ref[1]
    r[SIG.v_ref_c] = v_ref[2]
    r[SIG.v_a] = v[0]
    r[SIG.v_b] = v[1]
    r[SIG.v_c] = v[2]
    r[SIG.w_m_hat] = o[ESTIMATE_OUT.w_m]
    r[SIG.theta_m_hat] = o[ESTIMATE_OUT.theta_m]
    r[SIG.T_e_hat] = o[ESTIMATE_OUT.T_e]
    r[SIG.psi_r_hat_a] = o[ESTIMATE_OUT.psi_re]
    r[SIG.psi_r_hat_b] = o[ESTIMATE_OUT.psi_im]
    r[SIG.i_s_hat_a] = o[ESTIMATE_OUT.ih_re]
    r[SIG.i_s_hat_b] = o[ESTIMATE_OUT.ih_im]
    r[SIG.psi_s_hat_a] = o[ESTIMATE_OUT.ps_re]
    r[SIG.psi_s_hat_b] = o[ESTIMATE_OUT.ps_im]
    r[SIG.R_r_hat] = o[ESTIMATE_OUT.R_r]
    r[SIG.i_r_hat_a] = o[ESTIMATE_OUT.ir_re]
    r[SIG.i_r_hat_b] = o[ESTIMATE_OUT.ir_im]
    r[SIG.psi_s_abs] = tele[DSFOC_TELEMETRY.psi_s_abs]
    r[SIG.psi_s_ref] = tele[DSFOC_TELEMETRY.psi_s_ref]
    r[SIG.T_ref] = tele[DSFOC_TELEMETRY.T_ref]
    r[SIG.i_d_ref] = tele[DSFOC_TELEMETRY.i_d_ref]
    r[SIG.i_q_ref] = tele[DSFOC_TELEMETRY.i_q_ref]
    r[SIG.i_d] = tele[DSFOC_TELEMETRY.i_d]
    r[SIG.i_q] = tele[DSFOC_TELEMETRY.i_q]
    r[SIG.w_e_hat] = tele[DSFOC_TELEMETRY.w_e]


sample_row = jit(sample_row_py, inline=True)


def _gather() -> operator.itemgetter:
    """Where each column of :func:`sample_row` comes from, as positions in the flat list
    of its inputs (y, w_m_ref, T_L, v_ref, v, the ESTIMATE_OUT vector, the DSFOC_TELEMETRY vector): found by
    running it once on those positions, so the stepwise row is one C-level gather in the
    order the table defines (CPython writes the row by name at 2x the cost, measured)."""
    sizes = (8, 1, 1, 3, 3, len(ESTIMATE_OUT), len(DSFOC_TELEMETRY))
    parts, at = [], 0
    for size in sizes:
        parts.append(list(range(at, at + size)))
        at += size
    y, (w,), (T,), v_ref, v, o, tele = parts
    r: list[int | None] = [None] * len(SIG)
    sample_row_py(r, y, w, T, v_ref, v, o, tele)
    assert None not in r, "sample_row fills every column"
    return operator.itemgetter(*r)


_GATHER = _gather()


def stepwise_row(io: SampleIO, tele: np.ndarray) -> tuple[float, ...]:
    """The recorded row (:data:`SIG`, as :func:`sample_row` fills it) of a stepwise
    sample: what crossed the wire, and the controller's telemetry ``tele``
    (:attr:`.dsfoc.DSFOC.telemetry`)."""
    p, e = io.plant, io.estimate
    psi = p.psi_r_ab
    return _GATHER(
        [
            *p.i_meas_abc,
            p.theta_m,
            p.w_m,
            p.T_e,
            psi.real,
            psi.imag,
            io.w_m_ref,
            io.T_L,
            *io.v_ref_abc,
            *io.v_abc,
            *estimate_vector(e),
            *tele.tolist(),
        ]
    )


# The steps of a drive sample (the module docstring's 1, 3-6; the scenario's references,
# step 2, are the caller's inputs), and their order by ``controller.delay`` (0, 1): the one
# definition of a sample's order. :func:`lockstep_sample` calls the blocks in it, the
# fused loop (:func:`.fused.drive_loop`) runs their kernels in it.
class SampleStep(NamedTuple):
    output: int = 0  # the plant's output and its sensor: i_k (and the truth)
    correct: int = 1  # the estimator's correct(i_k): the estimate of sample k
    predict: int = 2  # the estimator's predict over [t_k, t_{k+1}) with the voltage of t_k
    control: int = 3  # the controller: the command stamped t_{k+delay}
    invert: int = 4  # the inverter: the applied voltage stamped t_{k+delay}
    advance: int = 5  # the plant: [t_k, t_{k+1}) with v_k and T_L,k


STEP = SampleStep()
SAMPLE_ORDER: tuple[tuple[int, ...], tuple[int, ...]] = (
    # delay 0: the voltage of t_k is computed in this sample, so predict follows it
    (STEP.output, STEP.correct, STEP.control, STEP.invert, STEP.predict, STEP.advance),
    # delay 1: the voltage of t_k is in flight from the last sample; predict comes first
    (STEP.output, STEP.correct, STEP.predict, STEP.control, STEP.invert, STEP.advance),
)
_OUTPUT, _CORRECT, _PREDICT, _CONTROL, _INVERT, _ADVANCE = STEP
_NAN = float("nan")


def lockstep_sample(drive: Drive, w_m_ref: float, T_L: float) -> SampleIO:
    """Run sample k of the drive in the contract order, :data:`SAMPLE_ORDER` (see module
    docstring). With ``controller.delay`` the voltages stamped t_k are the ones in flight
    (``drive.v_ref_next``, ``drive.v_next``) and the controller and inverter compute those
    of t_{k+1}; without, they compute those of t_k."""
    delay = bool(drive.delay)
    v_ref, v = (drive.v_ref_next, drive.v_next) if delay else (ZERO3, ZERO3)
    out: PlantOutput
    est: Estimate
    w_fb, cmd = _NAN, ZERO3
    for step in SAMPLE_ORDER[delay]:
        if step == _OUTPUT:
            out = drive.plant.output()
        elif step == _CORRECT:
            est = drive.estimator.correct(out.i_meas_abc, out.w_m if drive.sensored else _NAN)
            w_fb = out.w_m if drive.sensored else est.w_m
        elif step == _PREDICT:
            drive.estimator.predict(v if drive.use_applied else v_ref)
        elif step == _CONTROL:
            cmd = drive.controller.step(out.i_meas_abc, w_m_ref, w_fb, est.psi_r_ab)
            if delay:
                drive.v_ref_next = cmd
            else:
                v_ref = cmd
        elif step == _INVERT:
            applied = drive.inverter.step(cmd, out.i_meas_abc)
            if delay:
                drive.v_next = applied
            else:
                v = applied
        else:
            drive.plant.advance(v, T_L)
    return SampleIO(out, w_m_ref, T_L, est, v_ref, v)
