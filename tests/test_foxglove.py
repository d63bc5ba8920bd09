"""MCAP export for Foxglove: the file read back with the ``mcap`` reader agrees with the run.

The protobuf messages (foxglove-sdk's well-known schemas) are decoded through the schema each
file carries (its FileDescriptorSet) with the small wire-format reader below: no protobuf
package is needed, and the field numbers come from the file, not from this test.
"""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader
from typer.testing import CliRunner

from formationlab import foxglove as fx
from formationlab.cli import app

ROOT = Path(__file__).resolve().parent.parent


# --------------------------------------------------------------------------- protobuf reading


class Protobuf:
    """The messages of a FileDescriptorSet (the schema an MCAP channel carries), parsed by
    google.protobuf; a message reads back as a dict (its repeated fields always present)."""

    def __init__(self, descriptor_set: bytes):
        from google.protobuf import descriptor_pb2, descriptor_pool

        self.pool = descriptor_pool.DescriptorPool()
        for file in descriptor_pb2.FileDescriptorSet.FromString(descriptor_set).file:
            self.pool.Add(file)

    def decode(self, name: str, buf: bytes) -> dict[str, Any]:
        from google.protobuf import message_factory

        kind = message_factory.GetMessageClass(self.pool.FindMessageTypeByName(name))
        return _as_dict(kind.FromString(buf))


