#!/usr/bin/env python3
"""The per-frame latency table of `uvo bench --stream --json` (markdown)."""
import json
import sys


def main():
    report = json.load(open(sys.argv[1]))
    print(f"Odometry::step per frame on {report['adapter']['name']} (wall clock, ms)\n")
    print("| network | median | p99 | max | frames | start-up | first frame |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for f in report.get("stream", []):
        print(
            f"| {f['preset']} | {f['median_ms']:.2f} | {f['p99_ms']:.2f} | {f['max_ms']:.2f} "
            f"| {f['frames']} | {f['startup_ms']:.1f} | {f['first_ms']:.2f} |"
        )


if __name__ == "__main__":
    main()
