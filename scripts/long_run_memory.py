#!/usr/bin/env python3
"""Memory of a long run: resident set size sampled while `bodyscan run` simulates a long scenario.

    python3 scripts/long_run_memory.py [--bodyscan PATH] [--scene scenes/quickstart.toml] [--duration-s 3600]
                                       [--every-s 5] [--output /dev/null]

Prints one line per sample (wall seconds, resident MiB) and at the end the peak, the mean of the first and of
the last quarter of the samples, and their ratio: memory that does not grow with the simulated duration keeps
that ratio near 1. The run writes to `--output` (default /dev/null, which bodyscan writes through, so a long
run needs no disk; the encoding and compression work is the same as for a file). Linux only (/proc).
"""

import argparse
import pathlib
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent


def rss_mib(pid):
    try:
        for line in open(f"/proc/{pid}/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except FileNotFoundError:
        return None
    return None


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bodyscan", default=str(ROOT / "target" / "release" / "bodyscan"))
    parser.add_argument("--scene", default="scenes/quickstart.toml")
    parser.add_argument("--duration-s", type=float, default=3600.0)
    parser.add_argument("--every-s", type=float, default=5.0)
    parser.add_argument("--output", default="/dev/null")
    args = parser.parse_args()

    command = [args.bodyscan, "run", args.scene, "-o", args.output, "--quiet",
               "--set", f"duration_s={args.duration_s}"]
    started = time.monotonic()
    child = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    samples = []
    while child.poll() is None:
        rss = rss_mib(child.pid)
        if rss is not None:
            wall = time.monotonic() - started
            samples.append((wall, rss))
            print(f"{wall:8.1f} s  {rss:8.1f} MiB", flush=True)
        time.sleep(args.every_s)
    out, err = child.communicate()
    if child.returncode != 0:
        print(f"bodyscan exited {child.returncode}: {err.strip()}", file=sys.stderr)
        sys.exit(1)
    print(out.strip())
    if len(samples) >= 4:
        quarter = max(1, len(samples) // 4)
        first = sum(r for _, r in samples[:quarter]) / quarter
        last = sum(r for _, r in samples[-quarter:]) / quarter
        peak = max(r for _, r in samples)
        print(f"peak {peak:.1f} MiB; mean of the first quarter {first:.1f} MiB, of the last {last:.1f} MiB "
              f"(ratio {last / first:.3f}) over {len(samples)} samples in {samples[-1][0]:.0f} s")


if __name__ == "__main__":
    main()
