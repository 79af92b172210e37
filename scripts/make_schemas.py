#!/usr/bin/env python3
"""Write imdrive_ros/bag/schemas.py: the ros2msg schema text and RIHS01 type hash of every
contract type (imdrive_ros/topics.py: TYPES) as rosbags' ROS 2 Jazzy typestore gives them,
so that writing a bag does not load the typestore (rosbags' import and the store cost
about 0.3 s of `imdrive simulate` here). tests/test_bag.py checks the file against the
typestore; rerun this after adding a type to the contract.

    .venv/bin/python scripts/make_schemas.py
"""

from __future__ import annotations

from pathlib import Path

from imdrive_ros import topics as T
from imdrive_ros.wire import typestore

OUT = Path(__file__).resolve().parents[1] / "imdrive_ros" / "bag" / "schemas.py"


def main() -> None:
    ts = typestore()
    lines = [
        '"""The contract types\' schemas as rosbags\' ROS 2 Jazzy typestore gives them (written by',
        "scripts/make_schemas.py; tests/test_bag.py checks them): msgtype -> (encoding, schema",
        'text, RIHS01 hash). Writing a bag reads these instead of loading the typestore."""',
        "",
        "SCHEMAS: dict[str, tuple[str, str, str]] = {",
    ]
    for msgtype in sorted(set(T.TYPES.values())):
        msgdef, _ = ts.generate_msgdef(msgtype, ros_version=2)
        enc = "ros2idl" if msgdef.startswith("=" * 80 + "\nIDL: ") else "ros2msg"
        lines.append(f"    {msgtype!r}: (")
        lines.append(f"        {enc!r},")
        lines.append(f"        {msgdef!r},")
        lines.append(f"        {ts.hash_rihs01(msgtype)!r},")
        lines.append("    ),")
    lines.append("}")
    OUT.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"written: {OUT}")


if __name__ == "__main__":
    main()
