"""Turn `slumpwarp bench --json` outputs into the markdown table of docs/performance.md.

    python scripts/performance_table.py bench_cpu.json bench_cuda.json > table.md
"""

from __future__ import annotations

import json
import sys


def rows(report: dict):
    dev = report["device"]
    command = f"slumpwarp bench --device {'cuda' if dev.startswith('cuda') else 'cpu'} --workload " + "{w} --json"
    for v in report["variants"]:
        frac = v.get("fraction_of_bandwidth_limit")
        rate = v["member_cell_updates_per_s"]
        size = v["extra"]
        what = (f"{size.get('members')} x {size.get('cells')} x {size.get('steps')} steps"
                if v["workload"] == "steps" else f"{size.get('members')} members")
        yield (f"| {v['name']} | {report['card_or_cpu']} | {v['precision']} | {v['workload']} ({what}) "
               f"| {v['wall_s']:.3f} | {'-' if rate != rate else f'{rate:.3g}'} | {v['members_per_s']:.4g} "
               f"| {'-' if frac is None else f'{frac:.0%}'} | `{command.format(w=v['workload'])}` |")
        if "speedup_vs_numpy_per_core" in size:
            yield (f"| NumPy baseline (same workload) | {report['card_or_cpu']} | {v['precision']} | steps "
                   f"| - | {size['numpy_member_cell_updates_per_s']:.3g} | - | - | (same command; Warp/NumPy "
                   f"per core {size['speedup_vs_numpy_per_core']:.2f}x, equal: {size['numpy_equal_to_solver']}) |")


def main(paths):
    print("| variant | card or CPU | precision | workload | wall s | member-cell updates/s "
          "| members/s | fraction of bandwidth limit | command |")
    print("|---|---|---|---|---|---|---|---|---|")
    for path in paths:
        with open(path) as f:
            for line in rows(json.load(f)):
                print(line)


if __name__ == "__main__":
    main(sys.argv[1:])