def _as_dict(message: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for field in message.DESCRIPTOR.fields:
        value = getattr(message, field.name)
        nested = field.type == field.TYPE_MESSAGE
        if field.is_repeated:
            out[field.name] = [_as_dict(v) for v in value] if nested else list(value)
        elif nested:
            if message.HasField(field.name):
                out[field.name] = _as_dict(value)
        elif field.has_presence and not message.HasField(field.name):
            continue
        elif value != field.default_value:  # proto3: a zero is not on the wire
            out[field.name] = value
    return out


def _get(message: dict[str, Any], *path: str, default: Any = 0.0) -> Any:
    """A field of a decoded message; protobuf leaves zeros and empty fields out."""
    for key in path:
        if not isinstance(message, dict) or key not in message:
            return default
        message = message[key]
    return message


# --------------------------------------------------------------------------- fixtures


def _scenario():
    """A short door crossing with a plan switch and a timed event inside its 5 s."""
    from formationlab.catalogue import get_scenario

    return get_scenario("door-crossing").with_overrides({
        "integration.duration": 5.0,
        "plan.1.trigger.kind": "time",
        "plan.1.trigger.at": 1.5,
        "plan.1.transition": 2.0,
        "events": [{"at": 2.0, "set": {"law.kg": 2.0}}],
    })  # fmt: skip


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    from formationlab.simulation import simulate

    return simulate(_scenario()).save(tmp_path_factory.mktemp("fox") / "run")


@pytest.fixture(scope="module")
def exported(run_dir) -> fx.ExportSummary:
    return fx.export_run(run_dir)


class McapFile:
    """An MCAP file read back: its summary, its messages in file order, its schemas."""

    def __init__(self, path: Path):
        with open(path, "rb") as stream:
            reader = make_reader(stream)
            self.header = reader.get_header()
            self.summary = reader.get_summary()
            self.messages = [
                (channel.topic, message.log_time, bytes(message.data))
                for _, channel, message in reader.iter_messages(log_time_order=False)
            ]
            self.metadata = {m.name: m.metadata for m in reader.iter_metadata()}
            self.attachments = {a.name: bytes(a.data) for a in reader.iter_attachments()}
        self.schema = {
            channel.topic: self.summary.schemas[channel.schema_id]
            for channel in self.summary.channels.values()
        }
        self.encoding = {c.topic: c.message_encoding for c in self.summary.channels.values()}
        self._proto: dict[str, Protobuf] = {}

    def on(self, topic: str) -> list[tuple[int, bytes]]:
        return [(t, data) for name, t, data in self.messages if name == topic]

    def decoded(self, topic: str) -> list[tuple[int, Any]]:
        schema = self.schema[topic]
        if schema.encoding == "jsonschema":
            return [(t, json.loads(data)) for t, data in self.on(topic)]
        assert schema.encoding == "protobuf"
        if topic not in self._proto:
            self._proto[topic] = Protobuf(schema.data)
        proto = self._proto[topic]
        return [(t, proto.decode(schema.name, data)) for t, data in self.on(topic)]


@pytest.fixture(scope="module")
def mcap_file(exported) -> McapFile:
    return McapFile(exported.path)


@pytest.fixture(scope="module")
def table(run_dir) -> dict[str, np.ndarray]:
    """trajectory.parquet's columns, read straight from the file."""
    data = pq.read_table(run_dir / "trajectory.parquet")
    return {name: data.column(name).to_numpy() for name in data.column_names}


def _n_robots(table) -> int:
    return int(table["robot"].max())


# --------------------------------------------------------------------------- the decoder


def test_the_protobuf_reader_reads_what_the_sdk_encodes():
    """The test's decoder agrees with foxglove-sdk's encoder (so the checks below are real)."""
    from foxglove.messages import FrameTransform, Quaternion, Timestamp, Vector3

    msg = FrameTransform(
        timestamp=Timestamp(3, 25), parent_frame_id="map", child_frame_id="robot_2",
        translation=Vector3(x=1.5, y=-2.0, z=0.0), rotation=Quaternion(x=0, y=0, z=0.6, w=0.8),
    )  # fmt: skip
    proto = Protobuf(FrameTransform.get_schema().data)
    got = proto.decode("foxglove.FrameTransform", msg.encode())
    assert got["parent_frame_id"] == "map" and got["child_frame_id"] == "robot_2"
    assert _stamp_ns(got) == 3_000_000_025
    assert [_get(got, "translation", k) for k in "xyz"] == [1.5, -2.0, 0.0]
    assert [_get(got, "rotation", k) for k in "xyzw"] == [0.0, 0.0, 0.6, 0.8]


def _stamp_ns(message: dict[str, Any]) -> int:
    stamp = message.get("timestamp") or {}
    sec = stamp.get("seconds", stamp.get("sec", 0))
    nsec = stamp.get("nanos", stamp.get("nsec", 0))
    return int(sec) * 1_000_000_000 + int(nsec)


# --------------------------------------------------------------------------- the file


def test_every_topic_is_present_with_foxglove_schemas(mcap_file, table):
    n = _n_robots(table)
    expected = fx.topics(n)
    assert set(mcap_file.schema) == set(expected)
    for topic, name in expected.items():
        schema = mcap_file.schema[topic]
        assert schema.name == name, topic
        if name.startswith("foxglove."):
            assert (schema.encoding, mcap_file.encoding[topic]) == ("protobuf", "protobuf")
        else:
            assert (schema.encoding, mcap_file.encoding[topic]) == ("jsonschema", "json")
            assert json.loads(schema.data)["title"] == name
    assert mcap_file.header.library.startswith("foxglove-sdk")
    assert mcap_file.metadata["formationlab"]["scenario"] == "door-crossing"
    assert b"door-crossing" in mcap_file.attachments["scenario.yaml"]


def test_message_counts_are_ticks_times_robots(mcap_file, table, exported):
    n = _n_robots(table)
    t = np.unique(table["t"])
    rows = len(t)
    counts = mcap_file.summary.statistics.channel_message_counts
    by_topic = {c.topic: counts[c.id] for c in mcap_file.summary.channels.values()}
    assert by_topic["/tf"] == rows * n
    assert sum(by_topic[f"/robot_{i}/state"] for i in range(1, n + 1)) == rows * n
    for topic in ("/formation", "/formation/frame", "/metrics", *(
        f"/robot_{i}/state" for i in range(1, n + 1)
    )):  # fmt: skip
        assert by_topic[topic] == rows, topic
    keyframes = len(fx.keyframe_rows(t))
    assert by_topic["/world"] == by_topic["/robots"] == keyframes == 6  # t = 0, 1, …, 5 s
    assert by_topic["/events"] == 4  # start, switch 1, event 1, end
    assert by_topic == exported.messages


def test_timestamps_are_monotone_and_the_parquet_times(mcap_file, table):
    n = _n_robots(table)
    times = np.array([t for _, t, _ in mcap_file.messages])
    assert np.all(np.diff(times) >= 0), "messages are written in time order"
    want = np.rint(table["t"] * 1e9).astype(np.int64)  # one per robot per row, as /tf
    tf = mcap_file.decoded("/tf")
    assert [t for t, _ in tf] == want.tolist()
    assert [_stamp_ns(m) for _, m in tf] == want.tolist()
    rows = want[::n].tolist()
    for topic in ("/metrics", "/formation", "/formation/frame", "/robot_3/state"):
        assert [t for t, _ in mcap_file.on(topic)] == rows, topic
    summary = mcap_file.summary.statistics
    assert (summary.message_start_time, summary.message_end_time) == (0, 5_000_000_000)


def test_robot_poses_are_the_parquet_rows(mcap_file, table):
    tf = [m for _, m in mcap_file.decoded("/tf")]
    assert [m["parent_frame_id"] for m in tf] == ["map"] * len(tf)
    assert [m["child_frame_id"] for m in tf] == [f"robot_{r}" for r in table["robot"]]
    x = np.array([_get(m, "translation", "x") for m in tf])
    y = np.array([_get(m, "translation", "y") for m in tf])
    z = np.array([_get(m, "translation", "z") for m in tf])
    q = np.array([[_get(m, "rotation", k) for k in "xyzw"] for m in tf])
    assert np.array_equal(x, table["x"]) and np.array_equal(y, table["y"])
    assert not z.any() and not q[:, :2].any()
    theta = table["theta"]
    np.testing.assert_allclose(q[:, 2], np.sin(theta / 2), rtol=0, atol=1e-15)
    np.testing.assert_allclose(q[:, 3], np.cos(theta / 2), rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, rtol=0, atol=1e-15)
    yaw = 2 * np.arctan2(q[:, 2], q[:, 3])
    np.testing.assert_allclose(np.angle(np.exp(1j * (yaw - theta))), 0.0, atol=1e-12)


def test_time_series_are_the_parquet_values(mcap_file, table):
    n = _n_robots(table)
    for robot in (1, n):
        rows = table["robot"] == robot
        state = [m for _, m in mcap_file.decoded(f"/robot_{robot}/state")]
        for name in ("x", "y", "theta", "v", "omega", "F", "tau", "nu_x", "nu_y", "clearance"):
            assert np.array_equal([s[name] for s in state], table[name][rows]), name
        error = np.hypot(table["hx"] - table["hx_d"], table["hy"] - table["hy_d"])[rows]
        np.testing.assert_allclose([s["error"] for s in state], error, rtol=1e-14, atol=0)
    team = [m for _, m in mcap_file.decoded("/metrics")]
    sq = ((table["hx"] - table["hx_d"]) ** 2 + (table["hy"] - table["hy_d"]) ** 2).reshape(-1, n)
    np.testing.assert_allclose([m["formation_error"] for m in team], np.sqrt(sq.mean(axis=1)),
                               rtol=1e-12, atol=1e-15)  # fmt: skip
    assert all(m["shape_error"] >= 0 for m in team)


def test_events_are_log_messages_at_the_times_they_happened(mcap_file, run_dir):
    world = json.loads((run_dir / "world.json").read_text())
    fired = world["plan"][0]["fired_at_s"]
    logs = mcap_file.decoded("/events")
    texts = [m["message"] for _, m in logs]
    assert texts[0].startswith("door-crossing: 5 robots, coupled law")
    assert texts[1].startswith("switch 1 fired: at t ≥ 1.5 s → formation half_angle_deg=15.0")
    assert texts[2] == "event 1 acted: set law.kg=2.0"
    assert texts[3].startswith("end of the run at t = 5 s")
    assert [t for t, _ in logs] == [0, round(fired * 1e9), 2_000_000_000, 5_000_000_000]
    assert [_stamp_ns(m) for _, m in logs] == [t for t, _ in logs]
    info = 2  # foxglove.Log.Level.INFO
    assert [m["level"] for _, m in logs] == [info] * 4
    assert {m["name"] for _, m in logs} == {"formationlab.run", "formationlab.plan",
                                            "formationlab.events"}  # fmt: skip


def test_world_scene_has_the_walls_and_the_door(mcap_file, run_dir):
    world = json.loads((run_dir / "world.json").read_text())
    (t0, first), *_ = mcap_file.decoded("/world")
    assert t0 == 0
    entities = {e["id"]: e for e in first["entities"]}
    assert set(entities) == {"wall:wall", "door:door"}
    assert {e["frame_id"] for e in entities.values()} == {"map"}
    wall = next(f for f in world["features"] if f["properties"]["kind"] == "wall")
    segments = wall["geometry"]["coordinates"]
    cubes = entities["wall:wall"]["cubes"]
    assert len(cubes) == len(segments) == 2  # the door's gap is left open
    for cube, ((x0, y0), (x1, y1)) in zip(cubes, segments, strict=True):
        centre = [_get(cube, "pose", "position", k) for k in "xy"]
        np.testing.assert_allclose(centre, [(x0 + x1) / 2, (y0 + y1) / 2], atol=1e-12)
        assert _get(cube, "size", "x") == pytest.approx(math.hypot(x1 - x0, y1 - y0) + 0.1)
    door = entities["door:door"]["lines"][0]["points"]
    door_xy = [[_get(p, "x"), _get(p, "y")] for p in door]
    assert door_xy == next(
        f["geometry"]["coordinates"] for f in world["features"] if f["properties"]["kind"] == "door"
    )


def test_robots_are_discs_locked_to_their_frames(mcap_file, table):
    n = _n_robots(table)
    (_, first), *_ = mcap_file.decoded("/robots")
    entities = first["entities"]
    assert [e["id"] for e in entities] == [f"robot_{i}" for i in range(1, n + 1)]
    assert [e["frame_id"] for e in entities] == [f"robot_{i}" for i in range(1, n + 1)]
    assert all(e["frame_locked"] for e in entities)
    for e in entities:
        (disc,), (arrow,), (hand,) = e["cylinders"], e["arrows"], e["spheres"]
        assert _get(disc, "size", "x") == _get(disc, "size", "y") == pytest.approx(0.6)  # r 0.3
        assert _get(arrow, "pose", "orientation", "w") == 1.0  # along the robot's +x
        # the unicycle's hand point is fixed L = 0.5 m ahead in its frame
        assert _get(hand, "pose", "position", "x") == pytest.approx(0.5, abs=1e-12)
        assert _get(hand, "pose", "position", "y") == pytest.approx(0.0, abs=1e-12)
    assert [e["texts"][0]["text"] for e in entities] == [str(i) for i in range(1, n + 1)]


def test_formation_edges_join_the_hand_points(mcap_file, table, run_dir):
    from formationlab.result import SimulationResult

    n = _n_robots(table)
    edges = SimulationResult.load(run_dir).edges
    hx, hy = table["hx"].reshape(-1, n), table["hy"].reshape(-1, n)
    formation = mcap_file.decoded("/formation")
    for k in (0, len(formation) // 2, len(formation) - 1):
        (entity,) = formation[k][1]["entities"]
        assert entity["id"] == "hand_points" and entity["frame_id"] == "map"
        (line,) = entity["lines"]
        points = [[_get(p, "x"), _get(p, "y")] for p in line["points"]]
        assert points == np.column_stack([hx[k], hy[k]]).tolist()
        assert line["indices"] == edges.reshape(-1).tolist()


def test_slots_are_written_when_the_shape_changes(mcap_file, run_dir):
    """Slots in the formation frame: through the 2 s morph, otherwise at keyframes only; the
    last message at any time holds the shape of that time."""
    from formationlab.result import SimulationResult

    result = SimulationResult.load(run_dir)
    offsets = fx.slot_offsets(result)
    slots = mcap_file.decoded("/formation/slots")
    times = np.array([t for t, _ in slots]) / 1e9
    keyframes = result.t[fx.keyframe_rows(result.t)]
    morph = (times >= 1.5) & (times <= 3.5)
    assert morph.sum() >= 150  # most rows of the morph (100 rows/s)
    assert set(times[~morph].tolist()) == set(keyframes[(keyframes < 1.5) | (keyframes > 3.5)])
    for k in range(0, result.n_rows, 7):
        last = int(np.searchsorted(times, result.t[k], side="right")) - 1
        (entity,) = slots[last][1]["entities"]
        assert entity["frame_id"] == "formation" and entity["frame_locked"]
        got = [[_get(s, "pose", "position", "x"), _get(s, "pose", "position", "y")]
               for s in entity["spheres"]]  # fmt: skip
        np.testing.assert_allclose(got, offsets[k], atol=1e-6)
    frames = [m for _, m in mcap_file.decoded("/formation/frame")]
    assert {m["child_frame_id"] for m in frames} == {"formation"}
    np.testing.assert_array_equal([_get(m, "translation", "x") for m in frames], result.frame[:, 0])


# --------------------------------------------------------------------------- options


def test_every_keeps_one_row_in_k(run_dir, tmp_path):
    summary = fx.export_run(run_dir, tmp_path / "ten.mcap", every=10)
    assert summary.messages["/tf"] == 51 * 5  # rows 0, 10, …, 500
    assert summary.messages["/events"] == 4  # events keep their own times
    times = [t for _, t, _ in McapFile(summary.path).messages]
    assert times == sorted(times)


def test_a_failed_export_leaves_no_file(run_dir, tmp_path, monkeypatch):
    target = tmp_path / "x.mcap"

    def broken(*args, **kwargs):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(fx, "_log_rows", broken)
    with pytest.raises(RuntimeError, match="disk on fire"):
        fx.export_run(run_dir, target)
    assert list(tmp_path.iterdir()) == []


def test_layout_file_is_the_shipped_layout():
    shipped = json.loads((ROOT / "docs" / "foxglove-layout.json").read_text(encoding="utf-8"))
    assert shipped == fx.layout()
    panels = shipped["configById"]

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(shipped["layout"])) == sorted(panels)
    topics = fx.topics(5)
    for key, config in panels.items():
        for path in config.get("paths", []):
            topic, _, field = path["value"].partition(".")
            assert topic in topics, (key, path)
            assert field in fx.ROBOT_FIELDS + fx.TEAM_FIELDS, (key, path)
    assert set(panels["3D!formationlab"]["topics"]) <= set(topics)
    assert panels["3D!formationlab"]["followTf"] == "map"
    assert panels["RosOut!events"]["topicToRender"] == "/events"


# --------------------------------------------------------------------------- the command line


def invoke(*args: str):
    return CliRunner().invoke(app, list(args), catch_exceptions=False)


def test_export_command_writes_run_mcap_into_the_run_folder(run_dir, tmp_path):
    import shutil

    folder = tmp_path / "copy"
    shutil.copytree(run_dir, folder)
    res = invoke("export", str(folder), "--to", "mcap")
    assert res.exit_code == 0, res.stderr
    assert res.stdout.startswith(f"wrote {folder / 'run.mcap'}")
    assert McapFile(folder / "run.mcap").summary.statistics.message_count > 0
    assert sorted(p.name for p in folder.iterdir() if p.name.startswith(".")) == []


def _bad_inputs(run_dir: Path, tmp_path: Path) -> list[tuple[list[str], str, Path]]:
    """(arguments, part of the error line, a file that must not exist)."""
    (tmp_path / "empty").mkdir()
    (tmp_path / "plain").write_text("not a folder")
    corrupt = tmp_path / "corrupt"
    corrupt.mkdir()
    (corrupt / "scenario.yaml").write_text((run_dir / "scenario.yaml").read_text())
    (corrupt / "trajectory.parquet").write_bytes(b"PAR1 not really")
    good = str(run_dir)
    out = tmp_path / "out.mcap"
    return [
        ([str(tmp_path / "missing"), "--out", str(out)], "RUN_DIR: got", out),
        ([str(tmp_path / "empty")], "(it has no trajectory.parquet)", tmp_path / "empty/run.mcap"),
        ([str(tmp_path / "plain"), "--out", str(out)], "(it is a file)", out),
        ([str(corrupt)], "RUN_DIR: got", corrupt / "run.mcap"),
        ([good, "--to", "mcp", "--out", str(out)], "did you mean 'mcap'?", out),
        ([good, "--to", "csv", "--out", str(out)], "--to: got 'csv', expected one of mcap", out),
        ([good, "--every", "0", "--out", str(out)], "--every: got 0", out),
        ([good, "--out", "/proc/formationlab.mcap"], "--out: got", Path("/proc/formationlab.mcap")),
        ([good, "--out", str(tmp_path / "plain" / "x.mcap")], "--out: got", out),
        ([good, "--out", str(tmp_path)], "--out: got", out),
    ]


def test_export_bad_input_is_one_line_exit_2_and_no_file(run_dir, tmp_path):
    before = sorted(p.name for p in run_dir.iterdir())
    for args, needle, absent in _bad_inputs(run_dir, tmp_path):
        res = invoke("export", *args)
        assert res.exit_code == 2, (args, res.stdout, res.stderr)
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), (args, res.stderr)
        assert needle in lines[0], (args, lines[0])
        assert "Traceback" not in res.stdout + res.stderr
        assert not absent.exists(), args
        assert not list(tmp_path.glob("**/*.mcap")) and not list(tmp_path.glob("**/.*tmp*"))
    assert sorted(p.name for p in run_dir.iterdir()) == before


