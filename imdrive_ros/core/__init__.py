"""Pure physics and algorithms of the drive: no ROS, no plotting, no bags.

The equations, the conventions (SI units; peak-valued space vectors from the
amplitude-invariant Clarke transform, so power and torque carry 3/2; the suffixes ``_ab``,
``_dq``, ``_abc``, ``_hat``, ``_ref``; ``w_m``, ``w_r = n_p*w_m``, ``w_e``; error signs) and
the equation numbers ``(n)`` and sections ``§n`` that the docstrings cite are in
``docs/design.md``.

Every block is a small class with validated, frozen parameters, explicit state and a
step method per sample; the offline simulator and the ROS nodes call the same methods
(see :mod:`.lockstep`). The per-sample arithmetic is in numba kernels whose Python sources
are the reference (:mod:`._kernels`; tests/test_kernels.py checks they agree bit for bit).

Files: :mod:`.config` is the only module that touches the file system (it finds the
``config/`` directory and reads a params or scenario file as text); the parsers
(:func:`.params.parse_params_text`, :func:`.scenario.parse_scenario`) take text, and
:func:`.params.load_params` / :func:`.scenario.load_scenario` read through :mod:`.config`.
numba caches its compiled kernels on disk (beside the sources or in ``NUMBA_CACHE_DIR``).
"""
