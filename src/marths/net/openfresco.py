"""OpenFresco's site protocol, as OpenSees's ``genericClient`` element and OpenFresco's remote sites speak it.

Read from the sources (OpenSees ``SRC/element/generic/GenericClient.cpp`` and ``.h``, ``SRC/actor/channel/
TCP_Socket.cpp``; OpenFresco's ``SimAppElemServer``) and checked on the wire with openseespy 3.7:

* the client connects (TCP; ``genericClient`` when the element is created, so the site must already listen) and
  sends one **sizes** message: 11 ``int32`` in the client's byte order (little-endian on every PC),
  ``sizeCtrl`` disp, vel, accel, force, time, then ``sizeDaq`` disp, vel, accel, force, time, then ``dataSize``.
  ``genericClient`` sends (n, n, n, 0, 1, 0, 0, 0, n, 0, max(256, 1 + 3n + 1, n^2)) for its n basic DOFs;
* every later message, both ways, is exactly ``dataSize`` ``float64`` (no header, no length). From the client the
  first double is the **action** and the trial response follows it: ``[action, disp(n), vel(n), accel(n),
  time(1), 0 ...]`` (each block only if its ctrl size is non-zero, in that order);
* the actions (``RemoteTest_*``) and what the site answers: 3 set trial response (no answer: the site imposes it),
  4 execute (no answer), 5 commit state (no answer), 6 get DAQ response (answer: the DAQ blocks of the sizes
  message, disp, vel, accel, force, time, in that order), 7 / 8 / 9 / 10 / 11 get disp / vel / accel / force / time
  (answer: that block), 12 / 13 get initial / tangent stiffness (answer: n x n, column-major as OpenSees' Matrix),
  14 damping, 15 mass (n x n), 99 die (no answer for ``genericClient``; the connection ends). 1 open and 2 setup are
  accepted without an answer. This is the dialect of OpenFresco's SimAppElemServer (SimAppSiteServer lacks 12-15,
  and a ``genericClient`` waiting for its stiffness would hang on it);
* ``genericClient`` asks for the force at the predictor, before it sends the corrected displacement of the step,
  and asks for the mass (15) at the first step and for the tangent (13) and damping (14) at every assembly.

Everything here is framing: :class:`SiteConnection` reads and checks messages, never interprets them (that is
:mod:`marths.procedures.site`). A malformed message is a :class:`ProtocolError` with one line saying what was
wrong; the caller refuses it and goes on serving.
"""

from __future__ import annotations

import socket
import struct

import numpy as np

from ..errors import MarthsError

OPEN, SETUP, SET_TRIAL, EXECUTE, COMMIT, GET_DAQ = 1, 2, 3, 4, 5, 6
GET_DISP, GET_VEL, GET_ACCEL, GET_FORCE, GET_TIME = 7, 8, 9, 10, 11
GET_INITIAL_STIFF, GET_TANGENT_STIFF, GET_DAMP, GET_MASS, DIE = 12, 13, 14, 15, 99

ACTIONS = {OPEN: "open", SETUP: "setup", SET_TRIAL: "set trial response", EXECUTE: "execute", COMMIT: "commit state",
           GET_DAQ: "get DAQ response", GET_DISP: "get disp", GET_VEL: "get vel", GET_ACCEL: "get accel",
           GET_FORCE: "get force", GET_TIME: "get time", GET_INITIAL_STIFF: "get initial stiffness",
           GET_TANGENT_STIFF: "get tangent stiffness", GET_DAMP: "get damping", GET_MASS: "get mass", DIE: "die"}

RESPONSES = ("disp", "vel", "accel", "force", "time")
SIZES_BYTES = 11 * 4
#: the largest dataSize accepted (doubles per message): a guard against a garbage sizes message
MAX_DATA_SIZE = 1 << 16
#: the socket option that turns delayed ACKs off, where the platform has one (Linux); None elsewhere
_TCP_QUICKACK = getattr(socket, "TCP_QUICKACK", None)


class ProtocolError(MarthsError):
    """A message that does not follow the site protocol (one line: what was wrong)."""


class ClientGone(MarthsError):
    """The client closed the connection or stopped talking."""


