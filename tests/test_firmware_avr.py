"""The firmware that is flashed, tested: the sketch built for the ATmega328P and run on simavr.

``make -C firmware`` builds ``tdlab_robot.elf`` with Debian's AVR toolchain;
``firmware/sim/tdlab_sim.c``, a small harness against libsimavr, runs it at
16 MHz with the robot's hardware modelled (servo pins, whiskers, five
HC-SR04s, an I²C master; see its header).  Both are built once per source
version into a cache folder under the system's temporary directory, never
committed.  The tests run in lockstep: emulated time advances only when a
test says so, so every timing below is the firmware's own, measured in
emulated time, whatever the load of the machine.  The last test drives an
exported policy through the binary over a pseudo-terminal (simavr's
``uart_pty`` part) with ``tdlab drive``.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from tdlab.device import frames
from system_packages import require

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE = ROOT / "firmware"
PACKAGES = "Debian's gcc-avr, avr-libc, arduino-core-avr, simavr, libsimavr-dev and libelf-dev"
INSTALL = "apt-get install -y gcc-avr avr-libc arduino-core-avr simavr libsimavr-dev libelf-dev"
ARDUINO_CORE = Path("/usr/share/arduino/hardware/arduino/avr/cores/arduino/Arduino.h")
SIMAVR_HEADER = Path("/usr/include/simavr/sim_avr.h")

LEFT, RIGHT = 13, 12  # the servo pins
TRIGGERS, ECHOES = (2, 4, 8, 10, 14), (3, 6, 9, 11, 15)  # the default build's HC-SR04 pins
PULSES = {1: (1700, 1300), 2: (1700, 1700), 3: (1300, 1300), 4: (1300, 1700)}
MOTION_MS = {1: 200, 2: 200, 3: 200, 4: 600}
SERVO_FRAME_MS = 20  # a servo pulse every 20 ms
TOL = 12  # µs: a pulse is 1.0-1.4 µs longer than asked, up to ~10 µs when another interrupt delays its end


def _sources_digest() -> str:
    digest = hashlib.sha256()
    for path in sorted(p for p in FIRMWARE.rglob("*") if p.is_file() and "build" not in p.parts):
        digest.update(str(path.relative_to(FIRMWARE)).encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()[:16]


@pytest.fixture(scope="session")
def built():
    """``(harness, elf)``: the firmware and the simavr harness, built once per source version."""
    found = all((shutil.which("avr-gcc"), shutil.which("avr-size"), shutil.which("make"), shutil.which("cc"),
                 ARDUINO_CORE.is_file(), SIMAVR_HEADER.is_file(), Path("/usr/include/gelf.h").is_file()))
    require("yes" if found else None, PACKAGES, INSTALL)
    cache = Path(tempfile.gettempdir()) / "tdlab-firmware-avr" / _sources_digest()
    elf, harness = cache / "tdlab_robot.elf", cache / "tdlab_sim"
    if not (elf.is_file() and harness.is_file()):
        cache.parent.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(dir=cache.parent))  # built aside, then moved in whole: no half-built cache
        make = subprocess.run(["make", "-C", str(FIRMWARE), f"BUILD={work}/build", "-j2"], capture_output=True,
                              text=True, timeout=600)
        assert make.returncode == 0, make.stdout[-2000:] + make.stderr[-2000:]
        shutil.copy(work / "build" / "tdlab_robot.elf", work / "tdlab_robot.elf")
        subprocess.run(["cc", "-O2", "-Wall", "-Wextra", "-Werror", "-I/usr/include/simavr",
                        str(FIRMWARE / "sim" / "tdlab_sim.c"), "-lsimavr", "-lsimavrparts", "-lelf", "-lpthread",
                        "-lutil", "-o", str(work / "tdlab_sim")], check=True, capture_output=True, timeout=300)
        shutil.rmtree(work / "build")
        try:
            os.rename(work, cache)
        except OSError:  # another run got there first
            shutil.rmtree(work, ignore_errors=True)
    return harness, elf


class Avr:
    """The binary on simavr in lockstep (``firmware/sim/tdlab_sim.c``'s line protocol)."""

    def __init__(self, built):
        harness, elf = built
        sonars = [arg for t, e in zip(TRIGGERS, ECHOES) for arg in ("--sonar", f"{t}:{e}")]
        self.process = subprocess.Popen([str(harness), *sonars, str(elf)], stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, text=True)
        self.reader = frames.FrameReader()
        self.seq = 1000
        self.session = 0

    def ask(self, line: str) -> str:
        self.process.stdin.write(line + "\n")
        self.process.stdin.flush()
        answer = self.process.stdout.readline().strip()
        assert not answer.startswith(("crashed", "?")), answer
        return answer

    def run(self, ms: float) -> float:
        """Advance emulated time; returns it (ms)."""
        return float(self.ask(f"run {ms}").split()[1]) / 1000.0

    def now(self) -> float:
        return float(self.ask("time")) / 1000.0

    def send(self, data: bytes) -> float:
        """Bytes on the UART; returns the emulated time (ms) they start arriving."""
        self.ask("serial " + data.hex())
        return self.now()

    def received(self) -> list:
        out = self.ask("out")
        return [] if out == "-" else self.reader.feed(bytes.fromhex(out))

    def edges(self) -> list:
        out = self.ask("edges")
        return [] if out == "-" else [(int(p), int(v), float(t) / 1000.0) for p, v, t in
                                      (e.split(":") for e in out.split())]

    def frame(self, frame_type, payload=b"", seq=None, session=None) -> bytes:
        if seq is None:
            self.seq += 1
        return frames.encode(frame_type, self.seq if seq is None else seq, payload,
                             self.session if session is None else session)

    def answer(self, data: bytes, wait_ms: float = 40):
        """Send a frame; its answer, or None if none comes within ``wait_ms`` (a ping's pulseIn() holds
        loop() for up to 25 ms, so an answer may take that long)."""
        self.sent_at = self.send(data)
        got = []
        waited = 0.0
        while not got and waited < wait_ms:
            self.answered_at = self.run(1)
            waited += 1
            got = self.received()
        assert len(got) <= 1, got
        return got[0] if got else None

    def hello(self, nonce=4242) -> frames.Welcome:
        self.seq += 1
        welcome = self.answer(frames.encode(frames.HELLO, self.seq, frames.hello_payload(nonce), 0))
        assert welcome.type == frames.WELCOME and frames.parse_welcome(welcome.payload).nonce == nonce
        self.session = welcome.session
        return frames.parse_welcome(welcome.payload)

    def command(self, code, ttl=1000, **kw):
        ack = self.answer(self.frame(frames.COMMAND, frames.command_payload(code, ttl), **kw))
        return None if ack is None else frames.parse_ack(ack.payload)

    def sense(self, **kw):
        readings = self.answer(self.frame(frames.SENSE, **kw))
        return None if readings is None else frames.parse_readings(readings.payload)

    def close(self):
        self.process.stdin.close()
        self.process.wait(timeout=30)


@pytest.fixture
def avr(built):
    robot = Avr(built)
    robot.run(50)  # setup() has run
    yield robot
    robot.close()


def pulses(edges, pin) -> list:
    """``(rise_ms, width_us)`` of each complete pulse on ``pin``."""
    out, rose = [], None
    for p, level, t in edges:
        if p != pin:
            continue
        if level:
            rose = t
        elif rose is not None:
            out.append((rose, (t - rose) * 1000.0))
            rose = None
    return out


def test_framing_duplicates_corrupt_frames_and_replays_on_the_binary(avr):
    assert not [e for e in avr.edges() if e[0] in (LEFT, RIGHT) and e[1]]  # no pulse from power-up on
    welcome = avr.hello()
    assert (welcome.watchdog_ms, welcome.whiskers, welcome.angles) == (500, 2, [-90, -45, 0, 45, 90])
    first_session = avr.session
    assert avr.command(1) == (avr.seq, frames.ACCEPTED)
    assert avr.command(1, seq=avr.seq) == (avr.seq, frames.DUPLICATE)  # a retransmission: not run again
    good = avr.frame(frames.COMMAND, frames.command_payload(3, 1000))
    bad = bytearray(good)
    bad[4] ^= 0x10
    assert avr.answer(b"\x00" + bytes(bad) + b"\x17\x42\x00") is None  # corrupted, then noise: no answer
    readings = avr.sense()
    assert readings.rejected == 2 and not readings.flags & frames.FLAG_STALE
    replay = avr.frame(frames.COMMAND, frames.command_payload(4, 1000))
    assert frames.decode(replay[:-1]).session == first_session
    avr.seq -= 1
    avr.hello(nonce=77)  # a new session: its number is the next one, and the robot stopped
    assert avr.session == first_session + 1
    assert avr.sense().flags & frames.FLAG_DETACHED
    assert avr.answer(replay) is None  # a frame of the earlier session, replayed: refused, counted
    assert avr.command(2, seq=avr.seq - 5) is None  # an older seq of this session: refused, counted
    readings = avr.sense()
    assert readings.rejected == 4 and readings.flags & frames.FLAG_STALE and readings.flags & frames.FLAG_DETACHED
    avr.edges()
    avr.run(100)
    assert not pulses(avr.edges(), LEFT)  # nothing the refused frames asked for ran


@pytest.mark.parametrize("code", [1, 2, 3, 4])
def test_every_motion_pulse_widths_and_duration(avr, code):
    avr.hello()
    avr.edges()
    sent = avr.now()
    assert avr.command(code) == (avr.seq, frames.ACCEPTED)
    avr.run(MOTION_MS[code] + 200)
    edges = avr.edges()
    left, right = pulses(edges, LEFT), pulses(edges, RIGHT)
    moving = [(t, w) for t, w in left if abs(w - PULSES[code][0]) < TOL]
    held = [(t, w) for t, w in left if abs(w - 1500) < TOL]
    assert len(moving) + len(held) == len(left)  # every pulse is the motion's or the stop pulse, within 5 µs
    end = moving[-1][0]
    assert all(abs(w - PULSES[code][1]) < TOL for t, w in right if t <= end + 5)  # it follows the left's, 1.7 ms on
    assert all(abs(w - 1500) < TOL for t, w in right if t > end + 5) and all(t > end for t, _ in held)
    assert moving[0][0] - sent < 26 + SERVO_FRAME_MS  # after a ping at most, with the next servo frame
    duration = end + SERVO_FRAME_MS - moving[0][0]  # its pulses, 20 ms a frame
    assert MOTION_MS[code] - SERVO_FRAME_MS <= duration <= MOTION_MS[code] + SERVO_FRAME_MS, duration
    if code == 4:  # 600 ms: past the 500 ms watchdog, which detaches the servos as the motion ends
        assert not held
    else:
        assert held and held[0][0] - end == pytest.approx(SERVO_FRAME_MS, abs=1)


def test_ttl_hold_and_stop_codes(avr):
    avr.hello()
    avr.edges()
    avr.command(4, ttl=100)  # backward, cut at its 100 ms time-to-live
    avr.run(300)
    left = pulses(avr.edges(), LEFT)
    moving = [t for t, w in left if abs(w - 1300) < TOL]
    assert 4 <= len(moving) <= 6 and all(abs(w - 1500) < TOL for t, w in left if t > moving[-1])
    assert avr.command(5) == (avr.seq, frames.ACCEPTED)  # nothing: held at the stop pulse
    avr.run(200)
    held = pulses(avr.edges(), RIGHT)
    assert len(held) >= 9 and all(abs(w - 1500) < TOL for _, w in held)
    assert avr.command(0) == (avr.seq, frames.STOPPED)  # stop: detached, no pulse at all
    avr.run(100)
    assert not [e for e in avr.edges() if e[0] in (LEFT, RIGHT) and e[1]]


def test_the_watchdog_stops_the_servos_within_520_ms_of_emulated_silence(avr):
    avr.hello()
    avr.edges()
    avr.command(5)  # hold: the servos pulse at 1500 µs until the watchdog
    last_frame = avr.sent_at + len(avr.frame(frames.COMMAND, frames.command_payload(5, 1000), seq=0)) * 0.0868
    avr.run(800)
    left = pulses(avr.edges(), LEFT)
    assert left and all(abs(w - 1500) < TOL for _, w in left)
    stopped = left[-1][0] + left[-1][1] / 1000.0  # the end of the last pulse
    # no pulse starts 500 ms after the frame's last byte; one starts within the 20 ms before
    assert 480 < stopped - last_frame <= 520 and left[-1][0] - last_frame <= 500, stopped - last_frame
    readings = avr.sense()
    assert readings.flags & frames.FLAG_WATCHDOG and readings.flags & frames.FLAG_DETACHED


def test_sensor_ages_and_distances_are_what_the_echoes_say(avr):
    """The ages are the time since each echo, never "never measured" (the sketch read its clock too early)."""
    distances = [300, 800, 1500, 2500, 0]  # mm; the fifth hears no echo
    for i, mm in enumerate(distances):
        avr.ask(f"echo {i} {mm}")
    avr.hello()
    pings = {t: [] for t in TRIGGERS}
    readings = []
    for step in range(12):  # a 5 Hz drive: a command, its ACK, a SENSE
        avr.command(1 if step % 2 else 2, ttl=400)
        avr.run(150)
        sense = avr.sense()
        # when the firmware built its answer: the answer's bytes (at 115200 baud) before it was complete
        answered = avr.answered_at - (len(frames.cobs_encode(frames.pack_body(frames.READINGS, 0, frames.readings_payload(
            0, 0, 0, 0, sense.rays)))) + 1) * 0.0868
        readings.append((answered, sense))
        for pin, level, t in avr.edges():
            if pin in pings and not level:
                pings[pin].append(t)
    ages = [[age for _, age in r.rays] for _, r in readings[4:]]
    assert all(a != frames.AGE_UNKNOWN for row in ages for a in row), ages
    for sent, r in readings[4:]:
        for i, (distance, age) in enumerate(r.rays):
            if distances[i]:
                assert distance == pytest.approx(distances[i], abs=3), (i, distance)  # (pulseIn() read 2.5 % short)
                # the echo ends 0.2 ms + the flight after the trigger: the age is the time since then
                flight = 0.2 + distances[i] * 2 / 343.0
                echo_end = max(t + flight for t in pings[TRIGGERS[i]] if t + flight < sent + 1)
                # (millis() ticks every 1.024 ms and skips one every 42; the test steps 1 ms)
                assert -3 <= (sent - echo_end) - age <= 3, (i, sent, echo_end, age)
            else:
                assert distance == frames.NO_ECHO
            assert age <= 5 * 30 + 60  # each sensor in turn, 30 ms apart


def test_i2c_one_byte_codes_and_framed_mode_on_the_binary(avr):
    def i2c_write(data: bytes):
        assert avr.ask(f"i2c_write 4 {data.hex()}") == "ok"

    def i2c_read() -> frames.Frame:
        return frames.unpack_i2c_reply(bytes.fromhex(avr.ask("i2c_read 4 32")))

    avr.edges()
    i2c_write(b"\x02")  # the thesis' Pi: one byte, left
    avr.run(300)
    edges = avr.edges()
    assert any(abs(w - 1700) < TOL for _, w in pulses(edges, LEFT)) and any(abs(w - 1700) < TOL for _, w in
                                                                           pulses(edges, RIGHT))
    i2c_write(b"\x04")  # backward, 600 ms
    avr.run(300)
    edges = avr.edges()
    backward = [t for t, w in pulses(edges, LEFT) if abs(w - 1300) < TOL]
    assert len(backward) >= 12 and all(abs(w - 1700) < TOL for t, w in pulses(edges, RIGHT) if t >= backward[0])
    i2c_write(b"\x09")  # any other value detaches
    avr.run(100)
    assert not [e for e in avr.edges() if e[0] in (LEFT, RIGHT) and e[1]]
    assert avr.ask("i2c_write 5 01") == "nack"  # nobody at 0x05
    # Framed: HELLO, then a COMMAND and a SENSE in the session; the answers are read back.
    i2c_write(frames.pack_body(frames.HELLO, 10, frames.hello_payload(9)))
    avr.run(30)
    welcome = i2c_read()
    assert welcome.type == frames.WELCOME and frames.parse_welcome(welcome.payload).angles == [-90, -45, 0, 45, 90]
    i2c_write(frames.pack_body(frames.COMMAND, 11, frames.command_payload(1, 100), welcome.session))
    avr.run(30)
    ack = i2c_read()
    assert ack.session == welcome.session and frames.parse_ack(ack.payload) == (11, frames.ACCEPTED)
    assert any(abs(w - 1700) < TOL for _, w in pulses(avr.edges(), LEFT))
    i2c_write(frames.pack_body(frames.COMMAND, 11, frames.command_payload(1, 100), welcome.session - 1))
    avr.run(30)
    i2c_write(frames.pack_body(frames.SENSE, 12, b"", welcome.session))
    avr.run(30)
    readings = frames.parse_readings(i2c_read().payload)
    assert readings.acked_seq == 12 and len(readings.rays) == frames.MAX_I2C_RAYS  # 4 of 5 fit in 32 bytes
    assert readings.flags & frames.FLAG_STALE and readings.rejected == 1  # the other session's frame


def test_an_exported_policy_drives_the_binary_over_a_pty(built, tmp_path):
    """``tdlab drive`` over simavr's uart_pty: the handshake, rays from the modelled HC-SR04s, the stop."""
    import tdlab
    from tdlab.export import export_policy

    rays = [-90, -45, 0, 45, 90]
    run = tmp_path / "run"
    tdlab.run("robot-collision-avoidance", seeds=1, episodes=3, test_episodes=1,
              set={"env.rays": rays}).save(run, plots=False)
    export_policy(run, 0, tmp_path / "policy.json")
    config = tmp_path / "robot.json"
    # simavr on a loaded machine runs slower than real time: patient answers, and ages in emulated ms
    config.write_text(json.dumps({"sensors": {"rays": rays, "max_age_ms": 1000},
                                  "link": {"ack_timeout_ms": 110, "retries": 3, "startup_ms": 20000}}))
    harness, elf = built
    sim = subprocess.Popen([str(harness), "--pty", *[a for t, e in zip(TRIGGERS, ECHOES) for a in
                                                     ("--sonar", f"{t}:{e}")], str(elf)],
                           stdout=subprocess.PIPE, text=True)
    try:
        device = sim.stdout.readline().strip()
        assert device.startswith("/dev/"), device
        log = tmp_path / "steps.jsonl"
        drive = subprocess.run([sys.executable, "-m", "tdlab.cli", "drive", str(tmp_path / "policy.json"),
                                "--robot", f"serial:{device}", "--config", str(config), "--steps", "8",
                                "--log", str(log)], capture_output=True, text=True, timeout=300)
    finally:
        sim.terminate()
        sim.wait(timeout=30)
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    summary = lines[-1]["summary"]
    assert drive.returncode == 4 and summary["outcome"] == "steps", drive.stderr[-2000:]
    steps = [s for s in lines[:-1] if "step" in s]
    assert len(steps) == 8 and all(s["status"] == "accepted" for s in steps)
    # The modelled echoes, or (simavr runs slower than real time on a busy machine, so the first step may
    # come before a sensor's first ping) a ray the drive marks as a fault: never a 0 taken as a distance.
    readings = [(d, fault) for s in steps for d, fault in zip(s["raw"]["distance_mm"], s["faults"])]
    assert all(abs(d - 1000) <= 3 or fault is not None for d, fault in readings), steps
    assert sum(abs(d - 1000) <= 3 and fault is None for d, fault in readings) >= len(readings) // 2, steps
    assert summary["stop_acknowledged"] and summary["link"]["stale_session"] == 0
