"""What a tuning run leaves beside its trials: the overlays, ``scores.json``,
``scores.md`` and ``convergence.png`` (best objective against evaluations)."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from imdrive_ros.core.params import overlay_yaml

SETS = ("train", "validate", "test")


def _f(x: float | None, fmt: str = ".3f") -> str:
    return "–" if x is None or not math.isfinite(x) else format(x, fmt)


def score_cell(s: dict | None) -> str:
    """'J (|mean| / RMS / max, n bad)' of a set score."""
    if not s:
        return "–"
    no_run = s.get("n_no_run", 0)  # refused or failed: no run, not diverged
    bad = f", {s['n_bad'] - no_run}/{s['n']} diverged" if s["n_bad"] > no_run else ""
    bad += f", {no_run}/{s['n']} without a run" if no_run else ""
    mean = _f(s.get("steady_mean"))
    return f"{_f(s['J'])} ({mean} / {_f(s['steady_rms'])} / {_f(s['run_max'], '.2f')}{bad})"


def scores_md(scores: dict) -> str:
    obs = scores["observer"]
    head = (
        f"# Tuning of {obs}\n\n"
        f"Budget {scores['budget']} trials per method (population {scores['popsize']}), "
        f"seed {scores['seed']}, imdrive_ros {scores['version']}. Cells: mean J over the "
        "set's cases (over the cases that finished: mean |signed mean of e| / mean RMS of e "
        "in the steady windows / mean run max |e|, rpm; diverged cases count 1000 in J). Chosen on validation: "
        f"**{scores['chosen']}**; beats the defaults on validation: "
        f"**{'yes' if scores['beats_default'] else 'no'}**.\n\n"
        "| | trials (refused) | train | validate | test |\n|---|---|---|---|---|\n"
    )
    rows = [
        "| defaults | – | " + " | ".join(score_cell(scores["default"].get(s)) for s in SETS) + " |"
    ]
    for m, r in scores["methods"].items():
        mark = " (chosen)" if m == scores["chosen"] else ""
        rows.append(
            f"| {m}{mark} | {r['trials']} ({r['refused']}) | "
            + " | ".join(score_cell(r.get(s)) for s in SETS)
            + " |"
        )
    out = head + "\n".join(rows) + "\n\n## Values\n\n| parameter | defaults | "
    out += " | ".join(scores["methods"]) + " |\n|---|---|" + "---|" * len(scores["methods"])
    out += "\n"
    names = {d["param"] for d in scores["space"]}
    for p in sorted(names):
        out += f"| `{p}` | {scores.get('default_values', {}).get(p, '–')} | "
        out += " | ".join(f"{r['overrides'].get(p, '–')}" for r in scores["methods"].values())
        out += " |\n"
    for m, r in scores["methods"].items():
        if r["refused_rules"]:
            out += f"\nRefused by {m}: " + "; ".join(r["refused_rules"]) + "\n"
    return out


def convergence_png(
    path: Path, curves: dict[str, list[float]], default_J: float, title: str
) -> None:
    """Best objective so far against evaluations (trials), one line per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for m, c in curves.items():
        ax.plot(range(1, len(c) + 1), c, label=m, lw=1.5)
    if math.isfinite(default_J):
        ax.axhline(default_J, color="grey", ls="--", lw=1, label="defaults")
    ax.set_xlabel("evaluations (trials)")
    ax.set_ylabel("best training objective J (rpm)")
    finite = [v for c in curves.values() for v in c if math.isfinite(v)]
    if finite and max(finite + [default_J]) / max(min(finite), 1e-9) > 20:
        ax.set_yscale("log")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(
    out: Path, scores: dict[str, Any], train: Sequence[str], validate: Sequence[str]
) -> dict[str, Any]:
    """The overlays (``params.yaml``: the chosen; ``<method>/params.yaml``), the scores
    and the plot; returns their paths. ``train``, ``validate``: the sets' spec names."""
    obs = scores["observer"]
    written = {}
    for m, r in scores["methods"].items():
        (out / m).mkdir(parents=True, exist_ok=True)
        head = (
            f"imdrive tune --observer {obs} --method {m}: best of {r['trials']} trials "
            f"(seed {scores['seed']}, imdrive_ros {scores['version']})\n"
            f"train J {_f(r['train']['J'], '.4g')}, validate J {_f(r['validate']['J'], '.4g')} "
            f"(defaults {_f(scores['default']['train']['J'], '.4g')}, "
            f"{_f(scores['default']['validate']['J'], '.4g')})"
        )
        (out / m / "params.yaml").write_text(overlay_yaml(r["overrides"], head))
        written[m] = str(out / m / "params.yaml")
    ch = scores["methods"][scores["chosen"]]
    head = (
        f"imdrive tune --observer {obs}: {scores['chosen']} chosen on validation "
        f"(validate J {_f(ch['validate']['J'], '.4g')} against the defaults' "
        f"{_f(scores['default']['validate']['J'], '.4g')}: "
        f"{'better' if scores['beats_default'] else 'NOT better'})\n"
        f"train: {', '.join(train)}\nvalidate: {', '.join(validate)}"
    )
    (out / "params.yaml").write_text(overlay_yaml(ch["overrides"], head))
    written["params"] = str(out / "params.yaml")
    (out / "scores.json").write_text(json.dumps(scores, indent=1, default=str))
    written["scores"] = str(out / "scores.json")
    (out / "scores.md").write_text(scores_md(scores))
    convergence_png(
        out / "convergence.png",
        {m: r["curve"] for m, r in scores["methods"].items()},
        scores["default"]["train"]["J"],
        f"{obs}: best training objective",
    )
    written["plot"] = str(out / "convergence.png")
    return written
