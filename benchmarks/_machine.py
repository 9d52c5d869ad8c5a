"""Helpers the benchmarks share: the machine they ran on, Markdown tables, the closing totals."""

from __future__ import annotations

import os
import time

from nwnlib.experiments.runtime import cpu_model  # noqa: F401 (the benchmarks' machine line)


def table(header: list[str], rows: list[list[str]]) -> None:
    """Print a Markdown table (first column left-aligned, the others right-aligned)."""
    print("| " + " | ".join(header) + " |")
    print("|" + "|".join("---" if i == 0 else "---:" for i in range(len(header))) + "|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    print()


def print_totals(t_all: float, c_all: float, threads: int | None = None) -> None:
    """The closing line: wall and process-CPU time since ``t_all``/``c_all`` and the load."""
    wall, cpu = time.perf_counter() - t_all, time.process_time() - c_all
    if threads is None:
        ratio = (f"cpu/wall {cpu / wall:.2f}; well under 1 means other processes shared the cores "
                 "and the timings above are inflated")
    else:
        ratio = (f"cpu/wall {cpu / wall:.2f} on {threads} threads; well under the thread count means "
                 "other processes shared the cores and the timings above are inflated")
    print(f"total wall time: {wall:.1f} s, CPU time of this process {cpu:.1f} s ({ratio}), "
          f"load average {os.getloadavg()[0]:.2f} at the end")
