"""The closed sensorless loop in steady state, linearised sample by sample.

:mod:`.linear` linearises the observer beside a *sensored* drive (the plant's speed
frozen, the observer open loop). Here the observer's speed estimate is the feedback, as
in a sensorless run: one sample of the whole drive in the contract order
(:func:`imdrive_ros.core.lockstep.lockstep_sample`: plant output, estimator correct,
controller, inverter, estimator predict, plant advance) is the map

    X_{k+1} = R(-w_e T_s)·F(X_k),    X = (plant i_s, psi_r, w_m | controller tau_i, x_psi,
                                          x_d, x_q | voltages in flight | observer state)

with the observer's dynamic fields (its spec's, :func:`.linear.dynamic_fields`) (its noise estimate frozen
at ``sigma_i`` as there), the plant's theta_m and the sample counters left out (they feed
nothing once the start-up is over and the gate is open), and every stationary-frame
vector rotated by e^{-j w_e T_s}. The drive is rotation-equivariant (complex arithmetic,
no sensor noise, the inverter's linear range), so the steady state is a fixed point; its
stator frequency w_e is not known beforehand (the true speed is the reference minus the
estimate's bias), so it is an unknown of Newton's method with the phase condition
Im psi_r = 0 (the plant's rotor flux on the real axis at sample 0).

The plant may have other R_s, R_r than the model (detuning); the speed reference and the
load torque are held. The start: a closed-loop run of the steady-point timeline (noise
free, the noise estimate frozen) for ``t_start`` seconds at the point, then Newton's
method from there, so the equilibrium found is the one the drive ramps into (also where
it is unstable: a run of 1-2 s ends near it while the growth is slow).

mu = eig(A), lambda = ln(mu)/T_s as in :mod:`.linear`; a stationary-frame DC mode (an
offset of a stationary vector) shows as lambda = sigma ± j w_e, an oscillation of the
speed estimate at the stator frequency.
"""

from __future__ import annotations

import cmath
import dataclasses
import math
from typing import TYPE_CHECKING, cast

import numpy as np

from ...core import metrics
from ...core.dsfoc import DSFOC_STATE
from ...core.lockstep import Drive, lockstep_sample
from ...core.machine import MACHINE_STATE, InductionMachine
from ...core.observers.base import BASE_CONST, ObserverBase
from ...core.params import Params
from ...core.registry import estimator_info
from ...core.transforms import ab_to_abc, abc_to_ab
from ..run import observer_params
from .linear import OBSERVERS, NotConverged, detuned, dynamic_fields, operating_point

if TYPE_CHECKING:
    from ...core.scenario import Scenario
    from ...results import SimResult

RPM = metrics.RPM

_CTL = ("tau_i", "x_psi", "x_d", "x_q")  # DSFOC integrators (synchronous frame: invariant)


def set_constants(est: ObserverBase, const: dict[str, float] | None) -> None:
    """Set entries of an estimator's constant vector, or of the constants every observer
    shares (:data:`BASE_CONST`, e.g. the dead-time model's ``dv_dead``), by their layout
    names (a study that switches one path of the observer off); ValueError naming an
    unknown entry."""
    if not const:
        return
    vec = est.vectors()
    lay, c = type(est).const_layout, vec.c
    for k, v in const.items():
        if k in lay._fields:
            c[getattr(lay, k)] = float(v)
        elif k in BASE_CONST._fields:
            vec.gc[getattr(BASE_CONST, k)] = float(v)
        else:
            raise ValueError(f"{est.name}: no constant {k!r} to set")