def test_a_failed_export_keeps_the_previous_file(run_dir, tmp_path):
    corrupt = tmp_path / "corrupt"
    corrupt.mkdir()
    (corrupt / "scenario.yaml").write_text("name: x\n")
    (corrupt / "trajectory.parquet").write_bytes(b"garbage")
    previous = tmp_path / "kept.mcap"
    previous.write_bytes(b"an earlier export")
    res = invoke("export", str(corrupt), "--out", str(previous))
    assert res.exit_code == 2
    assert previous.read_bytes() == b"an earlier export"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["corrupt", "kept.mcap"]


def test_run_mcap_writes_the_file_beside_the_run_and_a_later_run_removes_it(tmp_path):
    from formationlab.cli import _RUN_FILES

    assert fx.MCAP_FILE in _RUN_FILES
    out = tmp_path / "run"
    short = ["--set", "integration.duration=1", "--no-plots", "-q", "--out", str(out)]
    res = invoke("run", "line-forward", *short, "--mcap")
    assert res.exit_code == 0, res.stderr
    assert f"mcap: {out / 'run.mcap'}" in res.stdout
    written = McapFile(out / "run.mcap")
    assert written.summary.statistics.channel_message_counts  # read back
    tf = [c for c in written.summary.channels.values() if c.topic == "/tf"]
    assert written.summary.statistics.channel_message_counts[tf[0].id] == 101 * 5
    assert invoke("run", "line-forward", *short).exit_code == 0
    assert not (out / "run.mcap").exists()


