"""Integrity on read (issue 14): every CRC present is verified, message counts are compared
with the MCAP statistics and metadata.yaml, the copies of imdrive.params must agree, and
every malformed field is one line naming the file, the key and what was expected — never
a traceback, never a shortened bag that passes. The reproductions of issue 14 are here,
each as a test, on a bag of this writer (every CRC) and on a sample bag written by
rosbags (no CRC at all, so framing, chunk-index and count checks have to catch it).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from imdrive_ros import topics as T
from imdrive_ros import wire
from imdrive_ros.bag import BagError, BagWriter, mcapio, read_bag
from imdrive_ros.bag.cli import main as bag_main

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "bags" / "S1short"
PARAMS = (
    "/**:\n  ros__parameters:\n"
    "    motor: {R_s: 1.54, R_r: 1.294, L_s: 0.1004, L_r: 0.0969, L_m: 0.0915, n_p: 2,"
    " J: 0.015, B: 0.002}\n    drive: {T_s: 1.0e-4}\n    inverter: {V_dc: 320.0}\n"
)
SCENARIO = "speed:\n  - {t: 0.0, w_m_ref: 100.0}\nload: []\nseed: 7\n"
N, STEP = 1000, 100_000


def current(k: int) -> tuple[float, float, float]:
    return (10.0 * np.sin(0.01 * k), -5.0, 5.0 - 10.0 * np.sin(0.01 * k))


def make_bag(path: Path, compression: str = "zstd", chunk_size: int = 8192) -> Path:
    with BagWriter(path, PARAMS, SCENARIO, chunk_size=chunk_size, compression=compression) as w:
        for k in range(N):
            t = k * STEP
            w.write(T.PHASE_CURRENTS, t, wire.cdr_vector3_stamped(t, T.FRAME_ABC, *current(k)))
            w.write(T.VOLTAGE_COMMAND, t, wire.cdr_vector3_stamped(t, T.FRAME_ABC, k, -k, 0.0))
            w.write(T.MOTOR_JOINT_STATE, t, wire.cdr_joint_state(t, "rotor", 0.0, 1.0 * k, 2.0))
            w.write(T.CLOCK, t, wire.cdr_clock(t))
            if k % 300 == 0:
                w.write(T.EST_HEALTH, t, wire.health_message(t, k > 0, "ok" if k else "waiting"))
    return path


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("pristine")
    return {
        "ours": make_bag(root / "ours"),
        "plain": make_bag(root / "plain", compression=""),
        "sample": SAMPLE,
    }


@pytest.fixture
def copy(pristine, tmp_path):
    made = []

    def make(kind: str) -> tuple[Path, Path]:
        made.append(kind)
        dst = tmp_path / f"{kind}_{len(made)}"
        shutil.copytree(pristine[kind], dst)
        return dst, next(dst.glob("*.mcap"))

    return make


def edit_metadata(bag: Path, fn) -> None:
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())
    fn(doc["rosbag2_bagfile_information"])
    (bag / "metadata.yaml").write_text(yaml.safe_dump(doc))


def patch(f: Path, offset: int, new: bytes) -> None:
    data = bytearray(f.read_bytes())
    data[offset : offset + len(new)] = new
    f.write_bytes(bytes(data))


def refused(bag: Path, *parts: str, accept_partial=False) -> str:
    """read_bag and ``imdrive bag info`` refuse ``bag`` with one line holding ``parts``."""
    with pytest.raises(BagError) as ei:
        read_bag(bag, accept_partial=accept_partial)
    msg = str(ei.value)
    assert "\n" not in msg, msg
    for p in parts:
        assert p in msg, (p, msg)
    return msg


def cli_refuses(bag: Path, capsys, *parts: str) -> None:
    assert bag_main(["info", str(bag)]) == 2
    out = capsys.readouterr()
    lines = out.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("imdrive bag info: "), out.err
    assert "Traceback" not in out.err + out.out
    for p in parts:
        assert p in lines[0], (p, lines[0])


def same_data(a, b) -> bool:
    return (a.params_text, a.scenario_text, list(a.topics)) == (
        b.params_text,
        b.scenario_text,
        list(b.topics),
    ) and all(
        np.array_equal(x.t_ns, y.t_ns)
        and np.array_equal(x.log_ns, y.log_ns)
        and all(x.fields[k].tobytes() == y.fields[k].tobytes() for k in x.fields)
        for x, y in zip(a.topics.values(), b.topics.values())
    )


# ------------------------------------------------------ issue 14, reproductions 1-3
def test_1_bagfile_information_not_a_mapping(copy, capsys):
    bag, _ = copy("sample")
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: hello\n")
    refused(bag, "metadata.yaml", "rosbag2_bagfile_information", "a string", "expected a mapping")
    cli_refuses(bag, capsys, "rosbag2_bagfile_information")


@pytest.mark.parametrize("value", [1, 2.5, ["a"], {"motor": 1}, True])
def test_2_params_not_a_string(copy, capsys, value):
    bag, _ = copy("sample")
    edit_metadata(bag, lambda i: i["custom_data"].__setitem__("imdrive.params", value))
    refused(bag, "metadata.yaml", "custom_data", "imdrive.params", "expected a string")
    cli_refuses(bag, capsys, "imdrive.params")


def test_2b_custom_data_not_a_mapping_and_imdrive_yaml_values(copy):
    bag, _ = copy("ours")
    edit_metadata(bag, lambda i: i.__setitem__("custom_data", "p: 1"))
    refused(bag, "metadata.yaml: custom_data is a string, expected a mapping")
    bag, _ = copy("sample")
    edit_metadata(bag, lambda i: i.pop("custom_data"))
    (bag / "imdrive.yaml").write_text(yaml.safe_dump({"imdrive.scenario": 7}))
    refused(bag, "imdrive.yaml", "imdrive.scenario is int 7, expected a string")


def test_3_imdrive_yaml_not_utf8(copy, capsys):
    bag, _ = copy("sample")
    edit_metadata(bag, lambda i: i.pop("custom_data"))
    (bag / "imdrive.yaml").write_bytes(b"\xff\xfe x")
    refused(bag, "imdrive.yaml", "not UTF-8", "0xff")
    cli_refuses(bag, capsys, "imdrive.yaml")
    (bag / "imdrive.yaml").write_text("imdrive.params: [unclosed\n")
    refused(bag, "imdrive.yaml", "not valid YAML")


@pytest.mark.parametrize(
    "field,value,expected",
    [
        ("topics_with_message_count", {"a": 1}, "expected a list"),
        ("message_count", -3, "expected an integer >= 0"),
        ("relative_file_paths", "S1short.mcap", "expected a list of file names"),
        ("storage_identifier", "sqlite3", "expected 'mcap'"),
    ],
)
def test_malformed_metadata_fields_name_the_key(copy, capsys, field, value, expected):
    bag, _ = copy("sample")
    edit_metadata(bag, lambda i: i.__setitem__(field, value))
    refused(bag, "metadata.yaml", field, expected)
    cli_refuses(bag, capsys, field)


def test_malformed_topic_entry_names_its_index(copy):
    bag, _ = copy("sample")
    edit_metadata(
        bag, lambda i: i["topics_with_message_count"][3].__setitem__("message_count", "x")
    )
    refused(bag, "topics_with_message_count[3].message_count is a string, expected an integer")
    edit_metadata(bag, lambda i: i["topics_with_message_count"][2].pop("topic_metadata"))
    refused(bag, "topics_with_message_count[2].topic_metadata is empty, expected a mapping")


# ------------------------------------------------ issue 14, reproduction 4: types
@pytest.mark.parametrize(
    "msgtype,raw",
    [
        ("std_msgs/msg/String", b"\x00\x01\x00\x00\x04\x00\x00\x00abc\x00"),
        ("geometry_msgs/msg/Vector3", b"\x00\x01\x00\x00" + bytes(24)),
        (T.JOINT_STATE, wire.cdr_joint_state(0, "rotor", 1.0, 2.0, 3.0)),
    ],
)
def test_4_contract_topic_of_another_type(tmp_path, capsys, msgtype, raw):
    from imdrive_ros.analysis.inputs import CompareError, load_inputs

    with BagWriter(tmp_path / "b", PARAMS) as w:
        w.add_topic(T.PHASE_CURRENTS, msgtype)
        for k in range(50):
            w.write(T.PHASE_CURRENTS, k * STEP, raw)
            t = k * STEP
            w.write(T.VOLTAGE_COMMAND, t, wire.cdr_vector3_stamped(t, "abc", 1.0, -1.0, 0.0))
    refused(tmp_path / "b", T.PHASE_CURRENTS, msgtype, T.VECTOR3_STAMPED, "contract")
    cli_refuses(tmp_path / "b", capsys, T.PHASE_CURRENTS)
    with pytest.raises(CompareError, match=msgtype):  # not KeyError: 'x'
        load_inputs(tmp_path / "b")


def _schema_name_offsets(data: bytes, sc, name: bytes) -> list[int]:
    """Offsets of ``name`` inside the summary section."""
    out, i = [], data.find(name, sc.summary_start)
    while i >= 0:
        out.append(i)
        i = data.find(name, i + 1)
    return out


def test_4b_one_flipped_bit_in_a_schema_name_of_the_summary(copy):
    bag, f = copy("ours")
    data = f.read_bytes()
    (off,) = _schema_name_offsets(data, mcapio.scan(data), T.VECTOR3_STAMPED.encode())
    patch(f, off + 30, bytes([data[off + 30] ^ 0x01]))  # ...Vector3Stampec
    refused(bag, "summary CRC mismatch")
    bag, f = copy("sample")  # rosbags: no summary CRC; the copy in the first chunk differs
    data = f.read_bytes()
    (off,) = _schema_name_offsets(data, mcapio.scan(data), T.VECTOR3_STAMPED.encode())
    patch(f, off + 30, bytes([data[off + 30] ^ 0x01]))
    msg = refused(bag, "S1short.mcap")
    assert "differs between the data section and the summary" in msg or "contract" in msg


# --------------------------------------------- issue 14, reproduction 5: zeroed ranges
def test_5_zeroed_42_kB_of_a_chunk_never_passes(copy, capsys):
    bag, f = copy("sample")
    sc = mcapio.scan(f.read_bytes())
    c = sc.chunks[5]
    patch(f, c.data_pos + 1000, bytes(42_000))
    refused(bag, "S1short.mcap", "corrupted", "chunk at offset")
    cli_refuses(bag, capsys, "corrupted")
    d = read_bag(bag, accept_partial=True)  # the rest, loudly flagged
    assert d.problems and not d.integrity.ok
    expected = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    expected = {
        t["topic_metadata"]["name"]: t["message_count"]
        for t in expected["topics_with_message_count"]
    }
    lost = {k: td.count for k, td in d.topics.items() if td.count != expected[k]}
    assert len(lost) >= 13  # every topic with messages in that chunk: named, expected, found
    for topic, n in lost.items():
        assert f"{topic}: {n} messages read, the MCAP statistics say {expected[topic]}" in " ".join(
            d.problems
        )
        assert (
            f"{topic}: {n} messages in the .mcap files, metadata.yaml says {expected[topic]}"
            in (" ".join(d.problems))
        )
    assert bag_main(["info", "--accept-partial", str(bag)]) == 1
    out = capsys.readouterr()
    assert "PARTIAL BAG" in out.out and "PROBLEM:" in out.out and "PARTIAL:" in out.err


@pytest.mark.parametrize("kind", ["sample", "ours"])
def test_5b_zeroed_ranges_anywhere_are_refused_or_harmless(copy, kind):
    """42 kB (ours: 2 kB, the file is small) zeroed at 16 places: never a silent change."""
    bag, f = copy(kind)
    good = read_bag(bag)
    data = f.read_bytes()
    width = 42_000 if kind == "sample" else 2_000
    for start in np.linspace(0, len(data) - width, 16).astype(int):
        f.write_bytes(data[:start] + bytes(width) + data[start + width :])
        try:
            d = read_bag(bag)
        except BagError as exc:
            assert "\n" not in str(exc)
            continue
        assert same_data(d, good), start


def test_5c_zeroed_chunk_header_is_caught_by_the_index(copy):
    """What made `bag info` report 182 611 of 195 016 messages: a chunk whose header is
    gone reads as an empty chunk to the mcap package's indexed reader."""
    bag, f = copy("sample")
    c = mcapio.scan(f.read_bytes()).chunks[3]
    patch(f, c.pos + 9, bytes(28))  # start, end, sizes, crc of the chunk record
    refused(bag, "S1short.mcap", "disagrees with its index")


