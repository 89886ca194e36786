"""What the benchmarks record beside their figures: CPU model, core count, load average, versions.

The machine is shared, so every benchmark prints the load average before and after its runs:
absolute times scale with the load, ratios of interleaved runs much less.
"""

from __future__ import annotations

import os
import platform


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def load_average() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f} {five:.2f} {fifteen:.2f} (1, 5, 15 min)"


def machine_line() -> str:
    import numba
    import numpy

    return (f"CPU: {cpu_model()}, {os.cpu_count()} logical cores; Python {platform.python_version()}, "
            f"NumPy {numpy.__version__}, Numba {numba.__version__}")
