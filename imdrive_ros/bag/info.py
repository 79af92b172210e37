"""``imdrive bag info``: what a bag holds (like ``ros2 bag info``) and what was verified
while reading it (CRCs checked or absent, counts compared, copies of the texts agreeing)."""

from __future__ import annotations

from .reader import BagData


def format_info(data: BagData) -> str:
    lines = [f"bag: {data.path}"]
    if data.problems:
        lines.append(f"PARTIAL BAG: {len(data.problems)} problem(s), read with --accept-partial:")
        lines += [f"  PROBLEM: {p}" for p in data.problems]
    t_all = [td.log_ns for td in data.topics.values() if td.count]
    if t_all:
        t0 = min(int(t.min()) for t in t_all)
        t1 = max(int(t.max()) for t in t_all)
        lines.append(
            f"duration: {(t1 - t0) * 1e-9:.4f} s  (start {t0 * 1e-9:.4f} s, end {t1 * 1e-9:.4f} s)"
        )
    lines.append(f"messages: {sum(td.count for td in data.topics.values())}")
    lines.append("topics:")
    for name, td in sorted(data.topics.items()):
        lines.append(f"  {name:<32} {td.msgtype:<36} {td.count:>8}")
    if data.params_text:
        lines.append("imdrive.params:")
        lines.append("  " + data.params_text.strip().replace("\n", "\n  "))
    else:
        lines.append("imdrive.params: (none)")
    lines.append("imdrive.scenario: " + ("present" if data.scenario_text else "(none)"))
    lines.append("verified:")
    lines += [f"  {x}" for x in data.integrity.lines()]
    return "\n".join(lines)
