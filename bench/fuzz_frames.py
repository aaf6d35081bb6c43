"""Fuzz the protocol v1 frame parser: 1,000,000 random and mutated inputs.

Every message type of v1.0 and v1.1 is in the pool; the inputs arrive on a clock with random gaps,
a fifth of them longer than the 20 ms inter-byte timeout, so dropping partial frames is fuzzed too.

Prints crashes (exceptions out of ``FrameParser.feed``, target 0), CRC-failing frames yielded
(target 0), decoded frames, and throughput. Deterministic (seeded).

"CRC-failing frames yielded" is 0 by construction (the parser yields only CRC-valid frames), so it
says nothing about how well the CRC protects. The figure that does is **false accepts**: frames
found in *pure random* input (line noise) that pass the CRC and decode into a known message. Each
sync pattern in noise with a plausible header passes the 16-bit CRC with probability 2**-16, and
must then also match a known (type, length) pair.

    PYTHONPATH=. python bench/fuzz_frames.py [--inputs N] [--seed S]   (or after pip install -e .)
"""

from __future__ import annotations

import argparse
import random
import sys
import time

from omni_base.drivers import protocol as p


def valid_frames(rng: random.Random) -> list[bytes]:
    """A pool of real frames of every type to mutate."""
    pool = [
        p.encode_message(p.Hello(1, rng.randrange(65536), rng.randrange(65536)), 1),
        p.encode_message(p.HelloAck(1, 1, 0, 3, 32, 1, 200, 10, 300, rng.getrandbits(32)), 2),
        p.encode_message(p.SetWheelVelocities.from_rad_s([1.0, -2.0, 3.0]), 3),
        p.encode_message(p.Stop(), 4),
        p.encode_message(p.Heartbeat(rng.getrandbits(32)), 5),
        p.encode_message(p.EncoderReport(7, rng.getrandbits(32), (1, 2, 3)), 6),
        p.encode_message(p.Status(7, 1, 3, 1, 2, 0, (0, 0, 0)), 7),
        p.encode_message(p.Hello(1, 200, 10, 1), 8),
        p.encode_message(
            p.HelloAck(1, 1, 1, 3, 32, 1, 200, 10, 300, rng.getrandbits(32), 1, 4, 1000, 30000), 9
        ),
        p.encode_message(p.SetGains(333, 200, 5000), 10),
        p.encode_message(p.Gains(333, 200, 5000), 11),
    ]
    pool += [
        p.encode_frame(rng.randrange(256), i, rng.randbytes(rng.randrange(65))) for i in range(64)
    ]
    return pool


def mutate(rng: random.Random, data: bytes) -> bytes:
    buf = bytearray(data)
    for _ in range(rng.randrange(1, 4)):
        kind = rng.randrange(6)
        if kind == 0 and buf:  # flip a bit
            i = rng.randrange(len(buf))
            buf[i] ^= 1 << rng.randrange(8)
        elif kind == 1 and buf:  # replace a byte
            buf[rng.randrange(len(buf))] = rng.randrange(256)
        elif kind == 2 and buf:  # truncate
            del buf[rng.randrange(len(buf)) :]
        elif kind == 3:  # insert random bytes (possibly a sync)
            i = rng.randrange(len(buf) + 1)
            buf[i:i] = rng.choice([p.SYNC, rng.randbytes(rng.randrange(1, 8))])
        elif kind == 4 and len(buf) > 3:  # corrupt the length byte
            buf[3] = rng.randrange(256)
        elif kind == 5 and buf:  # delete a byte
            del buf[rng.randrange(len(buf))]
    return bytes(buf)


def was_on_the_wire(frame: p.Frame, window: bytes) -> bool:
    """The frame, re-encoded with its correct CRC, occurred verbatim in the input.

    So the CRC the parser accepted was the right one: a frame assembled from corrupted bytes
    would carry a CRC that does not match, and its correct encoding would not be in the input.
    """
    return p.encode_frame(frame.msg_type, frame.seq, frame.payload) in window


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--inputs", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    rng = random.Random(args.seed)
    pool = valid_frames(rng)
    crashes = bad_frames = frames = decoded = 0
    false_accepts = random_bytes = 0
    total_bytes = 0
    parser = p.FrameParser()
    tail = b""  # the parser may hold up to one frame from earlier inputs
    max_frame = p.HEADER_SIZE + p.MAX_PAYLOAD + p.CRC_SIZE
    now_s = 0.0
    start = time.perf_counter()
    for i in range(args.inputs):
        # Gaps between inputs: mostly back to back, sometimes past the inter-byte timeout.
        now_s += 0.025 if rng.random() < 0.2 else 0.001
        choice = i % 4
        if choice == 0:  # pure random bytes
            data = rng.randbytes(rng.randrange(1, 96))
            random_bytes += len(data)
        elif choice == 1:  # a mutated frame
            data = mutate(rng, rng.choice(pool))
        elif choice == 2:  # valid frames glued with garbage
            data = (
                rng.randbytes(rng.randrange(8)) + rng.choice(pool) + rng.randbytes(rng.randrange(8))
            )
        else:  # a valid frame, intact, as a control
            data = rng.choice(pool)
        total_bytes += len(data)
        try:
            out = parser.feed(data, now_s)
        except Exception as exc:  # counting every crash is the point
            crashes += 1
            if crashes <= 5:
                print(f"crash on {data.hex()}: {exc!r}", file=sys.stderr)
            parser, tail = p.FrameParser(), b""
            continue
        before, window = tail, tail + data
        tail = window[-2 * max_frame :]
        for frame in out:
            frames += 1
            if not was_on_the_wire(frame, window):
                bad_frames += 1
            try:
                p.decode_message(frame)
                decoded += 1
                # Noise that would be acted on as a real message; a real frame held back by an
                # earlier corrupt header and released by this input does not count.
                encoded = p.encode_frame(frame.msg_type, frame.seq, frame.payload)
                if choice == 0 and encoded not in before:
                    false_accepts += 1
            except p.ProtocolError:
                pass  # random payloads of unknown type/length: rejected, as specified
    elapsed = time.perf_counter() - start
    stats = parser.stats
    print(f"inputs:            {args.inputs}")
    print(f"bytes:             {total_bytes}")
    print(f"crashes:           {crashes}")
    print(f"crc-failing frames yielded: {bad_frames}")
    print(f"frames yielded:    {frames} ({decoded} decode to a known message)")
    print(
        f"parser errors:     crc {stats.crc_errors}, bad header {stats.bad_headers}, "
        f"timeouts {stats.timeouts}, skipped runs {stats.skipped_runs}"
    )
    per_mb = false_accepts / (random_bytes / 1e6) if random_bytes else 0.0
    print(
        f"false accepts:     {false_accepts} from {random_bytes} bytes of pure noise "
        f"({per_mb:.3f} per MB)"
    )
    print(f"elapsed:           {elapsed:.1f} s")
    print(f"inputs per second: {args.inputs / elapsed:,.0f}")
    print(f"frames per second: {frames / elapsed:,.0f}")
    print(f"MB per second:     {total_bytes / elapsed / 1e6:.2f}")
    return 1 if crashes or bad_frames else 0


if __name__ == "__main__":
    sys.exit(main())
