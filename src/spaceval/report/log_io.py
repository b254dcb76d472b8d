"""Run logs on disk: NPZ (exact arrays, for analysis) and MCAP (JSON messages, for Foxglove).

NPZ
---
One ``.npz`` per run: ``<stream>/t`` and ``<stream>/<signal>`` arrays for every stream of the
:class:`~spaceval.sim.runner.RunLog` (``plant``, ``control``, ``estimate/<name>``), ``<stream>/@rate_hz``,
and ``@meta`` (the metadata as JSON text). No pickles: read with ``allow_pickle=False``.
:func:`read_npz` rebuilds the RunLog exactly (bit-identical arrays).

MCAP
----
One ``.mcap`` per run, JSON message encoding with a ``jsonschema`` schema per channel (Foxglove reads
both), ``log_time`` = ``publish_time`` = sample time in ns from the run start. Channels:

============================  ============  ====================================================
channel                       stream        fields
============================  ============  ====================================================
``/state``                    plant         position, orientation (w, x, y, z), velocity, angular_velocity (body)
``/measurement``              plant         same as /state, from the sensor (+ ``sample_time``)
``/pose/true``, ``/pose/measured``  plant   ``foxglove.PoseInFrame`` (frame ``world``) for the 3D panel
``/wrench/applied``           plant         commanded, achieved, applied (body), saturated
``/thrusters``                plant         commands, forces [N]
``/disturbance/true``         plant         external, equivalent (d-convention: F world, τ body)
``/wrench/command``           control       u_space, u (body)
``/reference``                control       reference (only if the run logged one)
``/solver``                   control       status, solve_time_s, iterations, fallback
``/estimate/<name>``          estimate      d_hat, d_cov_diag, nis
============================  ============  ====================================================

The run metadata is an MCAP metadata record named ``spaceval.run`` (values are JSON text). Writing
serialises each stream's arrays to Python lists once and then formats small dicts; a 75 s run at 100 Hz
(≈ 7500 samples × 11 channels) takes well under a second.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from spaceval.jsonio import to_json
from spaceval.npzio import open_npz
from spaceval.sim.runner import RunLog, Stream

# --- NPZ ---------------------------------------------------------------------------------------------


def meta_json(meta: dict[str, Any]) -> str:
    """The run metadata as JSON text (:mod:`spaceval.jsonio`: NaN as null, ±∞ as "inf"/"-inf")."""
    return to_json(meta, indent=None)


def write_npz(log: RunLog, path: str | Path, compress: bool = False) -> Path:
    """Write ``log`` to ``path`` (``.npz``); returns the path."""
    path = Path(path)
    arrays: dict[str, np.ndarray] = {"@meta": np.array(meta_json(log.meta))}
    for name, s in log.streams.items():
        arrays[f"{name}/t"] = s.t
        arrays[f"{name}/@rate_hz"] = np.array(s.rate_hz)
        for k, v in s.data.items():
            arrays[f"{name}/{k}"] = np.asarray(v)
    path.parent.mkdir(parents=True, exist_ok=True)
    (np.savez_compressed if compress else np.savez)(path, **arrays)
    return path


def read_npz(path: str | Path) -> RunLog:
    """Read a run log written by :func:`write_npz`."""
    with open_npz(Path(path)) as z:
        meta = json.loads(str(z["@meta"]))
        groups: dict[str, dict[str, np.ndarray]] = {}
        for key in z.files:
            if key == "@meta":
                continue
            stream, sig = key.rsplit("/", 1)
            groups.setdefault(stream, {})[sig] = z[key]
    streams = {}
    for name, g in groups.items():
        t = g.pop("t")
        rate = float(g.pop("@rate_hz"))
        streams[name] = Stream(t=t, data=g, rate_hz=rate)
    return RunLog(meta=meta, streams=streams)


# --- MCAP --------------------------------------------------------------------------------------------

_NUM = {"type": "number"}
_TIME = {"type": "number", "description": "sample time [s] from the run start"}


def _arr(n: int | None = None, desc: str = "") -> dict[str, Any]:
    s: dict[str, Any] = {"type": "array", "items": {"type": ["number", "null"]}}
    if n is not None:
        s["minItems"] = s["maxItems"] = n
    if desc:
        s["description"] = desc
    return s


def _xyz(desc: str) -> dict[str, Any]:
    return {"type": "object", "description": desc,
            "properties": {"x": _NUM, "y": _NUM, "z": _NUM}}


_QUAT = {"type": "object", "description": "body -> world, Hamilton",
         "properties": {"w": _NUM, "x": _NUM, "y": _NUM, "z": _NUM}}
_STATE_SCHEMA = {"type": "object", "properties": {
    "t": _TIME, "position": _xyz("p_W [m]"), "orientation": _QUAT,
    "velocity": _xyz("v_B [m/s], body"), "angular_velocity": _xyz("ω_B [rad/s], body"),
    "sample_time": _TIME}}
_POSE_SCHEMA = {"title": "foxglove.PoseInFrame", "type": "object", "properties": {
    "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
    "frame_id": {"type": "string"},
    "pose": {"type": "object", "properties": {
        "position": _xyz("[m]"),
        "orientation": {"type": "object", "properties": {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM}}}}}}


def _obj(props: dict[str, Any]) -> dict[str, Any]:
    return {"type": "object", "properties": {"t": _TIME, **props}}


def _num(v: float) -> float | None:
    return v if math.isfinite(v) else None


def _vec(row: list[float]) -> list[float | None]:
    return [v if math.isfinite(v) else None for v in row]


def _state_msgs(t: list[float], X: list[list[float]], ts: list[float] | None = None) -> Iterator[dict]:
    for i, (ti, x) in enumerate(zip(t, X, strict=True)):
        msg = {"t": ti, "position": {"x": x[0], "y": x[1], "z": x[2]},
               "orientation": {"w": x[3], "x": x[4], "y": x[5], "z": x[6]},
               "velocity": {"x": x[7], "y": x[8], "z": x[9]},
               "angular_velocity": {"x": x[10], "y": x[11], "z": x[12]}}
        if ts is not None:
            msg["sample_time"] = ts[i]
        yield msg


def _pose_msgs(t: list[float], X: list[list[float]]) -> Iterator[dict]:
    for ti, x in zip(t, X, strict=True):
        ns = int(round(ti * 1e9))
        yield {"timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}, "frame_id": "world",
               "pose": {"position": {"x": x[0], "y": x[1], "z": x[2]},
                        "orientation": {"x": x[4], "y": x[5], "z": x[6], "w": x[3]}}}


def _columns(t: list[float], cols: dict[str, list]) -> Iterator[dict]:
    keys = list(cols)
    for i, ti in enumerate(t):
        msg: dict[str, Any] = {"t": ti}
        for k in keys:
            v = cols[k][i]
            msg[k] = _vec(v) if isinstance(v, list) else (_num(v) if isinstance(v, float) else v)
        yield msg


def _channels(log: RunLog) -> list[tuple[str, str, dict, list[float], Callable[[], Iterator[dict]]]]:
    """(topic, schema name, schema, times, message generator) for every channel of ``log``."""
    out: list[tuple[str, str, dict, list[float], Callable[[], Iterator[dict]]]] = []
    p = log.streams.get("plant")
    if p is not None and len(p):
        t = p.t.tolist()
        X = p["x_true"].tolist()
        Xm = p["x_meas"].tolist()
        tm = p["t_meas"].tolist()
        out += [
            ("/state", "spaceval.State", _STATE_SCHEMA, t, lambda: _state_msgs(t, X)),
            ("/measurement", "spaceval.State", _STATE_SCHEMA, t, lambda: _state_msgs(t, Xm, tm)),
            ("/pose/true", "foxglove.PoseInFrame", _POSE_SCHEMA, t, lambda: _pose_msgs(t, X)),
            ("/pose/measured", "foxglove.PoseInFrame", _POSE_SCHEMA, t, lambda: _pose_msgs(t, Xm)),
        ]
        w = {"commanded": p["u_cmd"].tolist(), "achieved": p["achieved"].tolist(),
             "applied": p["applied"].tolist(), "saturated": [bool(s) for s in p["saturated"].tolist()]}
        th = {"commands": p["thruster_commands"].tolist(), "forces": p["thruster_forces"].tolist()}
        dt = {"external": p["d_true"].tolist(), "equivalent": p["d_equivalent"].tolist()}
        m = p["thruster_forces"].shape[1]
        out += [
            ("/wrench/applied", "spaceval.AppliedWrench", _obj({
                "commanded": _arr(6, "held command [N, N·m], body"), "achieved": _arr(6, "G μ_cmd, body"),
                "applied": _arr(6, "delivered, body"), "saturated": {"type": "boolean"}}), t,
             lambda: _columns(t, w)),
            ("/thrusters", "spaceval.Thrusters", _obj({"commands": _arr(m, "[N]"), "forces": _arr(m, "[N]")}), t,
             lambda: _columns(t, th)),
            ("/disturbance/true", "spaceval.Disturbance", _obj({
                "external": _arr(6, "[F_d (N, world), τ_d (N·m, body)]"),
                "equivalent": _arr(6, "nominal-model equivalent, same convention")}), t,
             lambda: _columns(t, dt)),
        ]
    c = log.streams.get("control")
    if c is not None and len(c):
        tc = c.t.tolist()
        cmd = {"u_space": c["u_space"].tolist(), "u": c["u"].tolist(), "d_hat": c["d_hat"].tolist()}
        out.append(("/wrench/command", "spaceval.Command", _obj({
            "u_space": _arr(6, "spacecraft wrench before feedback equivalence, body"),
            "u": _arr(6, "applied command, body"), "d_hat": _arr(6, "estimate fed to the controller")}), tc,
            lambda: _columns(tc, cmd)))
        if "reference" in c:
            ref = {"reference": c["reference"].tolist()}
            out.append(("/reference", "spaceval.Reference", _obj({"reference": _arr(None)}), tc,
                        lambda: _columns(tc, ref)))
        sol = {"status": [str(s) for s in c["status"].tolist()], "solve_time_s": c["solve_time_s"].tolist(),
               "iterations": [int(i) for i in c["iterations"].tolist()],
               "fallback": [bool(b) for b in c["fallback"].tolist()]}
        out.append(("/solver", "spaceval.Solver", _obj({
            "status": {"type": "string"}, "solve_time_s": _NUM, "iterations": {"type": "integer"},
            "fallback": {"type": "boolean"}}), tc, lambda: _columns(tc, sol)))
    for name, s in log.estimates.items():
        if not len(s):
            continue
        te = s.t.tolist()
        est = {"d_hat": s["d_hat"].tolist(), "d_cov_diag": s["d_cov_diag"].tolist(), "nis": s["nis"].tolist()}
        out.append((f"/estimate/{name}", "spaceval.Estimate", _obj({
            "d_hat": _arr(6, "[F_d (N, world), τ_d (N·m, body)]"), "d_cov_diag": _arr(6), "nis": _NUM}), te,
            lambda te=te, est=est: _columns(te, est)))
    return out


def write_mcap(log: RunLog, path: str | Path, compression: str = "zstd") -> Path:
    """Write ``log`` as one MCAP file (see the module docstring); ``compression`` zstd, lz4 or none."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
    dumps = json.JSONEncoder(allow_nan=False, separators=(",", ":")).encode
    with open(path, "wb") as f:
        w = Writer(f, compression=comp)
        w.start(profile="", library="spaceval")
        schema_ids: dict[str, int] = {}
        for topic, sname, schema, times, gen in _channels(log):
            key = f"{sname}:{json.dumps(schema, sort_keys=True)}"
            if key not in schema_ids:
                schema_ids[key] = w.register_schema(name=sname, encoding="jsonschema",
                                                    data=json.dumps(schema).encode())
            ch = w.register_channel(topic=topic, message_encoding="json", schema_id=schema_ids[key])
            for seq, (ti, msg) in enumerate(zip(times, gen(), strict=True)):
                ns = int(round(ti * 1e9))
                w.add_message(channel_id=ch, log_time=ns, publish_time=ns, sequence=seq,
                              data=dumps(msg).encode())
        w.add_metadata("spaceval.run", {k: json.dumps(v) for k, v in json.loads(meta_json(log.meta)).items()})
        w.finish()
    return path


def read_mcap(path: str | Path) -> dict[str, Any]:
    """Read an MCAP run log: ``{"messages": {topic: [(log_time_ns, message dict), ...]},
    "schemas": {topic: schema name}, "encodings": {topic: (message_encoding, schema_encoding)},
    "metadata": {name: {key: value}}}`` (metadata values decoded from JSON)."""
    messages: dict[str, list[tuple[int, dict]]] = {}
    schemas: dict[str, str] = {}
    encodings: dict[str, tuple[str, str]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            topic = channel.topic
            if topic not in schemas:
                schemas[topic] = schema.name if schema else ""
                encodings[topic] = (channel.message_encoding, schema.encoding if schema else "")
            messages.setdefault(topic, []).append((message.log_time, json.loads(message.data)))
        f.seek(0)
        reader = make_reader(f)
        metadata = {m.name: {k: json.loads(v) for k, v in m.metadata.items()} for m in reader.iter_metadata()}
    return {"messages": messages, "schemas": schemas, "encodings": encodings, "metadata": metadata}
