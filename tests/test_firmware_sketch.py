"""The Arduino sketch itself, compiled on this computer against stand-ins of the Arduino core, and run.

``firmware/host/stubs`` provide ``millis()``, the serial port, ``Wire`` and ``Servo``;
``firmware/host/sketch_host.cpp`` includes ``tdlab_robot.ino`` and drives its
``setup()``/``loop()``.  So the glue of the sketch (byte handling, the I²C
callbacks, the servo outputs) is tested, not only its C core.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from tdlab.device import frames
from system_packages import require

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def sketch_binary(tmp_path_factory):
    compiler = require(shutil.which("c++"), "the system C++ compiler c++", "apt-get install -y g++")
    binary = tmp_path_factory.mktemp("sketch") / "sketch_host"
    subprocess.run([compiler, "-std=c++11", "-Wall", "-Wextra", "-Werror", "-I", str(ROOT / "firmware/host/stubs"),
                    "-I", str(ROOT / "firmware/tdlab_robot"), str(ROOT / "firmware/host/sketch_host.cpp"), "-o",
                    str(binary)], check=True, capture_output=True, timeout=180)
    return binary


class Sketch:
    def __init__(self, binary):
        self.process = subprocess.Popen([str(binary)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)

    def ask(self, line: str) -> str:
        self.process.stdin.write(line + "\n")
        self.process.stdin.flush()
        return self.process.stdout.readline().strip()

    def at(self, ms: int) -> None:
        self.ask(f"ms {ms}")
        self.ask("loop")

    def servos(self):
        return tuple(int(v) for v in self.ask("servos").split())

    def serial_frames(self) -> list:
        out = self.ask("out")
        reader = frames.FrameReader()
        return [] if out == "-" else reader.feed(bytes.fromhex(out))

    def close(self):
        self.process.stdin.close()
        self.process.wait(timeout=30)


@pytest.fixture
def sketch(sketch_binary):
    s = Sketch(sketch_binary)
    yield s
    s.close()


SESSION = [0]


def open_session(sketch, seq=6, at=1):
    """HELLO over serial; the session number the sketch gave (later frames carry it)."""
    sketch.ask("serial " + frames.encode(frames.HELLO, seq, frames.hello_payload(4242)).hex())
    sketch.at(at)
    (welcome,) = sketch.serial_frames()
    assert welcome.type == frames.WELCOME and frames.parse_welcome(welcome.payload).nonce == 4242
    assert frames.parse_welcome(welcome.payload).angles == [-90, -45, 0, 45, 90]  # the default build's sensors
    SESSION[0] = welcome.session
    return welcome.session


def command(seq, code, ttl=1000):
    return frames.encode(frames.COMMAND, seq, frames.command_payload(code, ttl), SESSION[0]).hex()


def test_serial_commands_run_without_blocking_and_the_watchdog_detaches(sketch):
    assert sketch.servos() == (0, 0)  # detached from power-up until a command arrives
    open_session(sketch)
    sketch.ask("serial " + command(7, 1))
    sketch.at(1000)
    (ack,) = sketch.serial_frames()
    assert ack.type == frames.ACK and frames.parse_ack(ack.payload) == (7, frames.ACCEPTED)
    assert sketch.servos() == (1700, 1300)  # forward: the thesis' pulses
    sketch.at(1199)
    assert sketch.servos() == (1700, 1300)
    sketch.at(1200)
    assert sketch.servos() == (1500, 1500)  # 200 ms later the motion ends, by the clock, not by delay()
    sketch.ask("serial " + command(7, 1))  # a retransmission
    sketch.at(1300)
    assert frames.parse_ack(sketch.serial_frames()[0].payload) == (7, frames.DUPLICATE)
    assert sketch.servos() == (1500, 1500)
    sketch.at(1799)
    assert sketch.servos() == (1500, 1500)
    sketch.at(1800)
    assert sketch.servos() == (0, 0)  # 500 ms without a command: the watchdog detached the servos
    sketch.ask("pin 7 0")  # the right whisker closes (pulls its pin low)
    sketch.ask("serial " + frames.encode(frames.SENSE, 8, b"", SESSION[0]).hex())
    sketch.at(1810)
    (readings,) = sketch.serial_frames()
    parsed = frames.parse_readings(readings.payload)
    assert parsed.acked_seq == 8 and parsed.whiskers == 2
    assert parsed.flags & frames.FLAG_WATCHDOG and parsed.flags & frames.FLAG_DETACHED


def test_corrupted_serial_frames_are_refused_counted_and_not_run(sketch):
    open_session(sketch, seq=0)
    good = bytes.fromhex(command(1, 3))
    bad = bytearray(good)
    bad[3] ^= 0x04
    sketch.ask("serial 00" + bytes(bad).hex() + "1742")  # noise after it, then the good frame's delimiter resyncs
    sketch.ask("serial 00" + good.hex())
    sketch.at(10)
    acks = sketch.serial_frames()
    assert [frames.parse_ack(a.payload) for a in acks] == [(1, frames.ACCEPTED)]
    assert sketch.servos() == (1300, 1300)  # right
    sketch.ask("serial " + frames.encode(frames.SENSE, 2, b"", SESSION[0]).hex())
    sketch.at(20)
    assert frames.parse_readings(sketch.serial_frames()[0].payload).rejected == 2


def test_i2c_one_byte_codes_and_framed_bodies(sketch):
    sketch.ask("i2c 02")  # the thesis' Pi writes one byte: left
    sketch.at(100)
    assert sketch.servos() == (1700, 1700)
    sketch.ask("i2c 04")  # backward: 600 ms
    sketch.at(200)
    assert sketch.servos() == (1300, 1700)
    sketch.at(799)
    assert sketch.servos() == (1300, 1700)
    sketch.at(800)  # the motion (600 ms) ends; the watchdog (500 ms) waited for it, and detaches now
    assert sketch.servos() == (0, 0)
    sketch.ask("i2c 05")  # nothing: held at the stop pulse
    sketch.at(805)
    assert sketch.servos() == (1500, 1500)
    sketch.ask("i2c 09")  # any other value detaches
    sketch.at(810)
    assert sketch.servos() == (0, 0)
    sketch.ask("i2c " + frames.pack_body(frames.HELLO, 299, frames.hello_payload(9)).hex())
    sketch.at(850)
    welcome = frames.unpack_i2c_reply(bytes.fromhex(sketch.ask("request")))
    assert welcome.type == frames.WELCOME and frames.parse_welcome(welcome.payload).nonce == 9
    body = frames.pack_body(frames.COMMAND, 300, frames.command_payload(1, 100), welcome.session)
    sketch.ask("i2c " + body.hex())
    sketch.at(900)
    reply = bytes.fromhex(sketch.ask("request"))
    assert len(reply) == frames.I2C_REPLY_SIZE
    answer = frames.unpack_i2c_reply(reply)
    assert answer.type == frames.ACK and frames.parse_ack(answer.payload) == (300, frames.ACCEPTED)
    assert sketch.servos() == (1700, 1300)
    sketch.at(1000)
    assert sketch.servos() == (1500, 1500)  # cut at its 100 ms time-to-live