# ------------------------------------------------ issue 14, reproduction 6: bit flips
def test_6_a_bit_flip_that_makes_a_huge_current_is_a_crc_error(copy):
    bag, f = copy("plain")  # uncompressed chunks: the flip lands in the payload itself
    data = f.read_bytes()
    x = wire.cdr_vector3_stamped(100 * STEP, T.FRAME_ABC, *current(100))
    off = data.find(x)
    assert off > 0
    pos = off + len(x) - 24 + 7  # the top byte of the float64 x (8.41 A)
    patch(f, pos, bytes([data[pos] ^ 0x3F]))  # exponent bits: now about 1.6e154 A
    assert abs(wire.uncdr_vector3_stamped(f.read_bytes()[off : off + len(x)])[1]) > 1e150
    refused(bag, "CRC mismatch")
    d = read_bag(bag, accept_partial=True)
    assert any("CRC mismatch" in p for p in d.problems)
    assert np.abs(d.topics[T.PHASE_CURRENTS].fields["x"]).max() <= 10.0  # the chunk dropped
    assert d.topics[T.PHASE_CURRENTS].count < N


def test_6b_every_single_bit_flip_in_our_bag_is_caught(copy):
    """Every CRC is there: one flipped bit anywhere in the file is an error (seeded)."""
    bag, f = copy("ours")
    data = f.read_bytes()
    rng = np.random.default_rng(14)
    for pos in rng.choice(len(data), 120, replace=False):
        bit = 1 << int(rng.integers(8))
        f.write_bytes(data[:pos] + bytes([data[pos] ^ bit]) + data[pos + 1 :])
        with pytest.raises(BagError) as ei:
            read_bag(bag)
        assert "\n" not in str(ei.value)


