"""Every estimator's block kernels behind one call, for the fused loops (:mod:`..fused`).

``estimator_correct(kind, ...)`` and ``estimator_predict(kind, ...)`` dispatch on the
estimator's ``kind`` (its row in the registry, :data:`.base.KINDS`) to the block kernels
its module defines (``<name>_correct_block`` / ``<name>_predict_block``, see
:mod:`.base`): the loop is written once for all of them, and a change inside an observer
module (new states or constants: the vectors are sized by its layouts) needs no change
here or in the loop. (numba cannot cache a compiled function that takes another compiled
function as an argument: measured, every start recompiled it; hence the integer kind.)
"""

from __future__ import annotations

from .._kernels import jit
from .asmo import asmo_correct_block, asmo_predict_block
from .base import KINDS
from .current_model import cm_correct_block, cm_predict_block
from .ekf import ekf_correct_block, ekf_predict_block
from .luenberger import luenberger_correct_block, luenberger_predict_block
from .mras import mras_correct_block, mras_predict_block
from .smo_textbook import smo_correct_block, smo_predict_block

K_ASMO = KINDS["asmo"]
K_CM = KINDS["current_model"]
K_MRAS = KINDS["mras"]
K_LUENBERGER = KINDS["luenberger"]
K_EKF = KINDS["ekf"]
K_SMO = KINDS["smo"]


def estimator_correct_py(kind, st, c, g, gc, i_re, i_im, w_m_meas, o):
    """The correct block of estimator ``kind``; returns its status (0: ok)."""
    if kind == K_ASMO:
        return asmo_correct_block(st, c, g, gc, i_re, i_im, w_m_meas, o)
    if kind == K_MRAS:
        return mras_correct_block(st, c, g, gc, i_re, i_im, w_m_meas, o)
    if kind == K_LUENBERGER:
        return luenberger_correct_block(st, c, g, gc, i_re, i_im, w_m_meas, o)
    if kind == K_EKF:
        return ekf_correct_block(st, c, g, gc, i_re, i_im, w_m_meas, o)
    if kind == K_SMO:
        return smo_correct_block(st, c, g, gc, i_re, i_im, w_m_meas, o)
    return cm_correct_block(st, c, g, gc, i_re, i_im, w_m_meas, o)


def estimator_predict_py(kind, st, c, g, gc, v_re, v_im):
    """The predict block of estimator ``kind``."""
    if kind == K_ASMO:
        asmo_predict_block(st, c, g, gc, v_re, v_im)
    elif kind == K_MRAS:
        mras_predict_block(st, c, g, gc, v_re, v_im)
    elif kind == K_LUENBERGER:
        luenberger_predict_block(st, c, g, gc, v_re, v_im)
    elif kind == K_EKF:
        ekf_predict_block(st, c, g, gc, v_re, v_im)
    elif kind == K_SMO:
        smo_predict_block(st, c, g, gc, v_re, v_im)
    else:
        cm_predict_block(st, c, g, gc, v_re, v_im)


estimator_correct = jit(estimator_correct_py, inline=True)
estimator_predict = jit(estimator_predict_py, inline=True)
