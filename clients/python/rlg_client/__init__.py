"""Python subscriber of rlgd's stripped rates (ICD §7, iceoryx2 ``rlg/rate``).

:class:`RateClient` opens the service rlgd created (never creates it),
receives :class:`StrippedRate` messages one by one (:meth:`RateClient.recv`)
or in numpy batches (:meth:`RateClient.recv_batch`), sleeping on the paired
event service instead of polling, and tracks ``seq`` exactly as the Rust
and C clients do (:class:`SeqTracker`: gaps, duplicates, resets and the
integrated angle).

Built on the official ``iceoryx2`` binding, version 0.10.0 like rlgd's
Rust crate; the payload matches by type name ``StrippedRate``, size 72 and
alignment 8.
"""

from __future__ import annotations

import ctypes
import enum
import os
import time
from dataclasses import dataclass
from typing import Optional, Tuple

import iceoryx2 as iox2
import numpy as np

__all__ = [
    "SERVICE",
    "TYPE_NAME",
    "MAX_BUFFER",
    "VALID_X",
    "VALID_Y",
    "VALID_Z",
    "VALID_ALL",
    "FLAG_RESTARTED",
    "FLAG_STAND_IN",
    "FLAG_GAP",
    "FLAG_AMBIGUOUS",
    "FLAG_REPEAT",
    "DTYPE",
    "StrippedRate",
    "Event",
    "Message",
    "SeqTracker",
    "RateClient",
    "RlgError",
    "NoDaemon",
    "AccessDenied",
    "Incompatible",
    "iox2_config",
]

#: Service name (publish-subscribe and event).
SERVICE = "rlg/rate"
#: iceoryx2 payload type name.
TYPE_NAME = "StrippedRate"
#: Largest subscriber buffer the service admits, samples.
MAX_BUFFER = 256

#: ``valid`` bits: axis converged and healthy.
VALID_X, VALID_Y, VALID_Z = 1, 2, 4
VALID_ALL = 7
#: ``flags`` bits (ICD §7 bit 0, the rest rlgd's: docs/icd.md, Extensions).
FLAG_RESTARTED, FLAG_STAND_IN, FLAG_GAP, FLAG_AMBIGUOUS, FLAG_REPEAT = 1, 2, 4, 8, 16

#: Environment variables rlgd reads (see ``rlg_ipc::IpcContext::discover``).
CONFIG_ENV = "RLGD_IOX2_CONFIG"
PREFIX_ENV = "RLGD_IOX2_PREFIX"
INSTALLED_CONFIG = "/etc/rlgd/iceoryx2.toml"


class StrippedRate(ctypes.Structure):
    """ICD §7: one message per INS sample, 72 bytes, alignment 8."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("t_ns", ctypes.c_uint64),
        ("dtheta_rad", ctypes.c_double * 3),
        ("rate_rad_s", ctypes.c_double * 3),
        ("span", ctypes.c_uint32),
        ("valid", ctypes.c_uint16),
        ("flags", ctypes.c_uint16),
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name both sides register."""
        return TYPE_NAME


#: numpy dtype of one message, the same 72-byte layout.
DTYPE = np.dtype(
    [
        ("seq", "<u8"),
        ("t_ns", "<u8"),
        ("dtheta_rad", "<f8", (3,)),
        ("rate_rad_s", "<f8", (3,)),
        ("span", "<u4"),
        ("valid", "<u2"),
        ("flags", "<u2"),
    ],
    align=True,
)

assert ctypes.sizeof(StrippedRate) == 72 and ctypes.alignment(StrippedRate) == 8
assert DTYPE.itemsize == 72 and all(
    DTYPE.fields[f][1] == getattr(StrippedRate, f).offset for f in DTYPE.names
)


class RlgError(Exception):
    """A failure of the client; the message names the cause and the remedy."""


class NoDaemon(RlgError):
    """No rlgd publishes ``rlg/rate`` under this prefix."""


class AccessDenied(RlgError):
    """The running daemon's iceoryx2 files belong to another user."""


class Incompatible(RlgError):
    """``rlg/rate`` exists but does not match ICD §7 (another rlgd version)."""