def test_truncation_anywhere_is_refused_with_reindex(copy):
    bag, f = copy("ours")
    data = f.read_bytes()
    for cut in (0, 5, 8, 100, len(data) // 2, len(data) - 37, len(data) - 1):
        f.write_bytes(data[:cut])
        msg = refused(bag, "ours.mcap")
        assert "reindex" in msg, msg


# --------------------------------------------------------------- CRCs and counts
def test_data_section_crc_catches_a_damaged_message_index(copy):
    bag, f = copy("ours")
    data = f.read_bytes()
    sc = mcapio.scan(data)
    _, pos, _ = sc.chunks[2].indexes[0]
    patch(f, pos + 3, bytes([data[pos + 3] ^ 0x10]))  # a log time of the index
    refused(bag, "data-section CRC mismatch")
    d = read_bag(bag, accept_partial=True)
    assert d.problems == [
        f"{f}: data-section CRC mismatch: a record of the data section is corrupted",
        f"{f}: message records disagree with their index entries: corrupted; the records "
        "were read without the index",
    ]
    assert "general" in d.integrity.files[0].reader  # the index no longer proves the records
    assert same_data(d, read_bag(copy("ours")[0]))  # the messages themselves are sound


def test_summary_crc_catches_a_changed_count(copy):
    bag, f = copy("ours")
    data = f.read_bytes()
    sc = mcapio.scan(data)
    i = record_at(data, sc.summary_start, 0x0B)  # the statistics record
    patch(f, i + 9, (1).to_bytes(8, "little"))
    refused(bag, "summary CRC mismatch")


def record_at(data: bytes, start: int, opcode: int) -> int:
    """Offset of the first top-level record of ``opcode`` from ``start``."""
    pos = start
    while data[pos] != opcode:
        pos += 9 + int.from_bytes(data[pos + 1 : pos + 9], "little")
    return pos


def test_counts_are_checked_against_the_statistics(copy):
    bag, f = copy("sample")  # rosbags: no summary CRC, so a changed count is not caught there
    data = f.read_bytes()
    sc = mcapio.scan(data)
    stat = sc.statistics
    i = record_at(data, sc.summary_start, 0x0B)
    body = i + 9 + 8 + 2 + 4 + 4 + 4 + 4 + 8 + 8 + 4  # to the channel counts
    cid = next(iter(stat.channel_message_counts))
    assert int.from_bytes(data[body : body + 2], "little") == cid
    patch(f, body + 2, (15002).to_bytes(8, "little"))
    topic = mcapio.scan(f.read_bytes()).summary_channels[cid].topic
    refused(bag, topic, "15001 messages read, the MCAP statistics say 15002")


def test_counts_are_checked_against_metadata_yaml(copy, capsys):
    bag, _ = copy("ours")

    def more(i):
        t = next(
            t for t in i["topics_with_message_count"] if t["topic_metadata"]["name"] == T.CLOCK
        )
        t["message_count"] = N + 5

    edit_metadata(bag, more)
    refused(bag, T.CLOCK, f"{N} messages in the .mcap files, metadata.yaml says {N + 5}")
    cli_refuses(bag, capsys, T.CLOCK)
    d = read_bag(bag, accept_partial=True)
    assert len(d.problems) == 1 and d.topics[T.CLOCK].count == N
    bag, _ = copy("ours")
    edit_metadata(bag, lambda i: i.__setitem__("message_count", 7))
    refused(bag, "message_count 7, the .mcap files hold")


def test_a_topic_missing_from_the_mcap_or_from_metadata(copy):
    bag, _ = copy("ours")
    edit_metadata(
        bag,
        lambda i: i["topics_with_message_count"].append(
            {"topic_metadata": {"name": "/lost", "type": T.VECTOR3_STAMPED}, "message_count": 9}
        ),
    )
    refused(bag, "/lost", "metadata.yaml says 9 messages", "no such topic")
    bag, _ = copy("ours")
    edit_metadata(bag, lambda i: i["topics_with_message_count"].pop(0))
    refused(bag, T.PHASE_CURRENTS, "not in topics_with_message_count")


def test_a_listed_file_that_is_missing_or_unlisted(copy):
    bag, _ = copy("ours")
    edit_metadata(bag, lambda i: i["relative_file_paths"].append("ours_1.mcap"))
    refused(bag, "lists ours_1.mcap", "missing")
    bag, f = copy("ours")
    shutil.copy(f, bag / "extra.mcap")
    refused(bag, "extra.mcap: not listed in metadata.yaml")


# ------------------------------------------------------- the copies of the texts
def test_params_copies_must_agree(copy, capsys):
    bag, _ = copy("ours")
    (bag / "imdrive.yaml").write_text(
        yaml.safe_dump({"imdrive.params": PARAMS.replace("1.54", "1.55")})
    )
    refused(bag, "imdrive.params differs between metadata.yaml custom_data and imdrive.yaml")
    cli_refuses(bag, capsys, "differs")
    with pytest.raises(BagError, match="differs"):  # no accept_partial for that
        read_bag(bag, accept_partial=True)
    bag, _ = copy("sample")
    edit_metadata(bag, lambda i: i["custom_data"].__setitem__("imdrive.scenario", "scenario: {}\n"))
    refused(bag, "imdrive.scenario differs")


def test_the_mcap_metadata_record_is_a_copy_too(tmp_path):
    from mcap.writer import Writer

    bag = tmp_path / "b"
    bag.mkdir()
    with open(bag / "b.mcap", "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2")
        w.add_metadata("imdrive", {"imdrive.params": "p: 2\n"})
        w.finish()
    (bag / "metadata.yaml").write_text(
        yaml.safe_dump(
            {"rosbag2_bagfile_information": {"custom_data": {"imdrive.params": "p: 1\n"}}}
        )
    )
    refused(bag, "metadata.yaml custom_data", "MCAP metadata record 'imdrive' (b.mcap)")


# ------------------------------------------------------------ what info verified
def test_bag_info_says_what_it_verified(copy, capsys):
    bag, _ = copy("ours")
    assert bag_main(["info", str(bag)]) == 0
    out = capsys.readouterr().out
    n_chunks = len(mcapio.scan(next(bag.glob("*.mcap")).read_bytes()).chunks)
    assert f"{n_chunks} of {n_chunks} chunk CRCs verified; data-section CRC verified; " in out
    assert "summary CRC verified; read by the fast reader" in out
    assert "compared with the MCAP statistics and metadata.yaml: equal" in out
    assert (
        "imdrive.params: 4 copies agree (metadata.yaml custom_data, imdrive.yaml, MCAP metadata "
        "record 'imdrive' (ours.mcap), MCAP metadata record 'rosbag2' (ours.mcap) custom_data)"
    ) in out
    assert bag_main(["info", str(SAMPLE)]) == 0
    out = capsys.readouterr().out
    assert "0 of 16 chunk CRCs verified, 16 absent (0); data-section CRC absent (0)" in out
    assert "summary CRC absent (0)" in out and "written by rosbags" in out
    assert "(195016 messages) compared with the MCAP statistics and metadata.yaml: equal" in out
    assert "imdrive.params: 3 copies agree" in out


def test_not_a_bag_and_odd_files_are_one_line(tmp_path, capsys):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (tmp_path / "x" / "x.mcap").write_bytes(b"PK\x03\x04 a zip file")
    refused(tmp_path / "x", "not an MCAP file")
    cli_refuses(tmp_path / "x", capsys, "not an MCAP file")
    (tmp_path / "x" / "x.mcap").write_bytes(b"")
    refused(tmp_path / "x", "ends before its first record", "reindex")
    (tmp_path / "x" / "metadata.yaml").write_bytes(b"\x00\x01")
    cli_refuses(tmp_path / "x", capsys, "metadata.yaml")


def test_a_message_of_an_unknown_channel_is_refused(tmp_path):
    from mcap.writer import Writer

    bag = tmp_path / "b"
    bag.mkdir()
    with open(bag / "b.mcap", "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2")
        sid = w.register_schema(T.VECTOR3_STAMPED, "ros2msg", b"")
        c = w.register_channel(T.PHASE_CURRENTS, "cdr", sid)
        raw = wire.cdr_vector3_stamped(0, "abc", 1.0, 2.0, 3.0)
        w.add_message(c, log_time=0, data=raw, publish_time=0)
        w.add_message(99, log_time=1, data=raw, publish_time=1)  # no channel record
        w.finish()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    refused(bag, "b.mcap", "channel 99, which has no record")


def test_metadata_without_topic_list_is_read_and_says_not_checked(copy):
    """Bags written by hand elsewhere (tests/test_replay.py's foreign bag) list no topics."""
    bag, _ = copy("ours")
    edit_metadata(bag, lambda i: i.__setitem__("topics_with_message_count", []))
    d = read_bag(bag)
    assert d.integrity.ok and "lists no topics_with_message_count: not checked" in (
        d.integrity.counts
    )
    edit_metadata(bag, lambda i: i.__setitem__("message_count", 3))  # the total still counts
    refused(bag, "message_count 3, the .mcap files hold")


def test_a_type_in_metadata_yaml_other_than_the_mcap_is_refused(copy):
    bag, _ = copy("ours")

    def retype(i):
        t = next(
            t for t in i["topics_with_message_count"] if t["topic_metadata"]["name"] == T.CLOCK
        )
        t["topic_metadata"]["type"] = "std_msgs/msg/Header"

    edit_metadata(bag, retype)
    refused(bag, T.CLOCK, "std_msgs/msg/Header", T.CLOCK_TYPE)
