"""The firmware's C headers, compiled with the system C compiler, agree byte for byte with the Python side."""

from __future__ import annotations

import random
import shutil
import subprocess
from pathlib import Path

import pytest

from tdlab.device import frames
from tdlab.emulator.firmware import RobotCore, Sensors
from system_packages import require

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE = ROOT / "firmware" / "tdlab_robot"
TOOL_SOURCE = ROOT / "firmware" / "host" / "frame_tool.c"


class FrameTool:
    """The compiled firmware headers behind a line protocol (firmware/host/frame_tool.c)."""

    def __init__(self, binary: Path):
        self.process = subprocess.Popen([str(binary)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)

    def ask(self, line: str) -> str:
        self.process.stdin.write(line + "\n")
        self.process.stdin.flush()
        return self.process.stdout.readline().strip()

    def close(self):
        self.process.stdin.close()
        self.process.wait(timeout=30)


@pytest.fixture(scope="module")
def tool(tmp_path_factory):
    compiler = require(shutil.which("cc"), "the system C compiler cc", "apt-get install -y gcc")
    binary = tmp_path_factory.mktemp("firmware") / "frame_tool"
    # -Werror and -pedantic: the headers must be clean C99, as avr-gcc will see them.
    subprocess.run([compiler, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O1", "-I", str(FIRMWARE),
                    str(TOOL_SOURCE), "-o", str(binary)], check=True, capture_output=True, timeout=120)
    tool = FrameTool(binary)
    yield tool
    tool.close()


def random_bytes(rng: random.Random, n: int) -> bytes:
    # Many zeros and many 0xff: the cases COBS has to get right.
    return bytes(rng.choice((0, 0, 255, rng.randrange(256))) for _ in range(n))


def test_crc16_xmodem_check_value_and_binascii():
    assert frames.crc16(b"123456789") == 0x31C3  # the CRC-16/XMODEM catalogue check value
    assert frames.crc16(b"") == 0


def test_cobs_known_encodings():
    # The examples of Cheshire & Baker's COBS (as tabled on Wikipedia).
    cases = {b"\x00": b"\x01\x01", b"\x00\x00": b"\x01\x01\x01", b"\x11\x22\x00\x33": b"\x03\x11\x22\x02\x33",
             b"\x11\x22\x33\x44": b"\x05\x11\x22\x33\x44", b"\x11\x00\x00\x00": b"\x02\x11\x01\x01\x01"}
    for raw, encoded in cases.items():
        assert frames.cobs_encode(raw) == encoded
        assert frames.cobs_decode(encoded) == raw
    run = bytes(range(1, 255))  # 254 non-zero bytes: one full block, then an empty one
    assert frames.cobs_encode(run) == b"\xff" + run + b"\x01"
    assert frames.cobs_decode(frames.cobs_encode(run + b"\x00\x05")) == run + b"\x00\x05"


def test_crc_and_cobs_agree_with_the_c_header(tool):
    rng = random.Random(8)
    for n in list(range(0, 12)) + [253, 254, 255, 256, 300, 508, 509, 700]:
        for _ in range(3 if n > 12 else 6):
            data = random_bytes(rng, n)
            assert tool.ask(f"crc {data.hex()}") == f"{frames.crc16(data):04x}"
            encoded = frames.cobs_encode(data)
            assert 0 not in encoded
            assert tool.ask(f"enc {data.hex()}") == encoded.hex()
            if n:
                assert tool.ask(f"dec {encoded.hex()}") == data.hex()
                assert frames.cobs_decode(encoded) == data


def test_malformed_cobs_is_refused_on_both_sides(tool):
    for bad in (b"\x05\x11\x22", b"\x03\x11\x00", b"\x00"):
        with pytest.raises(frames.FrameError):
            frames.cobs_decode(bad)
        assert tool.ask(f"dec {bad.hex()}") == "ERR"


def test_frame_bodies_and_their_checks_agree_with_the_c_header(tool):
    rng = random.Random(4)
    examples = [(frames.COMMAND, frames.command_payload(1, 400)), (frames.SENSE, b""),
                (frames.HELLO, frames.hello_payload(0xBEEF)),
                (frames.ACK, frames.ack_payload(65535, frames.DUPLICATE)),
                (frames.READINGS, frames.readings_payload(7, 3, 1, 513, [(1240, 0), (frames.NO_ECHO, 65535)])),
                (frames.WELCOME, frames.welcome_payload(0xBEEF, 500, 2, [-90, -45, 0, 45, 90]))]
    for frame_type, payload in examples:
        for seq, session in ((0, 0), (1, 1), (255, 65535), (256, 258), (65535, 7), (rng.randrange(65536), 9)):
            body = frames.pack_body(frame_type, seq, payload, session)
            assert tool.ask(f"pack {frame_type} {session} {seq} {payload.hex()}") == body.hex()
            assert tool.ask(f"check {body.hex()}") == "0"
            assert frames.unpack_body(body) == frames.Frame(frame_type, seq, payload, session)
    # Every refusal reason, in the same order on both sides.
    reasons = {"short": 1, "long": 2, "crc": 3, "version": 4, "type": 5, "length": 6}
    good = frames.pack_body(frames.COMMAND, 9, frames.command_payload(2, 100))

    def with_crc(head: bytes) -> bytes:
        return head + frames.crc16(head).to_bytes(2, "big")

    bad_bodies = {
        "short": good[:5], "long": with_crc(bytes(70)), "crc": good[:-1] + bytes([good[-1] ^ 1]),
        "version": with_crc(b"\x01" + good[1:-2]), "type": with_crc(b"\x02\x07" + good[2:-2]),
        "length": with_crc(good[:-3]),
    }
    for reason, body in bad_bodies.items():
        with pytest.raises(frames.FrameError) as refused:
            frames.unpack_body(body)
        assert refused.value.reason == reason
        assert tool.ask(f"check {body.hex()}") == str(reasons[reason])
    # Each single flipped bit of a frame is caught by the crc (a CRC-16 detects every 1-bit error).
    for bit in range(len(good) * 8):
        flipped = bytearray(good)
        flipped[bit // 8] ^= 1 << (bit % 8)
        with pytest.raises(frames.FrameError):
            frames.unpack_body(bytes(flipped))


def test_frame_reader_resynchronises_and_counts_refusals():
    reader = frames.FrameReader()
    a = frames.encode(frames.ACK, 1, frames.ack_payload(5, 0))
    b = frames.encode(frames.ACK, 2, frames.ack_payload(6, 0))
    corrupted = bytearray(a)
    corrupted[3] ^= 0x10
    got = reader.feed(b"\x00\x00" + bytes(corrupted) + b"\x17\x42" + b)  # noise glued to b's start
    assert got == [] and reader.rejected == 2  # the corrupted a, and b with the noise before it
    got = reader.feed(a[:4]) + reader.feed(a[4:] + b)  # a frame split across reads
    assert [f.seq for f in got] == [1, 2]
    assert reader.rejected == 2
    assert reader.feed(b"\x01" * 300 + b"\x00" + b) == [frames.decode(b[:-1])]  # an over-long run is dropped
    assert reader.reasons["long"] == 1


def core_script(rng: random.Random, core: RobotCore):
    """A session of frames, clock ticks and one-byte codes exercising every rule of the core.

    Frames carry the session the robot opened (read from the Python twin, whose replies the test checks
    against C's); some are replays of frames sent before, of this session or an earlier one, some jump
    beyond the seq window, some reuse the last seq with another type, some open a new session.
    """
    t = 0
    seq = 40000
    sent = []

    def frame(frame_type, payload, at_seq=None):
        body = frames.pack_body(frame_type, seq if at_seq is None else at_seq, payload, core.session)
        sent.append(body)
        return body

    yield ("body", t, frames.pack_body(frames.HELLO, seq, frames.hello_payload(77)))
    nonce, hello_seq = 77, seq
    for step in range(220):
        t += rng.choice((1, 5, 50, 120, 199, 200, 201, 450, 499, 500, 501, 700))
        kind = rng.random()
        if kind < 0.35:
            code = rng.choice((0, 1, 2, 3, 4, 5, 9, 255))
            ttl = rng.choice((0, 50, 150, 200, 400, 600, 1000, 65535))
            if rng.random() < 0.3:
                seq -= 1  # a retransmission of the previous seq
            seq = (seq + 1) & 0xFFFF
            yield ("body", t, frame(frames.COMMAND, frames.command_payload(code, ttl)))
        elif kind < 0.5:
            seq = (seq + 1) & 0xFFFF
            yield ("body", t, frame(frames.SENSE, b""))
        elif kind < 0.55:
            body = bytearray(frame(frames.COMMAND, frames.command_payload(1, 200), (seq + 1) & 0xFFFF))
            body[rng.randrange(len(body))] ^= 1 << rng.randrange(8)
            yield ("body", t, bytes(body))
        elif kind < 0.58:
            yield ("body", t, frames.pack_body(frames.ACK, seq, frames.ack_payload(1, 0), core.session))
        elif kind < 0.66 and sent:
            yield ("body", t, rng.choice(sent))  # a replay: of this session (an older seq) or an earlier one
        elif kind < 0.69:
            jump = rng.choice((frames.SEQ_WINDOW, frames.SEQ_WINDOW + 1, 30000))
            yield ("body", t, frame(frames.SENSE, b"", (seq + jump) & 0xFFFF))
        elif kind < 0.72:
            other = rng.choice(((frames.SENSE, b""), (frames.COMMAND, frames.command_payload(1, 100))))
            yield ("body", t, frame(*other, seq))  # the last seq again, maybe with another type
        elif kind < 0.76:
            if rng.random() < 0.4:  # the same HELLO again: the same session, unless something came since
                yield ("body", t, frames.pack_body(frames.HELLO, hello_seq, frames.hello_payload(nonce)))
            else:
                seq = (seq + rng.randrange(1, 5000)) & 0xFFFF
                nonce, hello_seq = rng.randrange(65536), seq
                yield ("body", t, frames.pack_body(frames.HELLO, seq, frames.hello_payload(nonce)))
        elif kind < 0.86:
            yield ("code", t, rng.choice((1, 2, 3, 4, 5, 0, 6)))
        else:
            yield ("tick", t, None)


def test_the_emulators_firmware_model_is_the_c_core(tool):
    """Same frames, same clock: the same replies, byte for byte, and the same servo pulses after each."""
    for seed in range(3):
        rng = random.Random(seed)
        first_session = (65534, 1, 300)[seed]  # the first seed wraps the session counter past 65535
        assert tool.ask(f"robot 500 {first_session}") == "ok"
        core = RobotCore(500, first_session=first_session)
        angles = [-90, 0, 45]
        sensors = Sensors([1240, frames.NO_ECHO, 3000], [0, None, 0], whiskers=2, angles=angles)
        replies = 0
        for what, t, data in core_script(rng, core):
            # the third sensor measured after the robot's clock: fresh, not "never measured"
            sensors.measured_ms = [max(0, t - 17), None, t + 3]
            assert tool.ask("sensors 3 2 1240 {} 1 -90 65535 0 0 0 3000 {} 1 45".format(max(0, t - 17), t + 3)) == "ok"
            if what == "body":
                reply, _, _ = core.on_body(data, t, sensors)
                answer = tool.ask(f"body {t} {data.hex()}")
                assert answer == ("-" if reply is None else reply.hex()), (what, t, data.hex())
                replies += reply is not None
            elif what == "code":
                core.on_code(data, t)
                tool.ask(f"code {t} {data}")
            else:
                core.tick(t)
                tool.ask(f"tick {t}")
            left, right = core.pulses()
            assert tool.ask("state") == f"{core.code} {int(core.moving)} {left} {right} {core.rejected} " \
                                        f"{core.watchdog_stops} {core.session} {core.stale}"
        assert replies > 50 and core.watchdog_stops > 0 and core.rejected > core.stale > 10
        assert core.session != first_session  # new sessions were opened


def test_sessions_and_the_seq_window_of_the_core():
    """A replay of an earlier session, an old or far-ahead seq: refused and counted; a retransmission is not."""
    core = RobotCore(500, first_session=7)
    sensors = Sensors(angles=[-90, -45, 0, 45, 90])

    def send(frame_type, seq, payload=b"", session=None, t=0):
        body = frames.pack_body(frame_type, seq, payload, core.session if session is None else session)
        reply = core.on_body(body, t, sensors)[0]
        return None if reply is None else frames.unpack_body(reply)

    assert send(frames.COMMAND, 1, frames.command_payload(1, 100), session=0) is None  # no session yet
    assert core.stale == 1 and core.pulses() == (0, 0)
    welcome = send(frames.HELLO, 100, frames.hello_payload(555), session=0)
    assert welcome.type == frames.WELCOME and welcome.session == 7 == core.session
    parsed = frames.parse_welcome(welcome.payload)
    assert (parsed.nonce, parsed.watchdog_ms, parsed.whiskers, parsed.angles) == (555, 500, 2, [-90, -45, 0, 45, 90])
    assert send(frames.HELLO, 100, frames.hello_payload(555), session=0).session == 7  # its retransmission: same
    ack = send(frames.COMMAND, 101, frames.command_payload(1, 1000))
    assert frames.parse_ack(ack.payload) == (101, frames.ACCEPTED) and ack.session == 7
    assert frames.parse_ack(send(frames.COMMAND, 101, frames.command_payload(1, 1000)).payload)[1] == frames.DUPLICATE
    assert send(frames.SENSE, 101) is None  # the last seq with another type: stale
    assert send(frames.COMMAND, 100, frames.command_payload(2, 1000)) is None  # older
    assert send(frames.COMMAND, 101 + frames.SEQ_WINDOW + 1, frames.command_payload(2, 1000)) is None  # too far
    assert core.stale == 4 and core.code == 1
    readings = frames.parse_readings(send(frames.SENSE, 101 + frames.SEQ_WINDOW).payload)  # the window's edge
    assert readings.flags & frames.FLAG_STALE and readings.rejected == 4
    assert not frames.parse_readings(send(frames.SENSE, 101 + frames.SEQ_WINDOW).payload).flags & frames.FLAG_STALE
    old = frames.pack_body(frames.COMMAND, 2000, frames.command_payload(1, 1000), 7)
    assert send(frames.HELLO, 3, frames.hello_payload(556), session=0).session == 8  # a new session ...
    assert core.code == 0 and core.pulses() == (0, 0)  # ... stops what the last one ran
    assert core.on_body(old, 0, sensors)[0] is None and core.stale == 5  # session 7's frame, replayed, is refused
    assert frames.parse_ack(send(frames.COMMAND, 4, frames.command_payload(3, 100)).payload)[1] == frames.ACCEPTED


def test_watchdog_motions_duplicates_and_ttl_of_the_core():
    core = RobotCore(500)
    core.on_body(frames.pack_body(frames.HELLO, 0, frames.hello_payload(1)), 0, Sensors())
    command = lambda seq, code, ttl, t: frames.parse_ack(frames.unpack_body(  # noqa: E731
        core.on_body(frames.pack_body(frames.COMMAND, seq, frames.command_payload(code, ttl), core.session), t,
                     Sensors())[0]
    ).payload)[1]
    assert core.pulses() == (0, 0)
    assert command(1, 1, 1000, 0) == frames.ACCEPTED and core.pulses() == (1700, 1300)
    core.tick(199)
    assert core.moving
    core.tick(200)
    assert not core.moving and core.pulses() == (1500, 1500)  # the motion ended on time, servos hold
    assert command(1, 1, 1000, 250) == frames.DUPLICATE and core.pulses() == (1500, 1500)  # never run twice
    assert not core.tick(749)
    assert core.tick(750) and core.pulses() == (0, 0) and core.watchdog_stops == 1  # 500 ms after the last command
    assert command(2, 4, 100, 800) == frames.ACCEPTED and core.pulses() == (1300, 1700)
    core.tick(900)
    assert not core.moving  # the backward motion (600 ms) was cut at its ttl
    assert command(3, 7, 100, 950) == frames.STOPPED and core.pulses() == (0, 0)
    assert command(4, 4, 1000, 2000) == frames.ACCEPTED
    assert not core.tick(2599) and core.pulses() == (1300, 1700)  # a running motion is not cut by the watchdog
    assert core.tick(2600) and core.pulses() == (0, 0)  # it ends at 600 ms, and the watchdog detaches then
    assert not core.tick(5000)  # a detached robot has nothing to stop
    assert core.watchdog_stops == 2


class ScriptedLink:
    """A framed link whose robot answers are scripted: each request gets the answers ``script`` makes for it."""

    def __new__(cls, script):
        from tdlab.device.links import FramedLink

        class Link(FramedLink):
            def _send(self, body):
                self.sent_bodies.append(frames.unpack_body(body))

            def _answers(self, deadline):
                yield from script(self, self.sent_bodies[-1])

        link = Link(ack_timeout_ms=5, retries=1, stop_code=0)
        link.sent_bodies = []
        return link


def test_the_python_link_opens_a_session_and_refuses_stale_answers():
    from tdlab.device.links import LinkError

    robot = RobotCore(500, first_session=300)
    old = []  # the robot's answers of an earlier session, replayed by a second writer
    last = []

    def script(link, request):
        body = frames.pack_body(request.type, request.seq, request.payload, request.session)
        answer = robot.on_body(body, 0, Sensors(angles=[-90, 0, 90]))[0]
        for replayed in old:
            yield replayed
        if request.type == frames.COMMAND and last:
            yield last[-1]  # the robot's previous answer, read again: its seq is not newer
        if answer is not None:
            last.append(frames.unpack_body(answer))
            yield last[-1]

    link = ScriptedLink(script)
    welcome = link.handshake()
    assert link.session == 300 and welcome.angles == [-90, 0, 90] and welcome.watchdog_ms == 500
    assert link.command(1, 200) == frames.ACCEPTED
    old.append(frames.unpack_body(frames.pack_body(frames.ACK, 7, frames.ack_payload(link.seq, frames.ACCEPTED), 299)))
    assert link.sense().acked_seq == (link.seq - 1) & 0xFFFF
    assert link.counters["stale_session"] == 1
    assert link.command(2, 200) == frames.ACCEPTED  # the READINGS of before, read again: stale seq
    assert link.counters["stale_session"] == 2 and link.counters["stale_seq"] == 2
    old[:] = []
    # A robot that was reset under the link (a new session of its own) answers nothing the link accepts.
    robot.on_body(frames.pack_body(frames.HELLO, 1, frames.hello_payload(5)), 0, Sensors())
    with pytest.raises(LinkError, match="no valid answer"):
        link.command(1, 200)


def test_check_rays_names_both_sides():
    from tdlab.device.config import ConfigError
    from tdlab.device.links import check_rays

    welcome = frames.parse_welcome(frames.welcome_payload(1, 500, 2, [-90, -45, 0, 45, 90]))
    check_rays([-90, -45.0, 0, 45, 90], welcome)
    for rays in ([-60, 0, 60], [90, 45, 0, -45, -90]):
        with pytest.raises(ConfigError, match=r"config.sensors.rays: .* reports sensors at \[-90, -45, 0, 45, 90\]"):
            check_rays(rays, welcome)