class Event(enum.IntEnum):
    """What :meth:`SeqTracker.observe` found about a message."""

    #: The first message seen.
    FIRST = 0
    #: Follows the previous message without a gap.
    IN_ORDER = 1
    #: Messages were lost before this one (this client read too slowly):
    #: ``missing`` sample periods are in no received message.
    GAP = 2
    #: ``seq`` went back with flag ``GAP`` (the source restarted): counted.
    RESET = 3
    #: A message seen before, sent again: not counted, skip it.
    DUPLICATE = 4


@dataclass(frozen=True)
class Message:
    """A received :class:`StrippedRate` with the tracker's verdict."""

    seq: int
    t_ns: int
    dtheta_rad: Tuple[float, float, float]
    rate_rad_s: Tuple[float, float, float]
    span: int
    valid: int
    flags: int
    #: The tracker's verdict.
    event: Event
    #: ``Event.GAP``: sample periods lost before this message, else 0.
    missing: int

    @property
    def all_valid(self) -> bool:
        """All three axes converged and healthy."""
        return self.valid & VALID_ALL == VALID_ALL


class SeqTracker:
    """Follows ``seq`` across messages and integrates ``dtheta_rad``.

    A message covers the sample periods ``(seq - span, seq]``; a gap is a
    message whose interval does not start where the previous one ended.
    The same rules as ``rlg_client::SeqTracker`` (Rust) and the C ABI; the
    sum is compensated (Neumaier), so hours at 2 kHz lose no precision.
    """

    def __init__(self) -> None:
        self.last_seq: Optional[int] = None
        self.messages = 0
        self.duplicates = 0
        self.gaps = 0
        self.missing_periods = 0
        self.resets = 0
        self.periods = 0
        self.flags_seen = 0
        self._sum = [0.0, 0.0, 0.0]
        self._comp = [0.0, 0.0, 0.0]

    def observe(self, seq: int, span: int, flags: int, dtheta_rad) -> Tuple[Event, int]:
        """Accounts for one message; returns ``(event, missing periods)``."""
        span = max(int(span), 1)
        missing = 0
        last = self.last_seq
        if last is None:
            event = Event.FIRST
        elif seq <= last and (flags & FLAG_REPEAT or not flags & FLAG_GAP):
            self.duplicates += 1
            return Event.DUPLICATE, 0
        elif seq <= last:
            self.resets += 1
            event = Event.RESET
        else:
            start = max(seq - span, 0)
            if start > last:
                missing = start - last
                self.gaps += 1
                self.missing_periods += missing
                event = Event.GAP
            else:
                event = Event.IN_ORDER
        self.last_seq = seq
        self.messages += 1
        self.periods += span
        self.flags_seen |= flags
        for i in range(3):
            s, x = self._sum[i], float(dtheta_rad[i])
            t = s + x
            self._comp[i] += (s - t) + x if abs(s) >= abs(x) else (x - t) + s
            self._sum[i] = t
        return event, missing

    @property
    def angle_rad(self) -> np.ndarray:
        """Sum of ``dtheta_rad`` over the counted messages, rad (x, y, z):
        the case rotation, complete while ``gaps`` is 0."""
        return np.array([s + c for s, c in zip(self._sum, self._comp)])


def _file_exists(path: str) -> bool:
    return bool(path) and os.path.exists(path)


def iox2_config(prefix: Optional[str] = None):
    """The iceoryx2 config rlgd itself uses: the file named by
    ``RLGD_IOX2_CONFIG``, else ``/etc/rlgd/iceoryx2.toml`` if installed, else
    iceoryx2's own lookup or its defaults; then ``global.prefix`` from
    ``prefix`` or ``RLGD_IOX2_PREFIX``."""
    file = os.environ.get(CONFIG_ENV) or (
        INSTALLED_CONFIG if _file_exists(INSTALLED_CONFIG) else None
    )
    try:
        if file:
            cfg = iox2.config.from_file(iox2.FilePath.new(file))
        else:
            home = os.environ.get("HOME", "")
            lookup = [
                "config/iceoryx2.toml",
                f"{home}/.config/iceoryx2/iceoryx2.toml",
                "/etc/iceoryx2/iceoryx2.toml",
            ]
            found = any(_file_exists(p) for p in lookup)
            cfg = iox2.config.global_config() if found else iox2.config.default()
    except Exception as e:  # the binding raises its own exception types
        raise RlgError(f"iceoryx2 config {file or '(lookup)'}: {e!r}") from e
    p = prefix if prefix is not None else os.environ.get(PREFIX_ENV)
    if p is not None:
        try:
            cfg.global_cfg.prefix = iox2.FileName.new(p)
        except Exception as e:
            raise RlgError(f"`{p}` is not a valid iceoryx2 prefix (a file name): {e!r}") from e
    return cfg


