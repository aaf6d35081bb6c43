"""How the board emulator's command line stops: N starts each ended by SIGINT and by SIGTERM.

Each start runs ``python -m omni_base.drivers.emulator --link PATH`` with both signals at their
default disposition (as from a terminal), waits for the pty line, sends the signal and measures
the time to exit. A start counts as clean when the process exits 0 within 1 s of the signal,
printed no traceback and removed its link. Prints the counts and the stop-time distribution
(figures only, no pass/fail).

Run: python bench/bench_emulator_stop.py [--starts N]   (default 100 per signal)
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLEAN_WITHIN_S = 1.0


def _default_dispositions() -> None:
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, signal.SIG_DFL)


def one_start(link: Path, signum: int) -> tuple[bool, float, str]:
    """(clean, seconds from the signal to the exit, why not clean)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "omni_base.drivers.emulator", "--link", str(link)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
        cwd=ROOT,
        preexec_fn=_default_dispositions,
    )
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 30.0)
        if not ready or not proc.stdout.readline().startswith("/dev/pts/"):
            return False, float("nan"), "no pty line within 30 s"
        sent = time.monotonic()
        proc.send_signal(signum)
        try:
            _, err = proc.communicate(timeout=30.0)
        except subprocess.TimeoutExpired:
            return False, float("nan"), "still running 30 s after the signal"
        took = time.monotonic() - sent
        if proc.returncode != 0:
            return False, took, f"exit {proc.returncode}"
        if "Traceback" in err:
            return False, took, "traceback"
        if os.path.lexists(link):
            return False, took, "link left behind"
        if took > CLEAN_WITHIN_S:
            return False, took, f"took {took:.2f} s"
        return True, took, ""
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=100, help="starts per signal (default 100)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for signum in (signal.SIGINT, signal.SIGTERM):
            times, failures = [], []
            for k in range(args.starts):
                clean, took, why = one_start(Path(tmp) / f"board{k}", signum)
                if clean:
                    times.append(took)
                else:
                    failures.append(why)
            name = signal.Signals(signum).name
            print(
                f"{name}: {len(times)} of {args.starts} clean (exit 0 within {CLEAN_WITHIN_S} s, "
                "link removed, no traceback)"
            )
            if times:
                q = statistics.quantiles(times, n=100) if len(times) > 1 else times * 99
                print(
                    f"  stop time: median {statistics.median(times) * 1e3:.1f} ms, "
                    f"p99 {q[98] * 1e3:.1f} ms, max {max(times) * 1e3:.1f} ms"
                )
            for why in sorted(set(failures)):
                print(f"  not clean: {failures.count(why)} × {why}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