# --------------------------------------------------------------------------- live


class FoxgloveClient:
    """A Foxglove WebSocket client (the protocol's JSON control messages and binary
    message-data frames), enough to see what a live stream sends."""

    def __init__(self, url: str):
        import websocket  # websocket-client

        self.ws = websocket.create_connection(url, subprotocols=["foxglove.sdk.v1"], timeout=5)
        self.channels: dict[str, dict[str, Any]] = {}
        self.info = json.loads(self.ws.recv())
        self._next = 1
        self.subscribed: dict[int, str] = {}

    def read_advertised(self, topics: set[str]) -> None:
        while not topics <= set(self.channels):
            message = json.loads(self.ws.recv())
            if message["op"] == "advertise":
                self.channels.update({c["topic"]: c for c in message["channels"]})
            elif message["op"] == "unadvertise":
                gone = set(message["channelIds"])
                self.channels = {t: c for t, c in self.channels.items() if c["id"] not in gone}

    def subscribe(self, *topics: str) -> None:
        subscriptions = []
        for topic in topics:
            self.subscribed[self._next] = topic
            subscriptions.append({"id": self._next, "channelId": self.channels[topic]["id"]})
            self._next += 1
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    def messages(self, count: int, timeout: float = 5.0) -> list[tuple[str, int, bytes]]:
        """The next ``count`` messages received, (topic, log time, payload), or fewer if
        ``timeout`` seconds pass first."""
        import websocket

        got: list[tuple[str, int, bytes]] = []
        self.ws.settimeout(timeout)
        try:
            while len(got) < count:
                frame = self.ws.recv()
                if isinstance(frame, str):
                    continue  # control messages (advertise, …)
                assert frame[0] == 1  # MessageData
                subscription, log_time = struct.unpack_from("<IQ", frame, 1)
                got.append((self.subscribed[subscription], log_time, bytes(frame[13:])))
        except websocket.WebSocketTimeoutException:
            pass
        return got

    def close(self) -> None:
        self.ws.close()


