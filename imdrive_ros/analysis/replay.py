"""``imdrive replay``: a bag's inputs played through a live ``estimator`` node, recorded.

    imdrive replay BAG [--estimator asmo|mras|luenberger|ekf|smo] [--params FILE]
                   [--rate lockstep|REALTIME_FACTOR] [--window T0:T1] --out OUTBAG
                   [--domain-id N] [--timeout S] [--accept-partial]

The bag is read and checked exactly as ``imdrive compare`` reads it (:func:`.inputs.read_inputs`:
parameters = the bag's ``imdrive.params`` over the defaults, then ``--params``; the same
bad-input rules: out-of-order stamps sorted and counted, exact duplicates dropped and
counted, conflicting duplicates, gaps and a sample time other than ``drive.T_s``
refused; the same plausibility rules). The raw CDR played is what that verified read
read (``read_bag(raw=...)``). With ``--accept-partial`` a damaged or implausible bag is
replayed instead of refused, and its problems go into OUTBAG's ``custom_data``
(``imdrive.input_problems``) and the summary (exit status 1). Replay also needs the
current stamps on the grid k·round(T_s·1e9) of the contract (the node matches samples by
k = stamp / T_s): an off-grid stamp is refused.

A ``player`` node (``nodes/player.py``) and the ``estimator`` node run in this process on
one executor, in a ROS domain of their own (``--domain-id``, default ``ROS_DOMAIN_ID`` or
100 + pid % 100; LOCALHOST discovery unless set). The player publishes the raw CDR of
``/motor/phase_currents`` and of the voltage topic of sample k with their original
stamps; lock-step by default (sample k+1 goes out when the estimator's output for k
arrives), or at ``--rate F`` times real time. ``--window T0:T1`` (s from the bag's first
current sample) replays a part: the estimator starts fresh at its first sample. That is
a flying start: the observers of this version start at w_m_hat = 0 with the adaptation
gate closed, and on a machine already at speed they do not lock (measured: S1short from
0.5 s, 460 -> 1440 rpm: every observer stays at 0 rpm; a note says so when the bag's true
speed at T0 exceeds 10 % of rated). Start windows at standstill or low speed.

OUTBAG gets the played inputs, the bag's ground truth in the window (``/motor/joint_state``,
``/motor/rotor_flux``, copied), every estimator output, and the parameters used as
``imdrive.params`` (so ``imdrive compare OUTBAG`` works on it). The replayed estimate is
the offline one bit for bit (:func:`offline`, tested).
"""

from __future__ import annotations

import dataclasses
import math
import os
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import topics as T
from ..bag import BagData
from ..core.errors import ImdriveError
from ..core.params import Params
from ..core.registry import COMPARED
from .inputs import BagInputs, read_inputs
from .run import observer_params, run_observer
from .score import ObserverRun

TRUTH_TOPICS = (T.MOTOR_JOINT_STATE, T.MOTOR_ROTOR_FLUX)
Sample = tuple[int, bytes, bytes]  # (k, current raw CDR, voltage raw CDR)


class ReplayError(ImdriveError, RuntimeError):
    """The replay cannot run or did not finish: the message says why."""


def parse_rate(text: str | float | None) -> str | float:
    if text is None or str(text).strip().lower() == "lockstep":
        return "lockstep"
    try:
        f = float(text)
    except ValueError:
        raise ValueError(f"--rate {text!r}: want lockstep or a real-time factor > 0") from None
    if not (math.isfinite(f) and f > 0):
        raise ValueError(f"--rate {text!r}: want lockstep or a real-time factor > 0")
    return f


def parse_window(text: str | None) -> tuple[float, float] | None:
    if not text:
        return None
    parts = str(text).split(":")
    try:
        t0, t1 = (float(x) for x in parts)
    except ValueError:
        raise ValueError(f"--window {text!r}: want T0:T1 (s from the first sample)") from None
    if not (math.isfinite(t0) and math.isfinite(t1) and 0 <= t0 < t1):
        raise ValueError(f"--window {text!r}: want finite 0 <= T0 < T1")
    return t0, t1