class Sizes:
    """The sizes message: ``ctrl`` and ``daq`` dicts (disp, vel, accel, force, time) and ``data_size``."""

    def __init__(self, ints, byteorder: str = "<"):
        ints = [int(i) for i in ints]
        if len(ints) != 11:
            raise ProtocolError(f"the sizes message has {len(ints)} integers, expected 11")
        self.ctrl = dict(zip(RESPONSES, ints[:5]))
        self.daq = dict(zip(RESPONSES, ints[5:10]))
        self.data_size = ints[10]
        self.byteorder = byteorder
        self.check()

    @classmethod
    def decode(cls, raw: bytes) -> "Sizes":
        if len(raw) != SIZES_BYTES:
            raise ProtocolError(f"the sizes message has {len(raw)} bytes, expected {SIZES_BYTES}")
        little = struct.unpack("<11i", raw)
        if _plausible(little):
            return cls(little, "<")
        big = struct.unpack(">11i", raw)
        if _plausible(big):
            return cls(big, ">")
        return cls(little, "<")      # raises with what is wrong with it

    def encode(self) -> bytes:
        return struct.pack(self.byteorder + "11i", *self.ctrl.values(), *self.daq.values(), self.data_size)

    @property
    def n(self) -> int:
        """The client's DOF count (its ctrl displacement size)."""
        return self.ctrl["disp"]

    def check(self) -> None:
        for where, d in (("ctrl", self.ctrl), ("daq", self.daq)):
            for k, v in d.items():
                if v < 0 or v > MAX_DATA_SIZE:
                    raise ProtocolError(f"sizes message: {where} {k} size {v} outside [0, {MAX_DATA_SIZE}]")
        if self.ctrl["disp"] < 1:
            raise ProtocolError("sizes message: the ctrl displacement size must be at least 1 (the client's DOFs)")
        if self.ctrl["time"] > 1 or self.daq["time"] > 1:
            raise ProtocolError("sizes message: a time size must be 0 or 1")
        need = max(1 + sum(self.ctrl.values()), sum(self.daq.values()), self.n * self.n, 1)
        if not need <= self.data_size <= MAX_DATA_SIZE:
            raise ProtocolError(f"sizes message: dataSize {self.data_size} outside [{need}, {MAX_DATA_SIZE}] (the "
                                f"action and the trial response, the DAQ response and an n x n matrix must fit)")

    def as_dict(self) -> dict:
        return {"ctrl": dict(self.ctrl), "daq": dict(self.daq), "data_size": self.data_size,
                "byte_order": "little" if self.byteorder == "<" else "big"}


def _plausible(ints) -> bool:
    return all(0 <= i <= MAX_DATA_SIZE for i in ints) and ints[0] >= 1 and ints[10] >= 1


def generic_client_sizes(n: int, data_size: int = 256) -> Sizes:
    """The sizes message ``genericClient`` sends for n basic DOFs (GenericClient::setupConnection)."""
    ds = max(data_size, 1 + 3 * n + 1, n * n)
    return Sizes([n, n, n, 0, 1, 0, 0, 0, n, 0, ds])


class SiteConnection:
    """One client's connection: read its sizes, then fixed-size messages; send answers of the same size.

    ``timeout_s`` bounds every wait for a message (a client that stops talking is :class:`ClientGone`).
    """

    def __init__(self, sock: socket.socket, timeout_s: float = 60.0):
        self.sock = sock
        self.timeout_s = float(timeout_s)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)     # no Nagle: ~40 ms a step otherwise
        if _TCP_QUICKACK is not None:
            sock.setsockopt(socket.IPPROTO_TCP, _TCP_QUICKACK, 1)
        sock.settimeout(self.timeout_s)
        self.sizes: Sizes | None = None
        self._dtype = np.dtype("<f8")
        self._out: np.ndarray | None = None

    def _recv_exact(self, nbytes: int) -> bytes:
        buf = bytearray(nbytes)
        view = memoryview(buf)
        got = 0
        while got < nbytes:
            try:
                n = self.sock.recv_into(view[got:], nbytes - got)
            except socket.timeout:
                raise ClientGone(f"the client sent nothing for {self.timeout_s:g} s") from None
            except OSError as exc:
                raise ClientGone(f"the connection failed: {exc}") from None
            if n == 0:
                raise ClientGone("the client closed the connection" + (" in the middle of a message" if got else ""))
            got += n
        if _TCP_QUICKACK is not None:
            try:
                self.sock.setsockopt(socket.IPPROTO_TCP, _TCP_QUICKACK, 1)   # no delayed ACK either
            except OSError:
                pass
        return bytes(buf)

    def read_sizes(self) -> Sizes:
        self.sizes = Sizes.decode(self._recv_exact(SIZES_BYTES))
        self._dtype = np.dtype(self.sizes.byteorder + "f8")
        self._out = np.zeros(self.sizes.data_size, dtype=self._dtype)
        return self.sizes

    def read(self) -> np.ndarray:
        """The next message (dataSize doubles), as float64."""
        raw = self._recv_exact(8 * self.sizes.data_size)
        return np.frombuffer(raw, dtype=self._dtype).astype(float)

    def send(self, values) -> None:
        """Send an answer: ``values`` first, zeros after, dataSize doubles."""
        v = np.asarray(values, dtype=float).reshape(-1)
        if v.size > self.sizes.data_size:
            raise ProtocolError(f"an answer of {v.size} doubles does not fit dataSize {self.sizes.data_size}")
        out = self._out
        out[:] = 0.0
        out[:v.size] = v
        try:
            self.sock.sendall(out.tobytes())
        except OSError as exc:
            raise ClientGone(f"the connection failed: {exc}") from None

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass


def parse_action(msg: np.ndarray) -> int:
    """The action code of a message; a :class:`ProtocolError` for a code that is not an integer in the protocol."""
    a = float(msg[0])
    if not np.isfinite(a) or a != int(a) or int(a) not in ACTIONS:
        known = ", ".join(str(k) for k in ACTIONS)
        raise ProtocolError(f"unknown action {a:g} (the site protocol's actions: {known})")
    return int(a)


def trial_blocks(msg: np.ndarray, sizes: Sizes) -> dict:
    """The trial response blocks after the action (disp, vel, accel, force, time; the ones the client sends)."""
    out, i = {}, 1
    for name in RESPONSES:
        m = sizes.ctrl[name]
        if m:
            out[name] = msg[i:i + m]
            i += m
    return out
