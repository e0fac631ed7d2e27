"""The host's board client over any link: handshake, configuration, status, moves, jog, clear.

:class:`Board` speaks ``docs/protocol.md`` through a
:class:`~hoseprint.drive.protocol.window.SendWindow` over a :class:`~hoseprint.drive.link.Link`
(``sim``, ``serial`` or ``simavr``). Every wait has a deadline on the link's clock; limits
are checked on the host by
:class:`~hoseprint.drive.mapping.DriveMap` before any frame leaves.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from hoseprint._checks import number, positive
from hoseprint.drive.client.errors import (
    BoardError,
    ConfigMismatchError,
    FirmwareMismatchError,
    NoPlatformAxisError,
)
from hoseprint.drive.client.io import LinkIO, flush_for, locked, patiently
from hoseprint.drive.client.ports import open_link
from hoseprint.drive.client.profile import SETPOINT_PERIOD_S, move_profile, move_profile_axes
from hoseprint.drive.client.status import BoardStats, BoardStatus, control_rate_hz, fault_names
from hoseprint.drive.link import Link
from hoseprint.drive.mapping import DriveMap
from hoseprint.drive.protocol.messages import (
    Abort,
    Ack,
    Clear,
    Config,
    Estop,
    Heartbeat,
    Hello,
    HelloReply,
    Hold,
    Home,
    Nak,
    RtReply,
    Run,
    Setpoint,
    Stats,
    StatsReply,
    Status,
    StatusReply,
    decode,
)
from hoseprint.drive.protocol.parser import Parser
from hoseprint.drive.protocol.robot_config import config_from_robot
from hoseprint.drive.protocol.window import SendWindow
from hoseprint.drive.protocol.wire import (
    PROTOCOL_VERSION,
    REALTIME_COMMANDS,
    AckCode,
    Cmd,
    NakReason,
    PlatformFlag,
    SessionError,
    State,
    StatusFlag,
    encode,
    reset_cause_names,
)
from hoseprint.errors import HoseprintError
from hoseprint.robot import Robot

FIRMWARE_MAJOR = 0  # the firmware major version this host speaks to
FIRMWARE_MINOR = 2  # the minor version it was written for (another is reported, not refused)
log = logging.getLogger("hoseprint.drive")
SPEED_MARGIN = 0.8  # moves plan at 80 % of the drive's speed and acceleration limits
HEARTBEAT_S = 0.02
#: A partial reply frame held this long, s of the link's clock, is given up (a corrupted
#: LEN; the longest frame takes 8.2 ms at 250 000 baud)
PARTIAL_FRAME_S = 0.02


class Board(LinkIO):
    """A board on a link, for one robot.

    Parameters
    ----------
    link
        The byte link (``sim``, ``serial`` or ``simavr``).
    robot
        The robot whose ``[drive]`` table gives the configuration and the length ↔ counts map.
    timeout_s
        The longest wait for the answer to one command, s of the link's clock.
    """

    def __init__(self, link: Link, robot: Robot, timeout_s: float = 2.0) -> None:
        self._io_init(link)
        self.robot = robot
        self.map = DriveMap.from_robot(robot)
        self.config: Config = config_from_robot(robot)
        self.timeout_s = timeout_s
        # a full window whose answers are lost goes back within 3/4 of the board's watchdog:
        # the host is never silent long enough for it (docs/protocol.md, "Sequence numbers")
        self.window = SendWindow(max_rto_s=max(0.05, 0.75 * robot.drive.watchdog_ms / 1000.0))
        self.parser = Parser("replies")
        self.hello: HelloReply | None = None
        self._answers: dict[int, Any] = {}
        self._sp_done: dict[int, Any] = {}  # set-point index -> answer
        self._partial_since: float | None = None  # a partial reply frame held since then
        self.warnings: list[str] = []  # a minor-version mismatch, ...
        self._rt_seq = 0
        self._rt: dict[tuple[int, int], RtReply] = {}  # (seq, cmd) -> the real-time answer
        #: set-point indices the board answered DUPLICATE at their first send: it holds a
        #: higher index than this session sent (a job runner stops on one)
        self.unexpected_duplicates: list[int] = []
        #: the highest set-point index this session sent (-1: none)
        self.highest_sent = -1
        #: the board's HELLO_REPLY as it came (before a CONFIG this host sent), and whether
        #: :meth:`connect` configured it (an unconfigured board: it was reset, or is new)
        self.first_hello: HelloReply | None = None
        self.configured_it = False

    # -- bytes (LinkIO moves them; this accounts for what came) ---------------------------
    def _account(self, data: bytes, now: float) -> None:
        """Account for bytes from the board (answers, real-time answers), resend what is due
        and keep the watchdog fed; the caller holds the lock. A partial frame held longer
        than :data:`PARTIAL_FRAME_S` (a corrupted ``LEN`` waiting for the frames behind it)
        is given up and the bytes after its ``SYNC`` hunted again."""
        frames = self.parser.feed(data)
        if frames or not self.parser.pending:
            self._partial_since = None if not self.parser.pending else now
        elif self._partial_since is None:
            self._partial_since = now
        elif now - self._partial_since > PARTIAL_FRAME_S:
            frames = self.parser.expire()
            self._partial_since = now if self.parser.pending else None
        for frame in frames:
            if frame.cmd == Cmd.RT_REPLY:  # a real-time command's answer: not the window's
                rt = decode(frame)
                self._rt[(rt.seq, rt.cmd)] = rt
                continue
            try:
                outcomes, resend = self.window.receive(frame, now)
            except SessionError as e:
                self.window.restart()
                self._answers.clear()
                raise BoardError(f"{e} (the host stopped; reconnect to start a new session)") \
                    from e
            self._write(resend)
            for o in outcomes:
                if o.cmd == Cmd.SETPOINT:  # the index is its first field
                    index = int.from_bytes(o.payload[:4], "little")
                    self._sp_done[index] = o.answer
                    if o.unexpected_duplicate:
                        self.unexpected_duplicates.append(index)
                else:
                    self._answers[o.seq] = o
        before = self.window.stats.go_backs
        frames = self.window.poll(now)
        if self.window.stats.go_backs > before:
            # the board has not answered for timeout_s: a corrupted LEN may hold its parser
            # waiting for a frame of up to 206 bytes. The round's own frames count towards
            # them (the board hunts through a false frame's bytes for the frames inside it),
            # so only the zeros (no SYNC) that bring the round to 206 bytes go first
            self._write([flush_for(frames)], count=False)
        self._write(frames)
        # a heartbeat on a quiet line: in the window when it is empty (its answer measures
        # the round trip), else outside it (the window's keepalive), so that heartbeats never
        # take a set-point's place in the window nor in its go-back rounds
        if self.hello is not None and now - self._last_write >= HEARTBEAT_S:
            if self.window.in_flight == 0 and self.window.can_send_cmd(Cmd.HEARTBEAT):
                self._write([self.window.send(Heartbeat(), now)])
            else:
                self._write([self.window.keepalive()])

    # -- streaming (the job runner) ---------------------------------------------------
    @locked
    def service(self, wait_s: float = 0.002) -> None:
        """Read and account for the board's answers for up to ``wait_s`` (link clock), resend
        what is due and keep the watchdog fed (for a caller that streams set-points)."""
        self._service(wait_s)

    @locked
    def send_setpoint(self, sp: Setpoint, *, wait: bool = False) -> bool:
        """Send one ``SETPOINT`` through the window without waiting for its answer (a job
        runner's streaming; build it with :meth:`make_setpoint`, send in index order).

        With room in the window it is sent and the call returns True; without, it returns
        False and sends nothing, or, with ``wait``, serves the link until there is room
        (within ``timeout_s``). Its answer arrives in :meth:`take_setpoint_answers`; a
        refused or ``QUEUE_FULL`` one is resent by the window as ``docs/protocol.md`` says.

        Raises
        ------
        HoseprintError
            A platform target for a robot without the axis, or none for one with it.
        BoardError
            With ``wait``: no room in the window within ``timeout_s``.
        """
        if (sp.platform_steps is None) != (self.map.platform is None):
            raise HoseprintError(
                f"SETPOINT {sp.index}: platform_steps "
                + ("is required: the robot file has [drive.platform]" if sp.platform_steps is None
                   else f"must be None: the robot file has no [drive.platform], got "
                        f"{sp.platform_steps}"))
        self._need_session()
        if wait:
            self._wait_can_send(self.link.now() + self.timeout_s, f"SETPOINT {sp.index}")
        elif not self.window.can_send_cmd(Cmd.SETPOINT):
            return False
        self._sp_done.pop(sp.index, None)
        self._write([self.window.send(sp, self.link.now())])
        self.highest_sent = max(self.highest_sent, sp.index)
        return True

    @locked
    def take_setpoint_answers(self) -> dict[int, Any]:
        """The answers (:class:`Ack` / :class:`Nak`) to sent set-points that arrived since the
        last call, by index (the link is read by :meth:`service` and every other command)."""
        out = self._sp_done
        self._sp_done = {}
        return out

    def _wait_can_send(self, deadline: float, what: str, cmd: int = Cmd.SETPOINT) -> None:
        while not self.window.can_send_cmd(cmd):
            if self.link.now() > deadline:
                raise BoardError(f"no room to send {what} within {self.timeout_s} s: the board "
                                 f"does not answer ({self.window.in_flight} frames unanswered)")
            self._service()

    @locked
    def request(self, payload: Any) -> Any:
        """Send one command and wait for its answer (an :class:`Ack`, :class:`Nak` or reply).

        Raises
        ------
        BoardError
            No answer within ``timeout_s``.
        """
        name = type(payload).__name__.upper()
        deadline = self.link.now() + self.timeout_s
        if isinstance(payload, Abort):  # the job ends: nothing of it may be sent after
            self.window.drop_waiting()
        if payload.CMD in REALTIME_COMMANDS:  # outside the window: an RT_REPLY
            rt = self.realtime(payload)
            return Ack(rt.seq, AckCode.APPLIED) if rt.done else Nak(rt.seq, rt.reason)
        if isinstance(payload, Setpoint):  # answered by index (it may be sent again)
            self._sp_done.pop(payload.index, None)
            self._wait_can_send(deadline, name)
            self._write([self.window.send(payload, self.link.now())])
            self.highest_sent = max(self.highest_sent, payload.index)
            while payload.index not in self._sp_done:
                if self.link.now() > deadline:
                    raise BoardError(f"no answer to {name} {payload.index} within "
                                     f"{self.timeout_s} s of link time")
                self._service()
            return self._sp_done.pop(payload.index)
        while True:
            self._wait_can_send(deadline, name, payload.CMD)
            seq = self.window.next_seq
            self._answers.pop(seq, None)  # a stale answer to this SEQ 256 frames ago
            self._write([self.window.send(payload, self.link.now())])
            while seq not in self._answers:
                if self.link.now() > deadline:
                    raise BoardError(f"no answer to {name} within {self.timeout_s} s of link "
                                     f"time: is a board on the link?")
                self._service()
            o = self._answers.pop(seq)
            if isinstance(payload, Abort):  # the job ended, every older frame answered first:
                self._sp_done.clear()  # its set-points' untaken answers are not the next job's
                self.unexpected_duplicates.clear()
            if o.answer is not None:
                return o.answer
            if o.cmd in (Cmd.HELLO, Cmd.STATUS, Cmd.STATS):
                continue  # its reply was lost, a later answer acknowledged it: ask again
            return Ack(seq, AckCode.DUPLICATE)  # processed, its answer lost

    @locked
    def realtime(self, payload: Any) -> RtReply:
        """Send a real-time command (``ESTOP``, ``HOLD``, ``CLEAR``) outside the window and
        wait for its ``RT_REPLY``: the board carries it out at once, ahead of frames lost or
        queued before it (``docs/protocol.md``, "Real-time commands"). Sent again with the
        same ``SEQ`` every resend timeout until answered (the board answers a copy without
        running it twice).

        Raises
        ------
        BoardError
            No answer after ``1 + window.max_resends`` sends.
        """
        cmd = payload.CMD
        if cmd not in REALTIME_COMMANDS:
            raise ValueError(f"{type(payload).__name__} is not a real-time command")
        seq = self._rt_seq
        self._rt_seq = (seq + 1) & 0xFF
        self._rt.pop((seq, cmd), None)
        frame = encode(seq, cmd, payload.pack())
        for _ in range(1 + self.window.max_resends):
            self._write([frame])
            end = self.link.now() + max(self.window.rto_s, 0.02)
            while self.link.now() < end:
                self._service(0.002)
                if (seq, cmd) in self._rt:
                    return self._rt.pop((seq, cmd))
        raise BoardError(f"no answer to the real-time {Cmd(cmd).name} after "
                         f"{1 + self.window.max_resends} sends: is a board on the link?")

    @locked
    def estop(self) -> None:
        """``ESTOP``: the board latches ``ESTOP`` at once (motors off, brakes engaged)."""
        self._need_session()
        self.realtime(Estop())

    @locked
    def hold(self) -> None:
        """``HOLD``: the board slows its job clock to a stop along the path, then holds."""
        self._need_session()
        self.realtime(Hold())

    @locked
    def stats(self, restart_max: bool = False) -> BoardStats:
        """The board's ``STATS`` (``restart_max``: its maxima, the longest step and gap,
        start again after this reply)."""
        self._need_session()
        r = self.request(Stats(Stats.RESTART_MAX if restart_max else 0))
        if not isinstance(r, StatsReply):
            raise BoardError(f"STATS was answered {_answer_text(r)}, not STATS_REPLY")
        return BoardStats.from_reply(r)

    # -- session -------------------------------------------------------------------------
    def _check_versions(self, hr: HelloReply) -> None:
        """The protocol and the firmware's major version must be ours, the encoders' bits
        the robot file's; another minor version is reported in :attr:`warnings`."""
        fw = f"{hr.fw_major}.{hr.fw_minor}.{hr.fw_patch}"
        if hr.protocol_version != PROTOCOL_VERSION:
            raise FirmwareMismatchError(
                f"the board speaks protocol version {hr.protocol_version} (firmware {fw}), "
                f"this host version {PROTOCOL_VERSION}")
        if hr.fw_major != FIRMWARE_MAJOR:
            raise FirmwareMismatchError(f"the board runs firmware {fw}; this host speaks to "
                                        f"firmware {FIRMWARE_MAJOR}.x")
        if hr.fw_minor != FIRMWARE_MINOR:
            msg = (f"the board runs firmware {fw}, this host was written for "
                   f"{FIRMWARE_MAJOR}.{FIRMWARE_MINOR}: "
                   + ("newer, features this host does not know may be there"
                      if hr.fw_minor > FIRMWARE_MINOR else
                      "older, features this host uses may be missing"))
            if msg not in self.warnings:
                self.warnings.append(msg)
        per_rev = self.robot.drive.encoder_counts_per_rev
        if hr.encoder_bits and 1 << hr.encoder_bits != per_rev:
            raise FirmwareMismatchError(
                f"the board's encoders count 2^{hr.encoder_bits} = {1 << hr.encoder_bits} a "
                f"turn, the robot file's [drive] encoder_counts_per_rev is {per_rev}: every "
                f"count would mean another length (fix the robot file, or the board's "
                f"HP_ENC_BITS)")

    @locked
    def connect(self, configure: bool = False) -> HelloReply:
        """``HELLO``, then compare versions and the configuration's CRC-32; configures an
        unconfigured board (or, with ``configure``, one configured for another robot).

        :attr:`first_hello` keeps the reply as it came and :attr:`configured_it` says whether
        this call configured the board (a board that reset has lost its configuration).

        Raises
        ------
        BoardError
            Wrong protocol or firmware version, too few channels, or a refused ``CONFIG``.
        ConfigMismatchError
            The board holds another robot's configuration and ``configure`` is False.
        """
        self.window.restart()
        self._answers.clear()
        self._sp_done.clear()
        self.hello = None
        self.unexpected_duplicates.clear()
        self.highest_sent = -1
        self.configured_it = False
        hr = patiently(self.link, lambda: self.request(Hello()), self.window.restart)
        if not isinstance(hr, HelloReply):
            raise BoardError(f"HELLO was answered {hr!r}, not HELLO_REPLY")
        self.first_hello = hr
        self._check_versions(hr)
        ours = self.config.crc32
        if hr.config_crc != ours:
            if hr.config_crc != 0 and not configure:
                raise ConfigMismatchError(
                    f"the board is configured for another robot: its CONFIG CRC-32 is "
                    f"0x{hr.config_crc:08x}, this robot's is 0x{ours:08x} (configure it for this "
                    f"robot to go on)"
                )
            if hr.n_tendons < self.map.n_tendons:
                raise BoardError(f"the board has {hr.n_tendons} channels, the robot "
                                 f"{self.map.n_tendons} tendons")
            answer = self.request(self.config)
            if isinstance(answer, Ack) and answer.code == AckCode.DUPLICATE:
                # a resend after a lost answer: processed, but accepted? The CRC tells.
                self.window.restart()
                check = self.request(Hello())
                if isinstance(check, HelloReply) and check.config_crc == ours:
                    answer = Ack(answer.seq, AckCode.APPLIED)
            if not (isinstance(answer, Ack) and answer.code == AckCode.APPLIED):
                raise BoardError(f"the board refused CONFIG ({_answer_text(answer)}): it takes a "
                                 f"configuration only when idle, without faults")
            hr = replace(hr, n_tendons=self.map.n_tendons, config_crc=ours)
            self.configured_it = True
        self.hello = hr
        log.info("HELLO: firmware %d.%d.%d, protocol %d, %d channels, queue %d, configuration "
                 "CRC-32 0x%08x", hr.fw_major, hr.fw_minor, hr.fw_patch, hr.protocol_version,
                 hr.n_tendons, hr.queue_capacity, hr.config_crc)
        return hr

    def _need_session(self) -> HelloReply:
        if self.hello is None:
            return self.connect()
        return self.hello

    @locked
    def status_reply(self) -> StatusReply:
        """The raw ``STATUS_REPLY``."""
        self._need_session()
        r = self.request(Status())
        if not isinstance(r, StatusReply):
            raise BoardError(f"STATUS was answered {_answer_text(r)}, not STATUS_REPLY")
        return r

    @locked
    def status(self) -> BoardStatus:
        """The board's report in the robot's units."""
        hr = self._need_session()
        r = self.status_reply()
        n = self.map.n_tendons
        counts = np.asarray(r.encoder_counts[:n], dtype=np.int64)
        plat: dict[str, Any] = {}
        if self.map.platform is not None and r.platform_steps is not None:
            flags = r.platform_flags or 0
            plat = dict(
                platform_z_m=float(self.map.platform.steps_to_z(r.platform_steps)),
                platform_homed=bool(flags & PlatformFlag.HOMED),
                platform_steps=r.platform_steps,
                platform_switch=bool(flags & PlatformFlag.SWITCH),
            )
        return BoardStatus(
            firmware_version=f"{hr.fw_major}.{hr.fw_minor}.{hr.fw_patch}",
            state=State(r.state).name.lower(),
            faults=fault_names(r.faults),
            tendon_lengths_m=[float(v) for v in self.map.counts_to_lengths(counts)],
            encoder_counts=[int(c) for c in counts],
            motor_permille=list(r.motor_permille[:n]),
            pressure_bar=r.pressure_mbar / 1000.0,
            queue_depth=r.queue_depth,
            last_applied_index=(None if r.last_applied_index == StatusReply.NONE_APPLIED
                                else r.last_applied_index),
            board_ms=r.board_ms,
            **plat,
            tension_N=list(r.tension_n[:n]) if r.tension_n else [],
            deenergised=bool(r.flags & StatusFlag.DEENERGISED),
            underrun=bool(r.flags & StatusFlag.UNDERRUN),
            over_tension=bool(r.flags & StatusFlag.TENSION),
            reset_cause=reset_cause_names(r.reset_cause),
        )

    # -- the platform axis ----------------------------------------------------------------
    @locked
    def home_platform(self, timeout_s: float | None = None) -> BoardStatus:
        """``HOME`` the platform axis to its limit switch and wait until it is homed.

        A stepper has no absolute position: the board refuses set-points (``NAK NOT_HOMED``)
        until it is homed. Homing seeks the switch at ``homing_speed_mps``, takes its position
        there as ``home_m``, and parks the platform at the travel's end by the switch.

        Parameters
        ----------
        timeout_s
            The longest wait, s of the link's clock (default: the longest seek, the far end
            of the travel to the switch and an eighth, at the homing speed, plus 5 s).

        Raises
        ------
        BoardError
            The robot has no platform axis, the board refused ``HOME`` (not idle, a fault),
            a fault while homing (``PLATFORM``: the switch was not found), or the timeout.
        """
        pm = self.map.platform
        if pm is None:
            raise NoPlatformAxisError("the robot file has no [drive.platform]: there is no "
                                      "platform axis to home")
        self._need_session()
        st = self.status_reply()
        self._check_faults(st.faults)
        a = self.request(Home())
        if isinstance(a, Ack) and a.code == AckCode.DUPLICATE:
            r = self.status_reply()  # a resend after a lost answer: did it start?
            if not (r.platform_flags or 0) & (PlatformFlag.HOMING | PlatformFlag.HOMED):
                a = self.request(Home())
        if not isinstance(a, Ack):
            raise BoardError(f"the board refused HOME ({_answer_text(a)}): it homes only when "
                             f"idle, without faults")
        far = pm.max_steps if not pm.switch_at_max else pm.min_steps
        longest = abs(far - pm.home_steps) * 9 / 8 / pm.homing_speed_sps
        deadline = self.link.now() + (longest + 5.0 if timeout_s is None else timeout_s)
        while True:
            r = self.status_reply()
            self._check_faults(r.faults)
            flags = r.platform_flags or 0
            if flags & PlatformFlag.HOMED and not flags & PlatformFlag.HOMING:
                return self.status()
            if self.link.now() > deadline:
                raise BoardError(f"the platform did not home within {deadline:.1f} s of link "
                                 f"time (at {r.platform_steps} steps)")
            self._service(0.02)

    def platform_steps(self, z_m: ArrayLike) -> np.ndarray:
        """Steps of platform positions ``platform_z_m`` (m), refused outside the travel.

        Raises
        ------
        BoardError
            The robot has no platform axis.
        DriveLimitError
            A position outside the travel (naming the value and the travel).
        """
        if self.map.platform is None:
            raise NoPlatformAxisError("the robot file has no [drive.platform]: there is no "
                                      "platform axis")
        return self.map.platform.z_to_steps(z_m)

    def make_setpoint(self, index: int, t_ms: int, counts: ArrayLike, pump_permille: int = 0,
                      flags: int = 0, platform_z_m: float | None = None) -> Setpoint:
        """The ``SETPOINT`` of one program row for this robot's board.

        ``counts`` (one per tendon) are checked against the travel, and the platform target
        is required (and checked) exactly when the robot file has ``[drive.platform]``. Send
        it with :meth:`send_setpoint`, in index order.

        Raises
        ------
        DriveLimitError
            Counts or the platform position outside their travel.
        ValueError
            A platform position for a robot without the axis, or none for one with it.
        """
        c = self.map.check_counts(np.asarray(counts), travel=True)
        if c.shape != (self.map.n_tendons,):
            raise HoseprintError(f"counts must be {self.map.n_tendons} counts, got shape {c.shape}")
        if (platform_z_m is None) != (self.map.platform is None):
            raise HoseprintError(
                "platform_z_m is required: the robot file has [drive.platform]"
                if platform_z_m is None else
                f"platform_z_m must be None: the robot file has no [drive.platform], got "
                f"{platform_z_m!r}")
        plat = None if platform_z_m is None else int(self.platform_steps(platform_z_m))
        return Setpoint(int(index), int(t_ms), tuple(int(v) for v in c), int(pump_permille),
                        int(flags), plat)

    @locked
    def send_setpoints(self, t_ms: ArrayLike, counts: ArrayLike,
                       platform_steps: ArrayLike | None = None) -> None:
        """Stream set-points ``0 … M−1`` (``RUN`` after the first) and wait for every answer.

        ``t_ms`` ``(M,)`` integer ms, ``counts`` ``(M, n_tendons)``, ``platform_steps`` ``(M,)``
        (required exactly when the robot has the platform axis). Checked against the board's
        travel and speed limits first (:meth:`DriveMap.check_counts_motion`,
        :meth:`PlatformMap.check_steps_motion`).

        Raises
        ------
        DriveLimitError
            A set-point the board would refuse.
        BoardError
            A refusal or no answer.
        """
        t = np.asarray(t_ms)
        c = self.map.check_counts(np.asarray(counts), travel=True)
        self.map.check_counts_motion(c, t)
        p = None
        if self.map.platform is not None:
            if platform_steps is None:
                raise HoseprintError("platform_steps are required: the robot file has "
                                 "[drive.platform]")
            p = np.asarray(platform_steps, dtype=np.int64)
            self.map.platform.check_z(self.map.platform.steps_to_z(p))
            self.map.platform.check_steps_motion(p, t)
        elif platform_steps is not None:
            raise HoseprintError("platform_steps must be None: the robot file has no "
                             "[drive.platform]")
        self._stream(t, c, p)

    @locked
    def clear(self) -> None:
        """``CLEAR`` the latched faults.

        Raises
        ------
        BoardError
            A fault condition persists (``NAK FAULTED``), naming the faults.
        """
        self._need_session()
        a = self.request(Clear())
        if isinstance(a, Nak):
            faults = fault_names(self.status_reply().faults)
            raise BoardError(f"the board refused CLEAR ({_answer_text(a)}): a fault condition "
                             f"persists (faults: {', '.join(faults) or 'none'})")

    # -- moves ---------------------------------------------------------------------------
    @locked
    def move_to_lengths(self, lengths_m: ArrayLike, tol_m: float = 5e-4,
                        settle_s: float = 5.0, platform_z_m: float | None = None,
                        hold: bool = False) -> BoardStatus:
        """Move every tendon to ``lengths_m`` (m, paper order), wait until the encoders are
        within ``tol_m`` of it, and return the final status.

        With the platform axis, the platform moves to ``platform_z_m`` (m; ``None``: it stays
        where it is) in the same move, and the move ends when its step count is there too.
        The lengths and the platform position are checked against the drive's limits before
        any frame is sent.

        With ``hold`` the job is not ended (no ``ABORT``): the board keeps holding the
        target, and the caller keeps the session alive (:meth:`keep_alive`) while it
        measures, then ends it (``request(Abort())``) or moves on.

        Raises
        ------
        DriveLimitError
            A length outside its tendon's travel (the tendon, the value and the limit named).
        BoardError
            A fault, a refused set-point, or no convergence within ``settle_s`` after the move.
        """
        lengths = self.map.check_lengths(lengths_m)
        if lengths.shape != (self.map.n_tendons,):
            raise HoseprintError(f"lengths_m must be {self.map.n_tendons} lengths, got shape "
                             f"{lengths.shape}")
        positive("tol_m", tol_m, error=HoseprintError)
        target = self.map.lengths_to_counts(lengths)
        plat = None if platform_z_m is None else int(self.platform_steps(platform_z_m))
        return self.move_to_counts(target, tol_counts=tol_m / self.map.metres_per_count,
                                   settle_s=settle_s, platform_steps=plat, hold=hold)

    @locked
    def move_to_counts(self, target: ArrayLike, tol_counts: float,
                       settle_s: float = 5.0, platform_steps: int | None = None,
                       hold: bool = False) -> BoardStatus:
        """Move to absolute counts (checked against the travel first) and the platform to
        ``platform_steps`` (``None``: where it is); see :meth:`move_to_lengths`."""
        goal = self.map.check_counts(np.asarray(target), travel=True)
        pm = self.map.platform
        if platform_steps is not None and pm is None:
            raise NoPlatformAxisError("the robot file has no [drive.platform]: there is no "
                                      "platform axis")
        st = self.status_reply()
        self._check_faults(st.faults)
        if pm is not None:
            if not (st.platform_flags or 0) & PlatformFlag.HOMED:
                raise BoardError("the platform axis is not homed: the board refuses to move "
                                 "before it is (hoseprint drive home)")
            p_start = int(st.platform_steps or 0)
            p_goal = p_start if platform_steps is None else int(platform_steps)
            pm.check_z(pm.steps_to_z(p_goal))
        a = self.request(Abort())
        if not isinstance(a, Ack):
            raise BoardError(f"the board refused ABORT before the move ({_answer_text(a)})")
        start = np.asarray(st.encoder_counts[:self.map.n_tendons], dtype=np.int64)
        plat = None
        if pm is None:
            t_ms, counts = move_profile(start.astype(np.float64), goal.astype(np.float64),
                                        SPEED_MARGIN * self.map.max_speed_cps,
                                        SPEED_MARGIN * self.map.max_accel_cps2)
        else:
            n = self.map.n_tendons
            v = np.append(np.full(n, float(self.map.max_speed_cps)), pm.max_speed_sps)
            a = np.append(np.full(n, float(self.map.max_accel_cps2)), pm.max_accel_sps2)
            t_ms, both = move_profile_axes(np.append(start, p_start).astype(np.float64),
                                           np.append(goal, p_goal).astype(np.float64),
                                           SPEED_MARGIN * v, SPEED_MARGIN * a)
            counts, plat = both[:, :n], both[:, n]
            pm.check_steps_motion(plat, t_ms)
        self.map.check_counts_motion(counts, t_ms)
        self._stream(t_ms, counts, plat)
        deadline = self.link.now() + t_ms[-1] / 1000.0 + settle_s
        last = len(t_ms) - 1
        prev: np.ndarray | None = None
        while True:
            r = self.status_reply()
            self._check_faults(r.faults)
            enc = np.asarray(r.encoder_counts[:self.map.n_tendons], dtype=np.int64)
            off = np.abs(enc - goal)
            platform_there = pm is None or (
                r.platform_steps == p_goal
                and not (r.platform_flags or 0) & PlatformFlag.MOVING)
            # settled: within the tolerance and at rest (a count at most since the last
            # report), so that the motors, off after the ABORT below, do not coast past it
            still = prev is not None and int(np.max(np.abs(enc - prev))) <= 1
            prev = enc
            if (r.last_applied_index == last and off.max() <= tol_counts and platform_there
                    and still):
                break
            if self.link.now() > deadline:
                k = int(np.argmax(off))
                if not platform_there:
                    raise BoardError(
                        f"the platform did not reach {p_goal} steps in {settle_s} s after the "
                        f"move: it is at {r.platform_steps}")
                raise BoardError(
                    f"the encoders did not settle within {tol_counts:.1f} counts of the target "
                    f"in {settle_s} s after the move: tendon {k + 1} is {int(off[k])} counts off"
                )
            self._service(0.02)
        if hold:  # the board holds the last set-point (drive measure reads the pose now)
            return self.status()
        self.request(Abort())  # the move is done: idle, the job and its index rule end
        return self.status()

    @locked
    def keep_alive(self, seconds: float) -> None:
        """Serve the link for ``seconds`` of its clock (answers, resends, heartbeats), e.g.
        while a held pose is measured, so the board's watchdog does not stop the motors."""
        end = self.link.now() + max(0.0, float(seconds))
        while self.link.now() < end:
            self._service(0.01)

    @locked
    def jog(self, tendon: int, delta_m: float, tol_m: float = 5e-4) -> BoardStatus:
        """Move one tendon (1-based, paper order) by ``delta_m`` from where it is."""
        n = self.map.n_tendons
        if isinstance(tendon, bool) or not isinstance(tendon, int) or not 1 <= tendon <= n:
            raise HoseprintError(f"tendon must be an integer 1 … {n}, got {tendon!r}")
        number("delta_m", delta_m, error=HoseprintError)
        lengths = np.asarray(self.status().tendon_lengths_m)
        lengths[tendon - 1] += delta_m
        return self.move_to_lengths(lengths, tol_m=tol_m)

    def _check_faults(self, bits: int) -> None:
        if bits:
            raise BoardError(f"the board has latched faults {', '.join(fault_names(bits))}: "
                             f"clear them first (hoseprint drive clear)")

    def _stream(self, t_ms: np.ndarray, counts: np.ndarray,
                platform_steps: np.ndarray | None = None) -> None:
        """Queue the set-points through the window (``RUN`` after the first) and wait until
        every one is answered; ``platform_steps`` ``(M,)``: the platform targets."""
        self._sp_done.clear()
        m = len(t_ms)
        ran = False
        deadline_per = self.timeout_s
        for i in range(m):
            deadline = self.link.now() + deadline_per + float(t_ms[-1]) / 1000.0
            self._wait_can_send(deadline, f"SETPOINT {i}")
            sp = Setpoint(i, int(t_ms[i]), tuple(int(c) for c in counts[i]),
                          platform_steps=(None if platform_steps is None
                                          else int(platform_steps[i])))
            self._write([self.window.send(sp, self.link.now())])
            self.highest_sent = max(self.highest_sent, sp.index)
            self._refusals()
            if not ran:
                self._wait_setpoints(1)
                a = self.request(Run())
                if isinstance(a, Ack) and a.code == AckCode.DUPLICATE:
                    st = self.status_reply()  # a resend after a lost answer: did it start?
                    if st.state != State.RUNNING:
                        a = Nak(a.seq, NakReason.FAULTED if st.faults else
                                NakReason.NOT_CONFIGURED)
                if isinstance(a, Nak):
                    raise BoardError(f"the board refused RUN ({_answer_text(a)})")
                ran = True
        self._wait_setpoints(m)

    def _wait_setpoints(self, k: int) -> None:
        deadline = self.link.now() + self.timeout_s + 2.0 * SETPOINT_PERIOD_S * k
        while len(self._sp_done) < k:
            self._refusals()
            if self.link.now() > deadline:
                raise BoardError(f"the board answered {len(self._sp_done)} of {k} set-points "
                                 f"within the deadline")
            self._service()
        self._refusals()

    def _refusals(self) -> None:
        for index, answer in self._sp_done.items():
            if isinstance(answer, Nak):
                faults = fault_names(self.status_reply().faults)
                raise BoardError(f"the board refused set-point {index} ({_answer_text(answer)}; "
                                 f"faults: {', '.join(faults) or 'none'})")


def _answer_text(a: Any) -> str:
    if isinstance(a, Nak):
        try:
            return f"NAK {NakReason(a.reason).name}"
        except ValueError:
            return f"NAK {a.reason}"
    if isinstance(a, Ack):
        return f"ACK {AckCode(a.code).name}"
    return type(a).__name__


__all__ = ["SETPOINT_PERIOD_S", "SPEED_MARGIN", "Board", "BoardError", "BoardStats",
           "BoardStatus", "ConfigMismatchError", "FirmwareMismatchError", "NoPlatformAxisError",
           "control_rate_hz",
           "fault_names", "move_profile", "move_profile_axes", "open_link"]
