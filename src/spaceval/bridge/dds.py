"""Cyclone DDS plumbing for the PX4 bridge: a participant, PX4's QoS, typed readers and writers.

``cyclonedds`` (Eclipse Cyclone DDS's Python binding, from PyPI, bundling the C library) talks to PX4's
uXRCE-DDS agent and to ROS 2 nodes on any RMW without a ROS install: the types are :mod:`spaceval.bridge.px4_msgs`.
Which network it uses is Cyclone's configuration (``CYCLONEDDS_URI``); :func:`loopback_config` is the one the
tests and ``--loopback`` use: the loopback interface only, no multicast, unicast discovery on 127.0.0.1 (two
processes on one machine find each other; nothing leaves it).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from spaceval.bridge.px4_msgs import idl_type
from spaceval.errors import SpacevalError

#: Cyclone DDS on the loopback interface only (unicast discovery: lo has no multicast flag on most machines)
LOOPBACK_XML = ("<CycloneDDS><Domain id='any'><General><Interfaces><NetworkInterface name='lo'/></Interfaces>"
                "<AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto"
                "</ParticipantIndex><MaxAutoParticipantIndex>32</MaxAutoParticipantIndex><Peers>"
                "<Peer address='127.0.0.1'/></Peers></Discovery></Domain></CycloneDDS>")


def loopback_config() -> str:
    """The ``CYCLONEDDS_URI`` value that keeps Cyclone DDS on the loopback interface (see the module docstring)."""
    return LOOPBACK_XML


def use_loopback() -> None:
    """Set ``CYCLONEDDS_URI`` to :func:`loopback_config` for this process (before its first participant)."""
    os.environ["CYCLONEDDS_URI"] = LOOPBACK_XML


def qos(kind: str, reader: bool = False) -> Any:
    """PX4's QoS: ``"px4_out"`` — how PX4 publishes (best effort, transient local) and how a reader of
    ``fmu/out`` must read (best effort); ``"px4_in"`` — what PX4 reads (best effort, volatile). A reader keeps
    the last 64 samples (a burst of odometry between two takes is not lost; the depth is the reader's own)."""
    from cyclonedds.core import Policy, Qos

    depth = Policy.History.KeepLast(64 if reader else 1)
    if kind == "px4_out":
        return Qos(Policy.Reliability.BestEffort, Policy.Durability.TransientLocal, depth)
    if kind == "px4_in":
        return Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, depth)
    raise ValueError(f"unknown QoS kind {kind!r}")


class Participant:
    """One DDS participant with typed writers and readers on named topics (one topic object per name)."""

    def __init__(self, domain_id: int = 0) -> None:
        try:
            from cyclonedds.domain import DomainParticipant
        except ImportError as exc:  # pragma: no cover (a dependency)
            raise SpacevalError(f"the DDS bridge needs cyclonedds ({exc})") from None
        if not 0 <= int(domain_id) <= 232:
            raise SpacevalError(f"the DDS domain id must be in [0, 232], got {domain_id}", where="domain")
        try:
            self.dp = DomainParticipant(int(domain_id))
        except Exception as exc:  # noqa: BLE001 (Cyclone's configuration error, on one line)
            raise SpacevalError(f"cannot start a DDS participant on domain {domain_id}: {exc} (check "
                                "CYCLONEDDS_URI)") from None
        self._topics: dict[str, Any] = {}

    def _topic(self, name: str, type_key: str | Any) -> Any:
        """The topic ``name`` of ``type_key`` (a :data:`~spaceval.bridge.px4_msgs.FIELDS` key, or a type)."""
        from cyclonedds.topic import Topic

        t = self._topics.get(name)
        if t is None:
            t = self._topics[name] = Topic(self.dp, name, idl_type(type_key) if isinstance(type_key, str) else type_key)
        return t

    def writer(self, topic: str, type_key: str | Any, kind: str) -> Any:
        from cyclonedds.pub import DataWriter

        return DataWriter(self.dp, self._topic(topic, type_key), qos=qos(kind))

    def reader(self, topic: str, type_key: str | Any, kind: str) -> Any:
        from cyclonedds.sub import DataReader

        return DataReader(self.dp, self._topic(topic, type_key), qos=qos(kind, reader=True))

    def close(self) -> None:
        """Delete the participant and everything it owns (Cyclone frees it with the last reference)."""
        self._topics.clear()
        self.dp = None


@contextmanager
def participant(domain_id: int = 0) -> Iterator[Participant]:
    p = Participant(domain_id)
    try:
        yield p
    finally:
        p.close()


class Waiter:
    """Block until one of ``readers`` has data or ``timeout_s`` passes (a Cyclone DDS wait set: no polling)."""

    def __init__(self, participant: Participant, readers: list[Any]) -> None:
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet

        self.ws = WaitSet(participant.dp)
        self._conds = []
        for r in readers:
            c = ReadCondition(r, SampleState.NotRead | ViewState.Any | InstanceState.Any)
            self.ws.attach(c)
            self._conds.append(c)

    def wait(self, timeout_s: float) -> bool:
        """True if data arrived within ``timeout_s``."""
        return self.ws.wait(max(1, int(timeout_s * 1e9))) > 0


def take_all(reader: Any) -> list[Any]:
    """Every sample the reader holds now (oldest first), without waiting."""
    out = []
    while True:
        got = reader.take(N=64)
        out.extend(s for s in got if s is not None and not _is_invalid(s))
        if len(got) < 64:  # the reader is empty now: no second call (each costs ≈ 0.1 ms in the binding)
            return out


def _is_invalid(sample: Any) -> bool:
    info = getattr(sample, "sample_info", None)
    return info is not None and not getattr(info, "valid_data", True)
