"""Write a simulated run as a rosbag2 MCAP bag per interfaces.md.

Every lock-step topic gets one message per sample, stamped (header and log time)
t_k = k·round(T_s·1e9) ns, written in the order of the lock-step contract. The estimator's
health goes out only when it changes (it is not a lock-step input of any block).
"""

from __future__ import annotations

import math

from . import topics as T
from .bag import BagWriter
from .sim import SimResult
from .wire import (
    JOINT,
    LOAD_FRAME,
    cdr_joint_state,
    cdr_joint_velocity,
    cdr_vector3_stamped,
    cdr_wrench_torque_z,
    health_message,
)


def write_sim_bag(result: SimResult, path, progress=None) -> dict[str, int]:
    """Write ``result`` to a new bag folder ``path``; returns the per-topic message counts."""
    s = result.signals
    cols = [
        s[name].tolist()
        for name in (
            "i_a",
            "i_b",
            "i_c",
            "theta_m",
            "w_m",
            "T_e",
            "psi_r_a",
            "psi_r_b",
            "w_m_ref",
            "T_L",
            "v_ref_a",
            "v_ref_b",
            "v_ref_c",
            "v_a",
            "v_b",
            "v_c",
            "w_m_hat",
            "theta_m_hat",
            "T_e_hat",
            "psi_r_hat_a",
            "psi_r_hat_b",
            "i_s_hat_a",
            "i_s_hat_b",
            "psi_s_hat_a",
            "psi_s_hat_b",
            "R_r_hat",
            "i_r_hat_a",
            "i_r_hat_b",
        )
    ]
    health = {k: (g, r) for k, g, r in result.health}
    abc, ab = T.FRAME_ABC, T.FRAME_AB
    hyp = math.hypot
    with BagWriter(path, result.params.to_yaml(), result.scenario.text) as w:
        h = {
            t: w.add_topic(t)
            for t in (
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
        }
        write = w.write
        for k, (
            t,
            ia,
            ib,
            ic,
            th,
            wm,
            te,
            pa,
            pb,
            wr,
            tl,
            ra,
            rb,
            rc,
            va,
            vb,
            vc,
            wh,
            thh,
            teh,
            pha,
            phb,
            isa,
            isb,
            psa,
            psb,
            rr,
            ira,
            irb,
        ) in enumerate(zip(result.t_ns.tolist(), *cols)):
            write(h[T.PHASE_CURRENTS], t, cdr_vector3_stamped(t, abc, ia, ib, ic))
            write(h[T.MOTOR_JOINT_STATE], t, cdr_joint_state(t, JOINT, th, wm, te))
            write(h[T.MOTOR_ROTOR_FLUX], t, cdr_vector3_stamped(t, ab, pa, pb, hyp(pa, pb)))
            write(h[T.SPEED_REFERENCE], t, cdr_joint_velocity(t, JOINT, wr))
            write(h[T.LOAD_TORQUE], t, cdr_wrench_torque_z(t, LOAD_FRAME, tl))
            write(h[T.EST_JOINT_STATE], t, cdr_joint_state(t, JOINT, thh, wh, teh))
            write(h[T.EST_ROTOR_FLUX], t, cdr_vector3_stamped(t, ab, pha, phb, hyp(pha, phb)))
            write(h[T.EST_ROTOR_RESISTANCE], t, cdr_vector3_stamped(t, "", rr, 0.0, 0.0))
            write(h[T.EST_STATOR_CURRENT], t, cdr_vector3_stamped(t, ab, isa, isb, hyp(isa, isb)))
            write(h[T.EST_STATOR_FLUX], t, cdr_vector3_stamped(t, ab, psa, psb, hyp(psa, psb)))
            write(h[T.EST_ROTOR_CURRENT], t, cdr_vector3_stamped(t, ab, ira, irb, hyp(ira, irb)))
            if k in health:
                write(h[T.EST_HEALTH], t, health_message(t, *health[k]))
            write(h[T.VOLTAGE_COMMAND], t, cdr_vector3_stamped(t, abc, ra, rb, rc))
            write(h[T.PHASE_VOLTAGES], t, cdr_vector3_stamped(t, abc, va, vb, vc))
            if progress is not None and k % 2000 == 0:
                progress(k, result.n)
        return dict(w.counts)
