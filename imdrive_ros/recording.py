"""Write a simulated run as a rosbag2 MCAP bag per docs/design.md §7.4.

Every lock-step topic gets one message per sample, stamped (header and log time)
t_k = k·round(T_s·1e9) ns, written in the order of the lock-step contract; the telemetry
topics (``topics.TELEMETRY``) every ``telemetry_every``-th sample, as the nodes publish them
with ``telemetry.every``. The estimator's
health goes out only when it changes (it is not a lock-step input of any block).

The whole run is packed at once (``BagWriter.write_samples``: numpy over the fixed CDR
layouts of ``wire``), with the same bytes per message as the per-message packers the
nodes use (tested); magnitudes are ``math.hypot`` as in the nodes.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable

import numpy as np

from . import topics as T
from .bag import BagWriter
from .results import SimResult
from .wire import (
    JOINT,
    LOAD_FRAME,
    health_message,
    joint_state_layout,
    joint_velocity_layout,
    vector3_stamped_layout,
    wrench_stamped_layout,
)

# the order of the topics in the bag (channel ids) and of the messages of a sample;
# the health message, when there is one, goes before the voltage command
TOPICS = (
    T.PHASE_CURRENTS,
    T.MOTOR_JOINT_STATE,
    T.MOTOR_ROTOR_FLUX,
    T.SPEED_REFERENCE,
    T.LOAD_TORQUE,
    T.EST_JOINT_STATE,
    T.EST_ROTOR_FLUX,
    T.EST_ROTOR_RESISTANCE,
    T.EST_STATOR_CURRENT,
    T.EST_STATOR_FLUX,
    T.EST_ROTOR_CURRENT,
    T.EST_HEALTH,
    T.VOLTAGE_COMMAND,
    T.PHASE_VOLTAGES,
)


def _hypot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """CPython's ``math.hypot`` elementwise (numpy's may differ in the last bit)."""
    return np.fromiter(map(math.hypot, a.tolist(), b.tolist()), np.float64, len(a))


def write_sim_bag(
    result: SimResult,
    path: str | os.PathLike[str],
    progress: Callable[[int, int], None] | None = None,
    telemetry_every: int = 1,
) -> dict[str, int]:
    """Write ``result`` to a new bag folder ``path``; returns the per-topic message counts.

    ``telemetry_every`` N: the topics of ``topics.TELEMETRY`` only at samples k = 0, N, 2N,
    ... (what the nodes publish with ``telemetry.every`` = N); written after the others
    (each topic's messages in stamp order)."""
    if not (isinstance(telemetry_every, int) and telemetry_every >= 1):
        raise ValueError(f"telemetry_every = {telemetry_every!r}: must be an integer >= 1")
    s = result.signals
    n = result.n
    abc, ab = vector3_stamped_layout(T.FRAME_ABC), vector3_stamped_layout(T.FRAME_AB)

    def xyz(x, y, z=None):
        return {"x": s[x], "y": s[y], "z": s[z] if z else _hypot(s[x], s[y])}

    zero = np.zeros(n)
    columns = [
        (T.PHASE_CURRENTS, abc, xyz("i_a", "i_b", "i_c")),
        (
            T.MOTOR_JOINT_STATE,
            joint_state_layout(JOINT),
            {"position": s["theta_m"], "velocity": s["w_m"], "effort": s["T_e"]},
        ),
        (T.MOTOR_ROTOR_FLUX, ab, xyz("psi_r_a", "psi_r_b")),
        (T.SPEED_REFERENCE, joint_velocity_layout(JOINT), {"velocity": s["w_m_ref"]}),
        (
            T.LOAD_TORQUE,
            wrench_stamped_layout(LOAD_FRAME),
            {k: zero for k in ("force_x", "force_y", "force_z", "torque_x", "torque_y")}
            | {"torque_z": s["T_L"]},
        ),
        (
            T.EST_JOINT_STATE,
            joint_state_layout(JOINT),
            {"position": s["theta_m_hat"], "velocity": s["w_m_hat"], "effort": s["T_e_hat"]},
        ),
        (T.EST_ROTOR_FLUX, ab, xyz("psi_r_hat_a", "psi_r_hat_b")),
        (
            T.EST_ROTOR_RESISTANCE,
            vector3_stamped_layout(""),
            {"x": s["R_r_hat"], "y": zero, "z": zero},
        ),
        (T.EST_STATOR_CURRENT, ab, xyz("i_s_hat_a", "i_s_hat_b")),
        (T.EST_STATOR_FLUX, ab, xyz("psi_s_hat_a", "psi_s_hat_b")),
        (T.EST_ROTOR_CURRENT, ab, xyz("i_r_hat_a", "i_r_hat_b")),
        (T.VOLTAGE_COMMAND, abc, xyz("v_ref_a", "v_ref_b", "v_ref_c")),
        (T.PHASE_VOLTAGES, abc, xyz("v_a", "v_b", "v_c")),
    ]
    truth = [(t, f, xyz) for t, (_, xyz, f) in T.TRUTH.items() if xyz[0] in s]  # options on
    switched: list = []  # its period starts at the stamp: the last sample has none (NaN)
    for topic, frame, (x, y, z) in truth:
        c = (topic, vector3_stamped_layout(frame), {"x": s[x], "y": s[y], "z": s[z] if z else zero})
        (switched if topic == T.SWITCHED else columns).append(c)
    every = telemetry_every
    tele = [c for c in columns if every > 1 and c[0] in T.TELEMETRY]
    columns = [c for c in columns if not (every > 1 and c[0] in T.TELEMETRY)]
    t_ns = result.t_ns
    health_at = [c[0] for c in columns].index(T.VOLTAGE_COMMAND)
    extra = [
        (k, health_at, T.EST_HEALTH, health_message(int(t_ns[k]), gate, reason))
        for k, gate, reason in result.health
        if k < n
    ]
    if progress is not None:
        progress(0, n)
    with BagWriter(path, result.params.to_yaml(), result.scenario.text) as w:
        for t in TOPICS:
            w.add_topic(t)
        for t, _, _ in truth:
            w.add_topic(t, T.VECTOR3_STAMPED)
        w.write_samples(t_ns, columns, extra)
        if switched:  # samples 0 .. n - 2: the periods the run integrated
            m = max(len(t_ns) - 1, 0)
            w.write_samples(
                t_ns[:m],
                [(t, lay, {f: v[:m] for f, v in vals.items()}) for t, lay, vals in switched],
            )
        if tele:
            w.write_samples(
                t_ns[::every],
                [(t, lay, {f: v[::every] for f, v in vals.items()}) for t, lay, vals in tele],
            )
        counts = w.counts
    if progress is not None:
        progress(n, n)
    return counts