class ClosedLoopMap:
    """One sample of the sensorless drive with observer ``name`` (model ``params``, plant
    ``params`` detuned by ``detune``, e.g. ``{"R_s": 0.9}``) at the speed reference
    ``n_rpm`` and load torque ``T_L`` (N m); ``sigma_i``: the frozen noise level of an
    observer that adapts to the noise (its spec's ``freeze_noise``: the ASMO; A rms per
    phase, 0 = the noise-free cap); ``const``: entries of the observer's
    constant vector set by name (a study switching one path off, e.g. ``{"k_l": 0.0}``)."""

    def __init__(
        self,
        params: Params,
        name: str,
        n_rpm: float,
        T_L: float,
        sigma_i: float = 0.0,
        detune: dict[str, float] | None = None,
        const: dict[str, float] | None = None,
    ):
        if name not in OBSERVERS:
            raise ValueError(f"observer {name!r}: not one of {', '.join(OBSERVERS)}")
        why = estimator_info(name).spec().no_closed_loop
        if why:
            raise ValueError(f"observer {name!r}: {why}")
        p = observer_params(params, name)
        self.params, self.name = p, name
        self.n_rpm, self.T_L, self.sigma_i = n_rpm, T_L, sigma_i
        self.detune = dict(detune or {})
        self.plant = detuned(p, **self.detune)
        self.T_s = p.drive.T_s
        self.w_ref = n_rpm / RPM
        d = Drive(p, sensored=False)
        d.plant.machine = InductionMachine(self.plant.motor, p.drive.plant_substeps)
        self.drive = d
        est = cast(ObserverBase, d.estimator.estimator)  # every observer of the registry
        self.est = est
        spec = estimator_info(name).spec()
        vec = est.vectors()
        if spec.freeze_noise is not None:
            spec.freeze_noise(vec.st, vec.c, sigma_i)
        lay = type(est).state_layout
        set_constants(est, const)
        fields, _ = dynamic_fields(p, name)
        if spec.idle_fields is not None:
            # the fields a step cannot move here (e.g. the ASMO's R_s_hat, R12) under the
            # constants as set by name: the stator frequency taken as the rotor's electrical
            # speed (the slip aside), no load as T_L = 0
            idle = spec.idle_fields(vec.c, p.motor.n_p * n_rpm / RPM, T_L)
            fields = [f for f in fields if f.name not in idle]
        # (label, where, index) per real coordinate; vec: positions of the re parts
        self.names: list[str] = []
        self._where: list[tuple[str, int]] = []
        self.vec: list[int] = []
        scale: list[float] = []
        m = p.motor
        imax, psi = p.controller.I_max, p.psi_r_nom

        def add(label, where, idx, sc, is_vec_re=False):
            if is_vec_re:
                self.vec.append(len(self.names))
            self.names.append(label)
            self._where.append((where, idx))
            scale.append(sc)

        add("plant.i_re", "x", MACHINE_STATE.i_re, imax, True)
        add("plant.i_im", "x", MACHINE_STATE.i_im, imax)
        add("plant.psi_re", "x", MACHINE_STATE.psi_re, psi, True)
        add("plant.psi_im", "x", MACHINE_STATE.psi_im, psi)
        add("plant.w_m", "x", MACHINE_STATE.w_m, m.w_m_rated)
        for n in _CTL:
            add(f"ctl.{n}", "ctl", getattr(DSFOC_STATE, n), m.T_rated if n == "tau_i" else imax)
        vmax = p.inverter.V_dc / math.sqrt(3.0)
        for n in ("v_ref", "v"):
            add(f"{n}.re", "v", 0 if n == "v_ref" else 2, vmax, True)
            add(f"{n}.im", "v", 1 if n == "v_ref" else 3, vmax)
        for f in fields:
            parts = ("_re", "_im") if f.kind in ("vec", "pair") else ("",)
            for j, s in enumerate(parts):
                add(
                    f"obs.{f.name}{s}",
                    "obs",
                    getattr(lay, f.name + s),
                    f.scale,
                    f.kind == "vec" and j == 0,
                )
        self.ns = len(self.names)
        self._scale = np.array(scale)
        self.vec_ = np.array(self.vec, dtype=np.int64)
        self.i_psi_im = self.names.index("plant.psi_im")
        self.X0: np.ndarray | None = None
        self.w_e = math.nan
        self.start_note = ""

    # ------------------------------------------------------------------ state <-> drive
    def read(self) -> np.ndarray:
        """X of the drive's present state (stationary frame as it is)."""
        d = self.drive
        x = d.plant.machine.state
        ctl = d.controller.dsfoc.state
        st = self.est.vectors().st
        vr = abc_to_ab(*d.v_ref_next)
        v = abc_to_ab(*d.v_next)
        vv = (vr.real, vr.imag, v.real, v.imag)
        src = {"x": x, "ctl": ctl, "obs": st}
        return np.array([vv[i] if w == "v" else src[w][i] for w, i in self._where])

    def write(self, X: np.ndarray) -> None:
        d = self.drive
        src = {
            "x": d.plant.machine.state,
            "ctl": d.controller.dsfoc.state,
            "obs": self.est.vectors().st,
        }
        vv = [0.0] * 4
        for (w, i), val in zip(self._where, X):
            if w == "v":
                vv[i] = float(val)
            else:
                src[w][i] = val
        d.v_ref_next = ab_to_abc(complex(vv[0], vv[1]))
        d.v_next = ab_to_abc(complex(vv[2], vv[3]))

    def _rot(self, X: np.ndarray, angle: float) -> np.ndarray:
        """X with its stationary vectors rotated by e^{j angle}."""
        Y = X.copy()
        ca, sa = math.cos(angle), math.sin(angle)
        v = self.vec_
        re, im = X[v], X[v + 1]
        Y[v], Y[v + 1] = ca * re - sa * im, sa * re + ca * im
        return Y

    def _snapshot(self):
        d = self.drive
        return (
            d.plant.machine.state.copy(),
            d.controller.dsfoc.state.copy(),
            self.est.vectors().st.copy(),
            self.est.vectors().g.copy(),
            d.v_ref_next,
            d.v_next,
            d.inverter.inverter.state.copy(),  # the trip latch: a wild Newton step may set it
            d.controller.dsfoc.telemetry.copy(),
        )

    def _restore(self, s: tuple) -> None:
        d = self.drive
        d.plant.machine.state[:] = s[0]
        d.controller.dsfoc.state[:] = s[1]
        self.est.vectors().st[:] = s[2]
        self.est.vectors().g[:] = s[3]
        d.v_ref_next, d.v_next = s[4], s[5]
        d.inverter.inverter.state[:] = s[6]
        d.controller.dsfoc.telemetry[:] = s[7]

    def step(self, X: np.ndarray, w_e: float) -> tuple[np.ndarray, float]:
        """(R(-w_e T_s)·F(X), w_m_hat of the sample) from the reference snapshot."""
        self._restore(self._base)
        self.write(X)
        io = lockstep_sample(self.drive, self.w_ref, self.T_L)
        return self._rot(self.read(), -w_e * self.T_s), io.estimate.w_m

    # ------------------------------------------------------------------ start and Newton
    def start(self, t_start: float = 1.5) -> np.ndarray:
        """Run the steady-point timeline closed loop (noise free) and stop ``t_start`` s
        after the ramp; the state there (rotated so that Im psi_r = 0)."""
        from ...sim import simulate
        from ..experiments import _steady_scenario

        m = self.params.motor
        sc, tl = _steady_scenario(self.params, self.n_rpm, self.T_L)
        t_end = tl["t_load1"] + t_start
        sc = dataclasses.replace(sc, t_end=t_end, windows=())
        r = simulate(self.params, sc, sensored=False, drive=self.drive)
        from ...core.observers.base import BASE_STATE

        bad = [r.error] if r.error else []
        if self.drive.inverter.tripped:
            bad.append("the inverter tripped")
        if not self.est.vectors().g[BASE_STATE.gate_open]:
            bad.append("the gate closed")
        self.start_note = "; ".join(b for b in bad if b)
        self._base = self._snapshot()
        X = self.read()
        ang = cmath.phase(complex(X[2], X[3]))
        self.X_start = self._rot(X, -ang)
        w_r = m.n_p * self.drive.plant.machine.state[MACHINE_STATE.w_m]
        op = operating_point(
            self.plant, self.drive.plant.machine.state[MACHINE_STATE.w_m] * RPM, self.T_L
        )
        self.w_e_start = w_r + op.w_sl
        return self.X_start

    def start_from(self, other: ClosedLoopMap) -> np.ndarray:
        """Start from another map's drive state and fixed point (the same observer and
        point with one path changed: a continuation, where this map's own run has grown
        away from its equilibrium, or tripped)."""
        if other.X0 is None:
            other.fixed_point()
        assert other.X0 is not None
        self._base = other._base
        self.X_start, self.w_e_start = other.X0.copy(), other.w_e
        return self.X_start

    def _resid(self, Z: np.ndarray) -> np.ndarray:
        X, w_e = Z[:-1], Z[-1]
        Xn, _ = self.step(X, w_e)
        return np.concatenate([(Xn - X) / self._scale, [X[self.i_psi_im] / self._scale[3]]])

    def _newton(self, Z: np.ndarray, iters: int) -> tuple[np.ndarray, float]:
        """Newton's method on (X, w_e) with a backtracking step; (Z, max residual)."""
        hs = np.concatenate([1e-6 * self._scale, [1e-6 * abs(Z[-1]) + 1e-6]])
        try:
            r = self._resid(Z)
        except (FloatingPointError, OverflowError, ValueError):
            return Z, math.inf
        res = float(np.max(np.abs(r)))
        for _ in range(iters):
            if res < 1e-13:
                break
            J = np.empty((len(Z), len(Z)))
            for k in range(len(Z)):
                e = np.zeros(len(Z))
                e[k] = hs[k]
                J[:, k] = (self._resid(Z + e) - self._resid(Z - e)) / (2 * hs[k])
            dZ = np.linalg.lstsq(J, -r, rcond=None)[0]
            for _ in range(8):
                Zn = Z + dZ
                try:
                    rn = self._resid(Zn)
                    resn = float(np.max(np.abs(rn)))
                except (FloatingPointError, OverflowError, ValueError):
                    resn = math.inf
                if resn < res:
                    break
                dZ *= 0.25
            else:
                break
            Z, r, res = Zn, rn, resn
        return Z, res

    def fixed_point(
        self,
        iters: int = 25,
        tol: float = 1e-9,
        starts: tuple[tuple[np.ndarray, float], ...] = (),
    ) -> np.ndarray:
        """(X*, w_e) by Newton's method from :meth:`start`'s state, failing that from each
        of ``starts`` ((X, w_e) pairs, e.g. the fixed point of the same point with one path
        changed: a continuation). :class:`NotConverged` if none converges."""
        if not hasattr(self, "X_start"):
            self.start()
        best = math.inf
        for X, w_e in ((self.X_start, self.w_e_start), *starts):
            Z, res = self._newton(np.concatenate([X, [w_e]]), iters)
            best = min(best, res)
            if res < tol:
                self.resid = res
                self.X0, self.w_e = Z[:-1], float(Z[-1])
                return self.X0
        self.resid = best
        raise NotConverged(
            f"{self.name} closed loop at {self.n_rpm:g} rpm, T_L = {self.T_L:g} N m "
            f"{self.detune}: no steady state found (residual {best:.2g})"
            + (f"; the start run: {self.start_note}" if self.start_note else "")
        )

    def jacobian(self) -> np.ndarray:
        """A = dX_{k+1}/dX_k at the fixed point (central differences)."""
        if self.X0 is None:
            self.fixed_point()
        assert self.X0 is not None
        X0 = self.X0
        h = 1e-6 * np.maximum(self._scale, np.abs(X0))
        A = np.empty((self.ns, self.ns))
        for k in range(self.ns):
            e = np.zeros(self.ns)
            e[k] = h[k]
            A[:, k] = (self.step(X0 + e, self.w_e)[0] - self.step(X0 - e, self.w_e)[0]) / (2 * h[k])
        self.A = A
        return A

    def poles(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(mu, lambda = ln(mu)/T_s, eigenvectors) of the closed loop at the fixed point."""
        A = self.jacobian()
        mu, V = np.linalg.eig(A)
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = np.log(mu.astype(complex)) / self.T_s
        lam[mu == 0] = complex(-math.inf, 0.0)
        return mu, lam, V

    def rotation_mode(self, V: np.ndarray) -> np.ndarray:
        """Per eigenvector: is it the rotation of the whole state (mu = 1, the symmetry of
        a rotation-equivariant map, no dynamics)? The one most parallel to the tangent
        j·X* (weighted by the fields' sizes), if |cos| > 0.99 (a slow mode may lie close
        to it: only one is the symmetry)."""
        assert self.X0 is not None
        t = (self._rot(self.X0, 1e-6) - self._rot(self.X0, -1e-6)) / 2e-6 / self._scale
        t /= np.linalg.norm(t)
        W = V / self._scale[:, None]
        W = W / np.linalg.norm(W, axis=0)
        c = np.abs(t @ W)
        out = np.zeros(V.shape[1], bool)
        k = int(np.argmax(c))
        out[k] = c[k] > 0.99
        return out

    @property
    def bias_rpm(self) -> float:
        """w_m_hat - w_m at the fixed point, rpm."""
        assert self.X0 is not None
        w_hat = self.step(self.X0, self.w_e)[1]
        return (w_hat - self.X0[self.names.index("plant.w_m")]) * RPM

    def dominant(self) -> dict:
        """The least damped pole (largest Re lambda, not a pure delay) with its frequency
        and the fields that carry its eigenvector (weighted by the fields' sizes)."""
        mu, lam, V = self.poles()
        ok = np.isfinite(lam.real) & ~self.rotation_mode(V)
        k = int(np.argmax(np.where(ok, lam.real, -np.inf)))
        v = np.abs(V[:, k]) / self._scale
        v /= v.max()
        top = sorted(zip(self.names, v), key=lambda t: -t[1])[:6]
        return {
            "re": float(lam[k].real),
            "f_hz": float(abs(lam[k].imag) / (2 * math.pi)),
            "f_e_hz": self.w_e / (2 * math.pi),
            "bias_rpm": self.bias_rpm,
            "fields": [(n, round(float(x), 3)) for n, x in top],
        }


def simulate_with(
    params: Params, scenario: Scenario, const: dict[str, float] | None = None
) -> tuple[SimResult, Drive]:
    """A closed-loop sensorless run (:func:`imdrive_ros.sim.simulate`) of ``scenario`` with
    entries of the estimator's constant vector set by name (:func:`set_constants`): the
    run-side twin of ``ClosedLoopMap(..., const=...)``, to confirm a path found there.
    Returns (result, the drive)."""
    from ...core.inverter import CurrentSensor
    from ...sim import simulate

    sensor = CurrentSensor.from_spec(scenario.sensor)
    d = Drive(params, sensored=False, sensor=sensor, plant=scenario.plant)  # as simulate's own
    set_constants(cast(ObserverBase, d.estimator.estimator), const)
    return simulate(params, scenario, sensored=False, drive=d), d