@dataclass
class ReplayPlan:
    inp: BagInputs  # the (windowed) inputs, as imdrive compare reads them
    params: Params
    samples: list[Sample]  # [(k, current raw CDR, voltage raw CDR)]
    truth: dict[str, list[tuple[int, bytes]]]  # topic -> [(t_ns, raw)] within the window
    scenario_text: str | None
    synthesised: int = 0  # voltages held (no message of that stamp in the bag)
    notes: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)  # accept_partial: the input is flagged

    @property
    def k0(self) -> int:
        return self.samples[0][0]


def _raw_messages(data: BagData, topics: Iterable[str]) -> dict[str, list[tuple[int, bytes]]]:
    """topic -> [(stamp, raw CDR)] in log-time order, as the verified reader read them."""
    out = {}
    for t in topics:
        td = data.topics.get(t)
        out[t] = [] if td is None or td.raw is None else list(zip(td.t_ns.tolist(), td.raw))
    return out


def plan(
    bag: str | os.PathLike[str],
    estimator: str | None = None,
    params_files: Sequence[str | os.PathLike[str]] = (),
    window: tuple[float, float] | None = None,
    *,
    accept_partial: bool = False,
) -> ReplayPlan:
    """Read and check ``bag`` and build the samples to play (raises CompareError/ReplayError).
    ``accept_partial``: as ``imdrive compare --accept-partial`` (the problems in
    ``ReplayPlan.problems``)."""
    bag = Path(bag)
    played = (T.PHASE_CURRENTS, T.VOLTAGE_COMMAND, T.PHASE_VOLTAGES, *TRUTH_TOPICS)
    inp, data = read_inputs(bag, params_files, accept_partial=accept_partial, raw=played)
    params = inp.params
    if estimator:
        if estimator not in COMPARED:
            raise ValueError(f"--estimator {estimator}: choose from {', '.join(COMPARED)}")
        params = observer_params(params, estimator)
    source = "applied" if inp.voltage_topic == T.PHASE_VOLTAGES else "command"
    if params.estimator.voltage_source != source:  # compare's fallback: the node must agree
        params = dataclasses.replace(
            params, estimator=dataclasses.replace(params.estimator, voltage_source=source)
        )
    dt = params.drive.T_s_ns
    off = np.flatnonzero(inp.t_ns % dt)
    if off.size:
        raise ReplayError(
            f"{bag}: {off.size} current stamp(s) off the grid k*T_s "
            f"(T_s = {dt} ns), first {int(inp.t_ns[off[0]])} ns: the estimator "
            "node matches samples by k = stamp / T_s (docs/design.md §7.1)"
        )
    sel = np.arange(inp.n)
    if window is not None:
        t0, t1 = window
        sel = np.flatnonzero((inp.t >= t0 - 1e-12) & (inp.t <= t1 + 1e-12))
        if sel.size < 2:
            raise ReplayError(
                f"{bag}: --window {t0}:{t1} holds {sel.size} sample(s) of a "
                f"{inp.duration:.4f} s bag"
            )
    raw = _raw_messages(data, (T.PHASE_CURRENTS, inp.voltage_topic, *TRUTH_TOPICS))
    samples, synth = _samples(inp.t_ns[sel], dt, raw[T.PHASE_CURRENTS], raw[inp.voltage_topic])
    lo, hi = int(inp.t_ns[sel[0]]), int(inp.t_ns[sel[-1]])
    truth = {tp: [(s, r) for s, r in raw[tp] if lo <= s <= hi] for tp in TRUTH_TOPICS if raw[tp]}
    notes = list(inp.notes)
    if window is not None and inp.w_m is not None and sel[0] > 0:
        w0 = abs(float(inp.w_m[sel[0]]))
        if w0 > 0.1 * params.motor.w_m_rated:
            notes.append(
                f"--window starts at {w0 * 30.0 / math.pi:.0f} rpm (true): a flying "
                "start, which the observers (w_m_hat = 0, gate closed at start) may "
                "not lock onto"
            )
    if synth:
        notes.append(
            f"{inp.voltage_topic}: {synth} voltage(s) synthesised from the held value "
            "(no message of that stamp)"
        )
    win = dataclasses.replace(
        inp,
        params=params,
        t_ns=inp.t_ns[sel],
        t=inp.t[sel] - inp.t[sel[0]],
        i_ab=inp.i_ab[sel],
        v_ab=inp.v_ab[sel],
        w_m=None if inp.w_m is None else inp.w_m[sel],
        psi_abs=None if inp.psi_abs is None else inp.psi_abs[sel],
        windows=[],
        windows_source="none",
        R_r_true=None if inp.R_r_true is None else inp.R_r_true[sel],
        notes=notes,
    )
    scen = None if window is not None else data.scenario_text
    return ReplayPlan(win, params, samples, truth, scen, synth, notes, list(inp.problems))


