"""Pure physics and algorithms of the drive: no ROS, no files, no plotting.

Conventions (written once, used everywhere in the project)
-----------------------------------------------------------
* SI units. Space vectors are Python ``complex`` numbers, peak-valued, from the
  amplitude-invariant Clarke transform (:mod:`.transforms`): ``x_ab = x_alpha + 1j*x_beta``.
  Power and torque therefore carry the factor 3/2.
* Frame suffixes: ``_ab`` stationary alpha-beta, ``_dq`` rotating (here the stator-flux
  frame), ``_abc`` phase quantities (tuples of three floats). Estimates carry ``_hat``,
  references ``_ref``.
* Speeds: ``w_m`` mechanical rad/s, ``w_r = n_p * w_m`` electrical rotor speed,
  ``w_e`` stator (synchronous) frequency, ``w_sl = w_e - w_r`` slip frequency.
* Rotor flux ``psi_r`` is the T-model rotor flux linkage (design note eq. 1-2).
* Estimation errors inside observers are "true minus estimate"; reported speed errors
  are "estimate minus true" (design note §0 and §5.4).
* Equation numbers ``(n)`` refer to ``shared/design/asmo_design.md``.

Every block is a small class with validated, frozen parameters, explicit state and a
step method per sample; the offline simulator and the ROS nodes call the same methods
(see :mod:`.lockstep`).
"""