def _user(uid: int) -> str:
    try:
        import pwd

        return f"`{pwd.getpwuid(uid).pw_name}` (uid {uid})"
    except (KeyError, ImportError):
        return f"uid {uid}"


def _check_access(cfg) -> None:
    """iceoryx2 0.10 makes its files owner-only: say so before it fails
    with an internal error (as ``rlg_ipc::access::check_access`` does)."""
    root = cfg.global_cfg.root_path.to_string()
    euid = os.geteuid()
    try:
        owner = os.stat(root).st_uid
    except PermissionError:
        owner = None
    except OSError:
        return  # not there yet: no daemon either, the open says so
    if euid == 0 or owner == euid:
        return
    who = _user(owner) if owner is not None else "rlgd's service account"
    raise AccessDenied(
        f"permission denied on rlgd's iceoryx2 files in {root}: they belong to {who} and "
        f"iceoryx2 0.10 creates them owner-only, but this process runs as {_user(euid)}; "
        "run it as the daemon's user, or give a separate instance its own root-path "
        "(RLGD_IOX2_CONFIG); see deploy/README.md"
    )


def _no_daemon(detail: str) -> NoDaemon:
    return NoDaemon(
        f"no rlgd publishing on `{SERVICE}` ({detail}): is the daemon running, and with "
        f"the same {PREFIX_ENV} as this process?"
    )


