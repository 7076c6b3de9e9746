#!/usr/bin/env python3
"""A minimal X-ray controller for the VesselNav controller link, written from docs/protocol.md.

Opens a serial port (or a pseudo-terminal's /dev/pts/N) with pyserial, optionally puts line noise
on it, sends Configure and Arm, then prints one JSON line per message received until the idle
Status that ends the armed run (the Status answering Arm is the running one, state 2).

    venv/bin/python tools/controller_client.py /dev/pts/N --frames 2 [--noise]
"""
import argparse
import binascii
import json
import struct
import sys

import serial

VERSION = 1
TYPES = {0x01: "Configure", 0x02: "Arm", 0x03: "Disarm", 0x04: "GetStatus",
         0x81: "Status", 0x82: "FrameDone", 0x83: "Result", 0x8F: "Error"}


def cobs_encode(data: bytes) -> bytes:
    out = bytearray()
    block = bytearray()
    for b in data:
        if b == 0:
            out.append(len(block) + 1)
            out += block
            block.clear()
        else:
            block.append(b)
            if len(block) == 254:
                out.append(255)
                out += block
                block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    out = bytearray()
    i = 0
    while i < len(data):
        code = data[i]
        if code == 0 or i + code > len(data):
            raise ValueError("malformed COBS")
        out += data[i + 1:i + code]
        i += code
        if code < 255 and i < len(data):
            out.append(0)
    return bytes(out)


def packet(kind: int, seq: int, payload: bytes) -> bytes:
    body = struct.pack("<BBHH", VERSION, kind, seq, len(payload)) + payload
    body += struct.pack("<H", binascii.crc_hqx(body, 0xFFFF))
    return cobs_encode(body) + b"\x00"


def parse(frame: bytes) -> dict:
    p = cobs_decode(frame)
    if len(p) < 8:
        raise ValueError("short packet")
    version, kind, seq, n = struct.unpack_from("<BBHH", p)
    if 6 + n + 2 != len(p):
        raise ValueError("length mismatch")
    (crc,) = struct.unpack_from("<H", p, 6 + n)
    if binascii.crc_hqx(p[:6 + n], 0xFFFF) != crc:
        raise ValueError("CRC mismatch")
    if version != VERSION:
        raise ValueError(f"version {version}")
    pl = p[6:6 + n]
    name = TYPES.get(kind, "Unknown")
    m = {"type": name, "seq": seq}
    if name == "Status":
        m["state"], m["cycles"], m["ok"], m["faults"] = struct.unpack("<BIII", pl)
    elif name == "FrameDone":
        m["cycle"], m["outcome"], m["latency_us"] = struct.unpack("<IBI", pl)
    elif name == "Result":
        m["cycle"], m["chunk"], m["chunks"], count = struct.unpack_from("<IHHB", pl)
        if len(pl) != 9 + 16 * count:
            raise ValueError("bad Result payload")
        m["points"] = [list(struct.unpack_from("<HHfff", pl, 9 + 16 * i)) for i in range(count)]
    elif name == "Error":
        m["code"], m["cycle"] = struct.unpack("<BI", pl)
    else:
        raise ValueError(f"unexpected message {name}")
    return m


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("port")
    ap.add_argument("--frames", type=int, default=1)
    ap.add_argument("--baud", type=int, default=115200)
    ap.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for a message")
    ap.add_argument("--noise", action="store_true", help="send a damaged frame first")
    args = ap.parse_args()
    port = serial.Serial(args.port, args.baud, timeout=args.timeout)
    seq = 0

    def send(kind, payload=b""):
        nonlocal seq
        port.write(packet(kind, seq, payload))
        port.flush()
        seq += 1

    if args.noise:
        port.write(b"\x13\x37\xff\x00")
    send(0x01, struct.pack("<IIII", 66_667, 100, 66_666, 500))
    armed = False
    buf = bytearray()
    while True:
        chunk = port.read(max(1, port.in_waiting))
        if not chunk:
            print(json.dumps({"type": "timeout"}), flush=True)
            return 1
        buf += chunk
        while b"\x00" in buf:
            i = buf.index(0)
            frame, buf = bytes(buf[:i]), buf[i + 1:]
            if not frame:
                continue
            try:
                m = parse(frame)
            except ValueError as e:
                m = {"type": "bad", "why": str(e)}
            print(json.dumps(m), flush=True)
            if m["type"] != "Status":
                continue
            if not armed:
                # Configure answered: arm.
                send(0x02, struct.pack("<I", args.frames))
                armed = True
            elif m["state"] == 0:
                port.close()
                return 0


if __name__ == "__main__":
    sys.exit(main())
