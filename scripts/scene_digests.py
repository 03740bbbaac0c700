#!/usr/bin/env python3
"""Digests of every shipped scene's output, to show that a change to the code leaves the output as it was.

    python3 scripts/scene_digests.py [--bodyscan PATH] [--out-dir DIR] [--scene NAME ...] > digests.txt

Runs each `scenes/*.toml` with `bodyscan run` (its own duration and seed) and prints, per scene, two lines:

    <scene> file     <SHA-256 of the whole MCAP file>
    <scene> messages <SHA-256 over every message: topic, log time, publish time, data, sorted>

plus one `<scene> extra <name> <SHA-256>` line for each file a run writes beside the MCAP (the COCO JSON of a
camera run). Two runs whose `file` lines agree wrote the same bytes; two whose `messages` lines agree wrote the
same messages, possibly in another order in the file (MCAP readers return them by log time either way).

Compare a change with `diff before.txt after.txt`. Needs the Python `mcap` package
(`python3 -m pip install mcap`).
"""

import argparse
import hashlib
import os
import pathlib
import subprocess
import sys
import tempfile

from mcap.reader import make_reader

ROOT = pathlib.Path(__file__).resolve().parent.parent


def sha256_file(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def message_digest(path):
    """SHA-256 over every message, sorted by (log time, topic, publish time, data): blind to write order."""
    entries = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            entries.append((message.log_time, channel.topic, message.publish_time, message.data))
    entries.sort()
    h = hashlib.sha256()
    for log_time, topic, publish_time, data in entries:
        h.update(f"{topic}\0{log_time}\0{publish_time}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest(), len(entries)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bodyscan", default=str(ROOT / "target" / "release" / "bodyscan"))
    parser.add_argument("--out-dir", help="keep the outputs here (default: a temporary folder)")
    parser.add_argument("--scene", action="append", help="only this scene (file stem); repeatable")
    args = parser.parse_args()

    scenes = sorted((ROOT / "scenes").glob("*.toml"))
    if args.scene:
        scenes = [s for s in scenes if s.stem in args.scene]
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = pathlib.Path(args.out_dir or tmp)
        out_dir.mkdir(parents=True, exist_ok=True)
        for scene in scenes:
            out = out_dir / f"{scene.stem}.mcap"
            # The scenario's path is part of the file's metadata: pass it the same way every time.
            rel = os.path.relpath(scene, ROOT)
            run = subprocess.run(
                [args.bodyscan, "run", rel, "-o", str(out), "--quiet"],
                cwd=ROOT,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
            )
            if run.returncode != 0:
                print(f"{scene.stem} failed {run.returncode}: {run.stderr.strip()}", file=sys.stderr)
                print(f"{scene.stem} failed")
                continue
            digest, count = message_digest(out)
            print(f"{scene.stem} file     {sha256_file(out)}")
            print(f"{scene.stem} messages {digest} ({count})")
            for extra in sorted(out_dir.glob(f"{scene.stem}.*")):
                if extra != out:
                    print(f"{scene.stem} extra {extra.name} {sha256_file(extra)}")
            sys.stdout.flush()


if __name__ == "__main__":
    main()