class RateClient:
    """A subscriber of ``rlg/rate`` plus the listener of its event service.

    ``prefix``: the daemon's iceoryx2 prefix (``None``: ``RLGD_IOX2_PREFIX``,
    else the config's); ``buffer``: subscriber buffer, 1..256 samples (at
    2 kHz, 256 samples ride out 128 ms without reading; past that this
    client loses its oldest samples and :attr:`tracker` counts the gap; the
    daemon is never slowed). Raises :class:`NoDaemon`, :class:`AccessDenied`,
    :class:`Incompatible` or :class:`RlgError`. Use it on the thread that
    opened it; :meth:`close` (or ``with``) releases the ports.
    """

    def __init__(
        self,
        prefix: Optional[str] = None,
        node_name: str = "rlg-client-py",
        buffer: int = MAX_BUFFER,
    ) -> None:
        if not 1 <= buffer <= MAX_BUFFER:
            raise RlgError(f"subscriber buffer of {buffer} samples: must be 1..={MAX_BUFFER}")
        self.tracker = SeqTracker()
        self._ports = []
        cfg = iox2_config(prefix)
        _check_access(cfg)
        try:
            self._node = (
                iox2.NodeBuilder.new()
                .name(iox2.NodeName.new(node_name))
                .config(cfg)
                .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
                .create(iox2.ServiceType.Ipc)
            )
        except Exception as e:
            raise RlgError(f"iceoryx2 node `{node_name}`: {e!r}") from e
        name = iox2.ServiceName.new(SERVICE)
        try:
            self._service = (
                self._node.service_builder(name).publish_subscribe(StrippedRate).open()
            )
        except iox2.PublishSubscribeOpenError as e:
            why = str(e)
            self._release()
            if why == "DoesNotExist":
                raise _no_daemon("service does not exist") from None
            if why == "IsMarkedForDestruction":
                raise _no_daemon("service is being removed") from None
            if why.startswith("Incompatible") or why.startswith("DoesNotSupport"):
                raise Incompatible(
                    f"`{SERVICE}` does not match this client (ICD §7 `StrippedRate`, 72 bytes, "
                    f"align 8): {why}"
                ) from None
            raise RlgError(f"opening `{SERVICE}`: {why}") from None
        if self._service.dynamic_config.number_of_publishers == 0:
            self._release()
            raise _no_daemon("service exists but has no publisher")
        max_buffer = self._service.static_config.subscriber_max_buffer_size
        if buffer > max_buffer:
            self._release()
            raise RlgError(f"subscriber buffer of {buffer} samples: must be 1..={max_buffer}")
        try:
            self._subscriber = self._service.subscriber_builder().buffer_size(buffer).create()
            self._ports.append(self._subscriber)
            self._event = self._node.service_builder(name).event().open()
            self._listener = self._event.listener_builder().create()
            self._ports.append(self._listener)
        except iox2.EventOpenError as e:
            self._release()
            if str(e) == "DoesNotExist":
                raise _no_daemon("event service does not exist") from None
            raise RlgError(f"opening `{SERVICE}`'s event service: {e}") from None
        except Exception as e:
            self._release()
            raise RlgError(f"opening `{SERVICE}`: {e!r}") from e
        self._one = StrippedRate()

    # -- receiving ---------------------------------------------------------

    def _take(self, dst: int) -> bool:
        """Copies the next pending message to address ``dst``; False if none."""
        sample = self._subscriber.receive()
        if sample is None:
            return False
        ctypes.memmove(dst, sample.payload_ptr, 72)
        sample.delete()  # give the slot back now, not at garbage collection
        return True

    def _wait(self, seconds: Optional[float]) -> None:
        """Sleeps on the event service (consuming its events) for up to
        ``seconds`` (``None``: until an event)."""
        if seconds is None:
            self._listener.blocking_wait()
        else:
            self._listener.timed_wait(iox2.Duration.from_secs_f64(max(seconds, 0.0)))

    def try_recv(self) -> Optional[Message]:
        """The next pending message, without waiting (``None`` if none)."""
        m = self._one
        if not self._take(ctypes.addressof(m)):
            return None
        event, missing = self.tracker.observe(m.seq, m.span, m.flags, m.dtheta_rad)
        return Message(
            m.seq,
            m.t_ns,
            tuple(m.dtheta_rad),
            tuple(m.rate_rad_s),
            m.span,
            m.valid,
            m.flags,
            event,
            missing,
        )

    def recv(self, timeout: Optional[float] = None) -> Optional[Message]:
        """The next message: at once if one is pending, else sleeping (no
        polling) until one arrives or ``timeout`` seconds have passed
        (``None``: wait for ever). ``None`` on timeout. A message with
        ``event == Event.DUPLICATE`` was seen before: skip it."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            m = self.try_recv()
            if m is not None:
                return m
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                return None
            self._wait(left)

    def recv_batch(
        self,
        count: int,
        timeout: Optional[float] = None,
        out: Optional[np.ndarray] = None,
    ) -> np.ndarray:
        """Up to ``count`` messages as a numpy array of :data:`DTYPE`,
        waiting up to ``timeout`` seconds in all (``None``: until ``count``
        arrived; ``0``: only those pending). Duplicates are left out; gaps,
        resets and the angle are counted in :attr:`tracker`. ``out``: an
        array of ``DTYPE`` with room for ``count`` to fill instead of a new
        one. Returns the filled part (a view of ``out``)."""
        if out is None:
            out = np.empty(count, dtype=DTYPE)
        elif out.dtype != DTYPE or out.ndim != 1 or len(out) < count or not out.flags.c_contiguous:
            raise ValueError("out must be a contiguous 1-d array of rlg_client.DTYPE, len >= count")
        deadline = None if timeout is None else time.monotonic() + timeout
        base = out.ctypes.data
        n = 0
        observe = self.tracker.observe
        while n < count:
            dst = base + 72 * n
            if self._take(dst):
                row = out[n]
                event, _ = observe(int(row["seq"]), int(row["span"]), int(row["flags"]), row["dtheta_rad"])
                if event != Event.DUPLICATE:
                    n += 1
                continue
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                break
            self._wait(left)
        return out[:n]

    # -- state -------------------------------------------------------------

    @property
    def publishers(self) -> int:
        """Publishers on ``rlg/rate`` now (0: the daemon is gone)."""
        return self._service.dynamic_config.number_of_publishers

    @property
    def buffer_size(self) -> int:
        """The subscriber buffer, samples."""
        return self._subscriber.buffer_size

    def _release(self) -> None:
        for p in reversed(self._ports):
            try:
                p.delete()
            except Exception:
                pass
        self._ports = []
        for attr in ("_event", "_service"):
            if hasattr(self, attr):
                delattr(self, attr)
        # the node goes with its last reference (the binding has no delete)
        self.__dict__.pop("_node", None)

    def close(self) -> None:
        """Releases the ports and the node (idempotent)."""
        self._release()

    def __enter__(self) -> "RateClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