def _samples(
    t_ns: np.ndarray,
    dt: int,
    currents: list[tuple[int, bytes]],
    voltages: list[tuple[int, bytes]],
) -> tuple[list[Sample], int]:
    """The samples to play at the current stamps ``t_ns`` (sample period ``dt`` ns): the
    recorded current and voltage messages of each (the first of exact duplicates, as
    compare keeps it); a stamp without a voltage message gets the last earlier voltage,
    re-stamped (load_inputs keeps no sample before the first one). Returns the samples and
    how many voltages were so synthesised."""
    from ..wire import cdr_vector3_stamped, uncdr_vector3_stamped

    cur: dict[int, bytes] = {}
    for s, r in currents:
        cur.setdefault(s, r)
    volt: dict[int, bytes] = {}
    for s, r in voltages:
        volt.setdefault(s, r)
    vst = np.array(sorted(volt), dtype=np.int64)
    samples, synth = [], 0
    for t in t_ns.tolist():
        cv = volt.get(t)
        if cv is None:  # held from the last earlier voltage
            i = int(np.searchsorted(vst, t, side="right")) - 1
            xyz = uncdr_vector3_stamped(volt[int(vst[i])])[1:]
            cv = cdr_vector3_stamped(t, T.FRAME_ABC, *xyz)
            synth += 1
        samples.append((t // dt, cur[t], cv))
    return samples, synth


def offline(p: ReplayPlan, estimator: str | None = None) -> ObserverRun:
    """The same estimate computed offline by the core (``imdrive compare``'s loop)."""
    return run_observer(estimator or p.params.estimator.type, p.inp)


def _domain(domain_id: int | str | None) -> int:
    if domain_id is not None:
        return int(domain_id)
    env = os.environ.get("ROS_DOMAIN_ID")
    return int(env) if env not in (None, "") else 100 + os.getpid() % 100


def replay(
    bag: str | os.PathLike[str],
    out: str | os.PathLike[str],
    estimator: str | None = None,
    params_files: Sequence[str | os.PathLike[str]] = (),
    rate: str | float = "lockstep",
    window: tuple[float, float] | None = None,
    domain_id: int | str | None = None,
    wall_limit: float | None = None,
    start_timeout: float = 30.0,
    log: Callable[[str], None] | None = None,
    prepared: ReplayPlan | None = None,
    accept_partial: bool = False,
) -> dict[str, Any]:
    """Replay ``bag`` through a live estimator node into the new bag ``out``; returns a summary.

    ``prepared``: the :func:`plan` of the same arguments, if already made.
    ``accept_partial``: replay a damaged or implausible bag (:func:`plan`); its problems
    go into ``out``'s metadata (``custom_data`` ``imdrive.input_problems``) and the summary.
    Raises CompareError / ReplayError / ParameterError with the reason."""
    out = Path(out)
    if out.exists():
        raise ReplayError(f"{out} already exists: refusing to overwrite a bag")
    rate = parse_rate(rate) if not isinstance(rate, float) else rate
    if prepared is None:
        prepared = plan(bag, estimator, params_files, window, accept_partial=accept_partial)
    p = prepared
    if log:
        log(
            f"replay {bag}: {len(p.samples)} samples from k = {p.k0}, {p.inp.voltage_topic}, "
            f"estimator {p.params.estimator.type}, rate {rate}"
        )
        for n in p.notes:
            log(f"  note: {n}")
        for n in p.problems:
            log(f"  FLAGGED: {n}")
    why, wall, counts = _play(p, bag, out, rate, _domain(domain_id), start_timeout, wall_limit)
    res = {
        "bag": str(bag),
        "out": str(out),
        "samples": len(p.samples),
        "k0": p.k0,
        "estimator": p.params.estimator.type,
        "voltage_topic": p.inp.voltage_topic,
        "rate": rate,
        "synthesised_voltages": p.synthesised,
        "notes": p.notes,
        "problems": p.problems,
        "outputs": counts,
        "wall_s": wall,
        "steps_per_s": len(p.samples) / wall if wall > 0 else None,
        "error": why,
    }
    if why is not None:
        raise ReplayError(f"replay of {bag} stopped: {why} (partial bag kept in {out})")
    return res


def _play(
    p: ReplayPlan,
    bag: str | os.PathLike[str],
    out: Path,
    rate: str | float,
    domain_id: int,
    start_timeout: float,
    wall_limit: float | None,
) -> tuple[str | None, float, dict[str, int]]:
    """Play ``p`` to an estimator node (in a ROS context of its own, domain ``domain_id``)
    and record both into the bag ``out``: (why it stopped or None, wall s from the start,
    messages per estimator output)."""
    import rclpy
    from rclpy.executors import Executor
    from rclpy.node import Node

    from ..bag import BagWriter
    from ..nodes.estimator import EstimatorNode
    from ..nodes.player import EST_TOPICS, PlayerNode, spin_replay
    from ..nodes.runtime import make_executor, use_dds_profile

    params_text = p.params.to_yaml()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    use_dds_profile()
    tmp = tempfile.mkdtemp(prefix="imdrive_replay_")
    pfile = Path(tmp) / "params.yaml"
    pfile.write_text(params_text, encoding="utf-8")
    ctx = rclpy.Context()
    rclpy.init(
        args=["imdrive-replay", "--ros-args", "--params-file", str(pfile)],
        context=ctx,
        domain_id=domain_id,
    )
    nodes: list[Node] = []
    ex: Executor | None = None
    flagged = {}
    if p.problems:
        flagged["imdrive.input_problems"] = (
            f"FLAGGED: replayed from {bag}, read with --accept-partial; "
            f"{len(p.problems)} problem(s) of that bag:\n" + "".join(f"- {x}\n" for x in p.problems)
        )
    writer = BagWriter(out, params_text, p.scenario_text, extra_texts=flagged)
    try:
        for tp in (T.PHASE_CURRENTS, p.inp.voltage_topic, *p.truth, *EST_TOPICS):
            writer.add_topic(tp)
        for tp, msgs in p.truth.items():
            for s, r in msgs:
                writer.write(tp, s, r)
        est = EstimatorNode(context=ctx)
        nodes.append(est)
        if est.block.needs_speed:
            raise ReplayError(
                f"estimator {p.params.estimator.type} needs the measured speed: "
                "not replayable sensorless"
            )
        est.start_at(p.k0)
        player = PlayerNode(
            p.samples,
            p.inp.voltage_topic,
            p.params.drive.T_s_ns,
            rate,
            writer,
            context=ctx,
            run_name=f"replay {Path(bag).name}",
        )
        nodes.append(player)
        ex = make_executor("events", ctx)
        t0 = time.monotonic()
        why = spin_replay(player, est, ex, start_timeout, wall_limit)
        wall = time.monotonic() - (player.t_go or t0)
        player.end(why is None, why or "")
        counts = dict(player.counts)
    finally:
        writer.close()
        if ex is not None:
            ex.shutdown()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)
        pfile.unlink(missing_ok=True)
        os.rmdir(tmp)
    return why, wall, counts