@pytest.fixture
def live():
    stream = fx.LiveStream(port=0)
    yield stream
    stream.close()


def test_a_live_session_streams_the_topics_to_a_websocket_client(live):
    import base64

    from formationlab.session import Session

    session = Session("door-crossing")
    assert live.publish(session, session.advance(1)) == 1
    client = FoxgloveClient(live.url)
    try:
        assert client.info["op"] == "serverInfo" and client.info["name"] == "formationlab"
        client.read_advertised(set(fx.topics(5)))
        assert {t: c["schemaName"] for t, c in client.channels.items()} == fx.topics(5)
        client.subscribe("/tf", "/metrics")
        got: list = []
        complete: list[int] = []
        for _ in range(40):  # until the subscription is in place on the server's side
            live.publish(session, session.advance(10))  # 5 rows, one per 20 ms
            got += client.messages(30, timeout=0.25)  # a row: 5 robots' /tf and the team's
            times = [t for _, t, _ in got]
            complete = [t for t in sorted(set(times)) if times.count(t) == 6]
            if complete:
                break
    finally:
        client.close()
    logged = session.logged()
    proto = Protobuf(base64.b64decode(client.channels["/tf"]["schema"]))
    tf = [(t, proto.decode("foxglove.FrameTransform", data)) for topic, t, data in got
          if topic == "/tf" and t == complete[0]]  # fmt: skip
    metrics = [(t, json.loads(data)) for topic, t, data in got
               if topic == "/metrics" and t == complete[0]]  # fmt: skip
    assert len(tf) == 5 and len(metrics) == 1
    assert [t for _, t, _ in got] == sorted(t for _, t, _ in got)
    row = int(np.searchsorted(logged.t, tf[0][0] / 1e9 - 1e-12))
    assert tf[0][0] == round(logged.t[row] * 1e9) and metrics[0][0] == tf[0][0]
    log = logged.log[row]
    for i, (t, message) in enumerate(tf):
        assert t == tf[0][0] == _stamp_ns(message) and message["child_frame_id"] == f"robot_{i + 1}"
        assert _get(message, "translation", "x") == log[i, 0]
        assert _get(message, "translation", "y") == log[i, 1]
        assert _get(message, "rotation", "z") == pytest.approx(np.sin(log[i, 2] / 2), abs=1e-15)
    err = log[:, 9:11] - log[:, 13:15]
    assert metrics[0][1]["formation_error"] == pytest.approx(np.sqrt((err**2).sum(1).mean()))


