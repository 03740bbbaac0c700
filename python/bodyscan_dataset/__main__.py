"""Checks a bodyscan dataset directory and prints its counts per split, sex, posture and distance.

    python3 -m bodyscan_dataset DIR [--verify]

Reads every sample. Checks that the manifest's splits share no identity and neither do the labels',
that each label's `sample` is its log-time index, that `num_points` is the number of points on
instance 1, and that the manifest's counts are the labels' counts. `--verify` also checks each shard's
SHA-256. Exit status 0 when every check holds; otherwise 1, with one FAIL line per problem.
"""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections import Counter, defaultdict
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from .dataset import DatasetError, open_dataset

MAX_FAILURES_SHOWN = 20


def main(argv: Optional[List[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python3 -m bodyscan_dataset",
                                     description="Check a bodyscan dataset directory and print its counts.")
    parser.add_argument("directory", help="the dataset directory (holds manifest.json)")
    parser.add_argument("--verify", action="store_true",
                        help="also check each shard's size and SHA-256 against the manifest")
    args = parser.parse_args(argv)

    failures: List[str] = []
    try:
        ds = open_dataset(args.directory, verify=args.verify)
    except DatasetError as e:
        print(f"FAIL: {e}")
        return 1
    manifest = ds.manifest
    print(f"{ds.directory}: {manifest['samples']} samples in {len(manifest['shards'])} shards "
          f"(seed {manifest.get('seed')}, spec {manifest.get('spec_file')})")
    if args.verify:
        print("ok: every shard's size and SHA-256 match the manifest")

    check_manifest(ds, failures.append)
    read = read_samples(ds, failures.append)
    if read is not None:
        counts, identities = read
        check_against_labels(manifest, counts, identities, failures.append)
        for category in ("split", "sex", "posture", "distance_m"):
            order = list(manifest["splits"]) if category == "split" else sorted(counts[category], key=sort_key)
            print(f"{category:<11}" + "  ".join(f"{k} {counts[category][k]}" for k in order))

    if failures:
        for message in failures[:MAX_FAILURES_SHOWN]:
            print(f"FAIL: {message}")
        if len(failures) > MAX_FAILURES_SHOWN:
            print(f"FAIL: ... and {len(failures) - MAX_FAILURES_SHOWN} more")
        return 1
    print(f"ok: {len(ds)} samples read; splits share no identity; labels agree with points and log times; "
          f"the manifest's counts are the labels'")
    return 0


def check_manifest(ds, fail: Callable[[str], None]) -> None:
    """What the manifest alone must satisfy, and the shard sidecars agree with it."""
    manifest = ds.manifest
    splits = manifest["splits"]
    names = list(splits)
    for a in range(len(names)):
        for b in range(a + 1, len(names)):
            shared = set(splits[names[a]]["identities"]) & set(splits[names[b]]["identities"])
            if shared:
                fail(f"manifest: splits {names[a]} and {names[b]} share identities {sorted(shared)}")
    total = sum(s["samples"] for s in splits.values())
    if total != manifest["samples"]:
        fail(f"manifest: the splits hold {total} samples, the manifest says {manifest['samples']}")
    for category, per in manifest.get("counts", {}).items():
        if sum(per.values()) != manifest["samples"]:
            fail(f"manifest: counts.{category} add up to {sum(per.values())}, not {manifest['samples']}")
    split_counts = manifest.get("counts", {}).get("split")
    if split_counts is not None and split_counts != {k: v["samples"] for k, v in splits.items()}:
        fail(f"manifest: counts.split {split_counts} differs from the splits' sample counts")
    for shard in manifest["shards"]:
        sidecar = ds.directory / (shard["file"][:-len(".mcap")] + ".json")
        try:
            if json.loads(sidecar.read_text(encoding="utf-8")) != shard:
                fail(f"{sidecar.name} differs from the manifest's entry for {shard['file']}")
        except (OSError, ValueError) as e:
            fail(f"{sidecar.name}: {e}")
    listed = {s["file"] for s in manifest["shards"]}
    for path in sorted(ds.directory.glob("shard-*.mcap*")):
        if path.name.endswith(".partial"):
            print(f"note: {path.name} is an unfinished shard; the loader ignores it")
        elif path.name not in listed:
            print(f"note: {path.name} is not in the manifest; the loader ignores it")


def read_samples(ds, fail: Callable[[str], None]) -> Optional[Tuple[Dict[str, Counter], Dict[str, set]]]:
    """Reads every sample, checking each against its label; returns the labels' counts and identities."""
    splits = ds.manifest["splits"]
    listed = {name: set(s["identities"]) for name, s in splits.items()}
    bins = distance_bins(ds.manifest.get("counts", {}).get("distance_m", {}))
    counts: Dict[str, Counter] = defaultdict(Counter)
    identities: Dict[str, set] = defaultdict(set)
    try:
        for sample in ds:
            labels, where = sample.labels, f"sample {sample.index}"
            if labels.get("sample") != sample.index:
                fail(f"{where}: the label says sample {labels.get('sample')}, its log time says {sample.index}")
            on_person = int(np.count_nonzero(sample.points["instance"] == 1))
            if labels.get("num_points") != on_person:
                fail(f"{where}: num_points {labels.get('num_points')}, {on_person} points on instance 1")
            if np.isnan(sample.points["x"]).any():
                fail(f"{where}: the cloud holds misses (NaN); it should hold returns only")
            split, identity = labels.get("split"), labels.get("identity")
            if split not in splits:
                fail(f"{where}: split {split!r} is not in the manifest")
            elif identity not in listed[split]:
                fail(f"{where}: identity {identity} is not among the manifest's {split} identities")
            identities[split].add(identity)
            for key, size in (("joints", 21), ("keypoints_coco17", 17)):
                if np.shape(labels.get(key)) != (size, 3):
                    fail(f"{where}: {key} has shape {np.shape(labels.get(key))}, expected ({size}, 3)")
            if ds.manifest["topics"].get("depth_image") and (
                    sample.depth_image is None or sample.depth_image.ndim != 2):
                fail(f"{where}: no 2-D depth image")
            counts["split"][split] += 1
            counts["sex"][labels.get("sex")] += 1
            counts["posture"][labels.get("posture")] += 1
            counts["distance_m"][bin_of(labels.get("ground_distance_m"), bins)] += 1
    except DatasetError as e:
        fail(str(e))
        return None
    return counts, identities


def check_against_labels(manifest, counts: Dict[str, Counter], identities: Dict[str, set],
                         fail: Callable[[str], None]) -> None:
    """The labels' splits share no identity, and the manifest's counts are the labels' counts."""
    names = sorted(identities, key=str)
    for a in range(len(names)):
        for b in range(a + 1, len(names)):
            shared = identities[names[a]] & identities[names[b]]
            if shared:
                fail(f"labels: splits {names[a]} and {names[b]} share identities {sorted(shared)}")
    for name, split in manifest["splits"].items():
        if counts["split"][name] != split["samples"]:
            fail(f"split {name}: the manifest says {split['samples']} samples, the labels {counts['split'][name]}")
    for category, per in manifest.get("counts", {}).items():
        if category not in counts:
            continue
        read = {k: v for k, v in counts[category].items() if v}
        listed = {k: v for k, v in per.items() if v}
        if read != listed:
            fail(f"counts.{category}: the manifest says {listed}, the labels {read}")


def sort_key(key) -> Tuple[float, str]:
    """Orders count keys by their leading number ("2-3" before "10-11"), then by name."""
    match = re.match(r"\d+(?:\.\d+)?", str(key))
    return (float(match.group()) if match else math.inf, str(key))


def distance_bins(keys) -> List[Tuple[str, float, float]]:
    """The manifest's distance bins as `(key, low_m, high_m)`: "1-2" is [1, 2), "10+" is [10, inf)."""
    bins = []
    for key in keys:
        match = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*(?:-\s*(\d+(?:\.\d+)?)|\+)\s*", key)
        if match is None:
            continue
        low = float(match.group(1))
        bins.append((key, low, float(match.group(2)) if match.group(2) else math.inf))
    return bins


def bin_of(distance_m, bins: List[Tuple[str, float, float]]) -> str:
    """The manifest bin holding `distance_m`; whole-metre bins "k-(k+1)" when the manifest has none."""
    if not isinstance(distance_m, (int, float)):
        return str(distance_m)
    for key, low, high in bins:
        if low <= distance_m < high:
            return key
    k = math.floor(distance_m)
    return f"{k}-{k + 1}"


if __name__ == "__main__":
    sys.exit(main())
