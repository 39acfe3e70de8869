"""The machine ``ridejax bench`` runs on: CPU, cores, memory, and its peak float64 rate.
"""

from __future__ import annotations

import os
import platform
import subprocess
import time
from pathlib import Path

# -- the machine ---------------------------------------------------------------------------


def _cpuinfo() -> dict:
    info: dict = {}
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return info
    for line in text.splitlines():
        if ":" in line:
            k, v = (s.strip() for s in line.split(":", 1))
            info.setdefault(k, v)
    return info


def _lscpu() -> dict:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return {}
    return {k.strip(): v.strip() for k, v in
            (line.split(":", 1) for line in out.splitlines() if ":" in line)}


def _mem_total_bytes() -> int | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def peak_fp64(cpu: dict) -> dict:
    """Peak float64 rate: cores x clock x FLOPs per cycle of the SIMD FMA units.

    FLOPs per cycle per core: 2 FMA pipes x vector width in doubles x 2 (an FMA is two
    flops): 32 with AVX-512, 16 with AVX2 + FMA (8 on AMD Zen 1/Zen+, family 23 models
    below 0x30, whose FMA pipes are 128 bits wide), 8 with AVX (one add and one multiply
    pipe, 4 wide), 4 with SSE2.  The clock is the highest the CPU reports (lscpu's max
    MHz, else /proc/cpuinfo's MHz, else half the BogoMIPS): a turbo clock above it makes
    the true peak higher and the fraction lower.
    """
    flags = set(cpu.get("flags", "").split())
    fam = int(cpu.get("family", 0) or 0)
    model = int(cpu.get("model", 0) or 0)
    vendor = cpu.get("vendor", "")
    if "avx512f" in flags:
        per_cycle, simd = 32, "AVX-512 (2 x 8-wide FMA)"
    elif "avx2" in flags and "fma" in flags:
        if vendor == "AuthenticAMD" and fam == 23 and model < 0x30:
            per_cycle, simd = 8, "AVX2+FMA, Zen 1 (2 x 2-wide FMA)"
        else:
            per_cycle, simd = 16, "AVX2+FMA (2 x 4-wide FMA)"
    elif "avx" in flags:
        per_cycle, simd = 8, "AVX (4-wide add + 4-wide mul)"
    else:
        per_cycle, simd = 4, "SSE2 (2-wide add + 2-wide mul)"
    ghz = cpu.get("clock_ghz")
    cores = cpu.get("cores") or 1
    flops = cores * ghz * 1e9 * per_cycle if ghz else None
    return {"flops_per_cycle_per_core": per_cycle, "simd": simd, "cores": cores,
            "clock_ghz": ghz, "peak_fp64_flops": flops,
            "how": f"{cores} cores x {ghz} GHz x {per_cycle} FLOP/cycle ({simd})"}


def machine() -> dict:
    """The machine and software versions (lscpu, nproc, memory, load, date)."""
    import importlib.metadata as md

    ci, ls = _cpuinfo(), _lscpu()
    mhz = None
    for key in ("CPU max MHz", "CPU MHz"):
        if ls.get(key):
            mhz = float(ls[key])
            break
    if mhz is None and ci.get("cpu MHz"):
        mhz = float(ci["cpu MHz"])
    if mhz is None and ci.get("bogomips"):
        mhz = float(ci["bogomips"]) / 2.0
    cores_per_socket = int(ls.get("Core(s) per socket", 0) or 0)
    sockets = int(ls.get("Socket(s)", 1) or 1)
    usable = _usable_cores()
    cores = min(usable, cores_per_socket * sockets) if cores_per_socket else usable
    cpu = {
        "model": ls.get("Model name") or ci.get("model name", platform.processor()),
        "vendor": ls.get("Vendor ID") or ci.get("vendor_id", ""),
        "family": ls.get("CPU family") or ci.get("cpu family", "0"),
        "model_number": ls.get("Model") or ci.get("model", "0"),
        "flags": ls.get("Flags") or ci.get("flags", ""),
        "threads_per_core": ls.get("Thread(s) per core"),
        "cores": cores,
        "nproc": usable,
        "clock_ghz": round(mhz / 1000.0, 3) if mhz else None,
        "clock_source": ("lscpu" if ls.get("CPU max MHz") or ls.get("CPU MHz") else
                         "cpuinfo MHz" if ci.get("cpu MHz") else "BogoMIPS / 2"),
        "l2": ls.get("L2 cache"), "l3": ls.get("L3 cache"),
        "hypervisor": ls.get("Hypervisor vendor"),
    }
    peak = peak_fp64({**cpu, "family": cpu["family"], "model": cpu["model_number"]})

    def ver(pkg):
        try:
            return md.version(pkg)
        except md.PackageNotFoundError:
            return None

    return {
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "versions": {p: ver(p) for p in ("ridejax", "jax", "jaxlib", "numpy", "scipy",
                                         "casadi", "equinox")},
        "cpu": {k: v for k, v in cpu.items() if k != "flags"},
        "simd_flags": sorted(set(cpu["flags"].split()) & {"sse2", "avx", "avx2", "fma",
                                                          "avx512f"}),
        "memory_bytes": _mem_total_bytes(),
        "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
        "peak": peak,
    }