def test_a_reset_session_starts_the_stream_again_later_in_time(live):
    from formationlab.session import Session

    session = Session("line-forward")
    live.publish(session, session.advance(150))  # to t = 1.49 s
    session.reset()
    assert live.publish(session, session.advance(3)) == 2  # t = 0 and 0.02 s, as t = 2, 2.02
    assert live._offset == 2.0 and live._end == pytest.approx(2.02)
    other = Session("column-forward")
    live.publish(other, other.advance(1))
    assert live._session is other and live._offset == 3.0


def test_the_dashboard_page_streams_what_it_runs():
    from formationlab.dashboard.app import DashboardApp

    class Recorder:
        def __init__(self):
            self.published, self.notes = [], []

        def publish(self, session, chunk):
            self.published.append((session, len(chunk.t)))

        def note(self, session, text):
            self.notes.append(text)

    stream = Recorder()
    app = DashboardApp("line-forward", stream=stream)
    app.step()
    app.change("law.kg", 2.0)
    assert stream.published == [(app.session, 1)]
    assert stream.notes == ["set law.kg=2.0 (acts at t = 0.01 s)"]


def test_dashboard_foxglove_bad_port_is_one_line_exit_2(live):
    res = invoke("dashboard", "--foxglove", "--foxglove-port", "70000", "--no-browser")
    assert res.exit_code == 2
    assert res.stderr.strip().splitlines() == [
        "error: --foxglove-port: got 70000, expected a port number 0 to 65535"
    ]
    with pytest.raises(fx.ConfigError, match=r"--foxglove-port: got .*expected a free port"):
        fx.LiveStream(port=live.port)


