#!/usr/bin/env python3
"""Checks a `bodyscan eval` report folder: every file is there, the PNGs are PNGs, the binned tables
partition the scored samples, and the estimators beat chance (body angle: MAE 90 degrees; gender: 0.5).
A report on a recording (with sequential estimates) must also have the sequential body-angle MAE below the
instantaneous one.

    python3 tests/python/check_eval_report.py REPORT_DIR --max-angle-mae 45 --min-gender-accuracy 0.56
"""
import argparse
import json
import pathlib
import sys

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("report", type=pathlib.Path)
    parser.add_argument("--max-angle-mae", type=float, required=True, help="degrees")
    parser.add_argument("--min-gender-accuracy", type=float, required=True)
    args = parser.parse_args()
    problems = []
    metrics = json.loads((args.report / "metrics.json").read_text())
    if "sweeps" in metrics:
        return check_recording(args, metrics)
    for name in [
        "summary.md",
        "angle_mae_vs_distance.png",
        "angle_error_histogram.png",
        "gender_accuracy_vs_distance.png",
        "gender_accuracy_vs_body_angle.png",
        "gender_confusion.png",
    ]:
        path = args.report / name
        if not path.is_file():
            problems.append(f"{path} is missing")
        elif name.endswith(".png") and path.read_bytes()[:8] != PNG_MAGIC:
            problems.append(f"{path} is not a PNG file")
    angle, gender = metrics["angle"], metrics["gender"]
    for what, bins, n in [
        ("angle MAE by distance", angle["mae_by_distance"], angle["samples"]),
        ("gender accuracy by distance", gender["accuracy_by_distance"], gender["samples"]),
        ("gender accuracy by body angle", gender["accuracy_by_body_angle"], gender["samples"]),
        ("gender accuracy by age", gender["accuracy_by_age"], gender["samples"]),
    ]:
        if sum(b["count"] for b in bins) != n:
            problems.append(f"the bins of {what} do not add up to its {n} samples")
    adults = sum(b["count"] for b in gender["accuracy_by_age"] if b["lo"] >= 18)
    if sum(b["count"] for b in gender["adult_accuracy_by_distance"]) != adults:
        problems.append(f"the adults' bins by distance do not add up to the {adults} adults of the age bins")
    everyone, grown = gender["close_range"]
    for what, close, bins in [("everyone", everyone, gender["accuracy_by_distance"]),
                              ("adults", grown, gender["adult_accuracy_by_distance"])]:
        inside = [b for b in bins if b["lo"] >= close["lo"] and b["hi"] <= close["hi"]]
        n = sum(b["count"] for b in inside)
        pooled = sum(b["count"] * b["value"] for b in inside) / max(n, 1)
        if close["count"] != n or abs(close["value"] - pooled) > 1e-9:
            problems.append(f"the close-range accuracy of {what} is not that of its distance bins")
    if sum(sum(row) for row in gender["confusion"]) != gender["samples"]:
        problems.append("the confusion matrix does not add up to the samples")
    print(
        f"{metrics['identities']} test identities: body-angle MAE {angle['mae_deg']:.1f} deg "
        f"(chance 90, limit {args.max_angle_mae}), gender accuracy {gender['accuracy']:.3f} "
        f"(chance 0.5, limit {args.min_gender_accuracy})"
    )
    if not angle["mae_deg"] <= args.max_angle_mae:
        problems.append(f"body-angle MAE {angle['mae_deg']:.1f} deg is above {args.max_angle_mae}")
    if not gender["accuracy"] >= args.min_gender_accuracy:
        problems.append(f"gender accuracy {gender['accuracy']:.3f} is below {args.min_gender_accuracy}")
    for p in problems:
        print("FAIL:", p, file=sys.stderr)
    return 1 if problems else 0


def check_recording(args, metrics) -> int:
    problems = []
    for name in ["summary.md", "angle_mae_vs_distance.png", "angle_error_histogram.png",
                 "gender_accuracy_vs_distance.png", "gender_confusion.png"]:
        if not (args.report / name).is_file():
            problems.append(f"{args.report / name} is missing")
    angle, gender = metrics["angle"], metrics["gender"]
    for key in ["instantaneous_by_distance", "sequential_by_distance"]:
        if sum(b["count"] for b in angle[key]) != angle["measurements"]:
            problems.append(f"the bins of angle {key} do not add up to its measurements")
    inst, seq = angle["instantaneous_mae_deg"], angle["sequential_mae_deg"]
    print(
        f"{metrics['sweeps']} sweeps, {metrics['people']} people, {angle['measurements']} measurements: "
        f"body-angle MAE {inst:.1f} deg instantaneous, {seq:.1f} sequential; gender accuracy "
        f"{gender['instantaneous_accuracy']:.3f} instantaneous, {gender['sequential_accuracy']:.3f} sequential"
    )
    if not inst <= args.max_angle_mae:
        problems.append(f"instantaneous body-angle MAE {inst:.1f} deg is above {args.max_angle_mae}")
    if not seq < inst:
        problems.append(f"the sequential body-angle MAE {seq:.1f} is not below the instantaneous {inst:.1f}")
    if not gender["instantaneous_accuracy"] >= args.min_gender_accuracy:
        problems.append(f"gender accuracy {gender['instantaneous_accuracy']:.3f} is below {args.min_gender_accuracy}")
    for p in problems:
        print("FAIL:", p, file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