def test_a_diverged_run_with_contacts_logs_them_and_writes_null_for_non_finite(tmp_path):
    from formationlab.result import SimulationResult

    log = np.zeros((4, 2, 19))
    log[:, 1, 0] = 2.0
    log[3, 0, [0, 9]] = np.nan  # the row the engine stopped at
    gap = np.array([[1.0, 1.0], [-0.1, 1.0], [0.5, 1.0], [np.nan, 1.0]])
    result = SimulationResult(
        t=[0.0, 0.1, 0.2, 0.3], log=log, frame=np.zeros((4, 9)), radius=[0.3, 0.3],
        edges=np.array([[0, 1]]), diverged=True, diverged_at=0.3, switch_times=[],
        scenario={"name": "bad"}, world={"features": []}, clearance=gap,
    )  # fmt: skip
    fx.write_mcap(result, tmp_path / "bad.mcap")
    read = McapFile(tmp_path / "bad.mcap")
    logs = [(t, m) for t, m in read.decoded("/events")]
    levels = {m["message"].split(" (")[0]: m.get("level", 0) for _, m in logs}
    assert levels["robot 1 touches the world"] == 3  # WARNING
    assert levels["the team diverged at t = 0.3 s"] == 4  # ERROR
    assert [t for t, _ in logs] == sorted(t for t, _ in logs)
    state = [m for _, m in read.decoded("/robot_1/state")]
    assert state[3]["x"] is None and state[3]["clearance"] is None and state[2]["x"] == 0
    assert [m["formation_error"] for _, m in read.decoded("/metrics")][3] is None
    assert read.decoded("/robots")[0][1]["entities"][0]["spheres"] == []  # hand point moves
    (entity,) = read.decoded("/formation")[0][1]["entities"]
    assert len(entity["spheres"]) == 2  # so it is drawn with the formation, every row
