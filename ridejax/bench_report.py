"""The ``ridejax bench`` report: ratios to the baselines, the flop summary, the text.
"""

from __future__ import annotations


def ratios(r: dict) -> dict:
    b = r["baselines"]
    jeep = r["throughput"]["m151a1"]["simulated_s_per_s"]
    single = b["ridejax_rk4"]["simulated_s_per_s"]  # the baselines' own run
    out = {}
    for key, name in (("solve_ivp", "solve_ivp_rk45_rtol1e-6"),
                      ("solve_ivp_rtol1e-7", "solve_ivp_rk45_rtol1e-7"),
                      ("numpy_rk4", "numpy_rk4"), ("reference", "reference")):
        base = b.get(name, {}).get("simulated_s_per_s")
        out[f"per_run_throughput_vs_{key}"] = jeep / base if base else None
        out[f"single_run_vs_{key}"] = single / base if base else None
    return out


def flops_summary(r: dict, counts: dict) -> dict:
    peak = r["machine"]["peak"]["peak_fp64_flops"]
    out = {"how": ("xla_ops_per_step: arithmetic instructions of the optimized loop bodies "
                   "(fusions opened), each counted once per element, per run and step, for "
                   "the whole batched kernel (simulation and metric filters); "
                   "model_flops_per_step: arithmetic primitives of one RK4 step's jaxpr, "
                   "before optimization; fraction_of_peak: measured steps/s x "
                   "xla_ops_per_step / peak"),
           "peak_fp64_flops": peak, "peak_how": r["machine"]["peak"]["how"]}
    for name, c in counts.items():
        sps = r["throughput"][name]["steps_per_s"]
        rate = sps * c["xla_ops_per_step"]
        out[name] = {**c, "achieved_flops": rate,
                     "fraction_of_peak": rate / peak if peak else None}
    out["xla_ops_per_step"] = counts["m151a1"]["xla_ops_per_step"]
    out["model_flops_per_step"] = counts["m151a1"]["model_flops_per_step"]
    out["fraction_of_peak"] = out["m151a1"]["fraction_of_peak"]
    return out


def _g(x, fmt=".3g"):
    return "n/a" if x is None else format(x, fmt)


def format_report(r: dict) -> str:
    """The human-readable report."""
    m, s, t, g, b = (r["machine"], r["single_run"], r["throughput"], r["gradient"],
                     r["baselines"])
    cpu = m["cpu"]
    lines = [
        f"ridejax bench ({r['sizes_name']}), {m['date']}",
        f"machine: {cpu['model']}, {cpu['cores']} cores ({cpu['nproc']} usable), "
        f"{_g(cpu['clock_ghz'])} GHz ({cpu['clock_source']}), {' '.join(m['simd_flags'])}, "
        f"{_g((m['memory_bytes'] or 0) / 2**30, '.1f')} GiB; "
        f"load {' '.join(f'{x:.1f}' for x in m['load_average'])} before, "
        f"{' '.join(f'{x:.1f}' for x in r['load_average_after'])} after",
        "versions: " + ", ".join(f"{k} {v}" for k, v in m["versions"].items() if v)
        + f", python {m['python']}",
        f"XLA_FLAGS: {r['xla_flags']}   devices: {len(r['devices'])}",
        "",
        f"1. single run ({s['vehicle']}, {s['terrain']}, {s['speed_mph']:g} mph, "
        f"{s['steps']} steps of {s['dt_s'] * 1e3:g} ms): compile {s['compile_s']:.2f} s, "
        f"latency {s['latency_ms']:.2f} ms (median {s['latency_median_ms']:.2f}); "
        f"targets < 5 s, < 5 ms",
    ]
    for name, v in t.items():
        lines.append(
            f"2. batched {name}: {v['runs']} runs x {v['seconds_per_run']:g} s "
            f"({v['n_steps']} steps), chunks of {v['chunk']} on {v['devices']} devices: "
            f"{v['wall_s']:.2f} s, {v['steps_per_s']:.3g} system-steps/s, "
            f"{v['simulated_s_per_s']:.4g} simulated s per s, {v['per_run_ms']:.3g} ms/run "
            f"(compile {v['compile_s']:.1f} s)")
    if r.get("xla_defaults"):
        d = r["xla_defaults"]
        lines.append(
            f"   with XLA's default flags: single run {d['single_run']['latency_ms']:.2f} ms, "
            f"jeep {d['throughput']['m151a1']['steps_per_s']:.3g} system-steps/s")
    mem = g["memory_analysis"]
    lines.append(
        f"3. gradient ({g['runs']} runs x {g['n_steps']} steps, {g['n_params']} spring and "
        f"damper breakpoints, DEFAULT_SMOOTHING): forward {g['forward_s']:.2f} s, "
        f"value+grad {g['value_and_grad_s']:.2f} s, ratio {g['ratio']:.2f} (target <= 3); "
        f"memory (XLA buffers per device, {g['runs'] // g['devices']} runs each) "
        f"{g['peak_memory_bytes'] / 2**20:.0f} MiB (temp "
        f"{mem.get('temp_size_in_bytes', 0) / 2**20:.0f} MiB); process max RSS "
        + (f"{g['process_rss']['max_rss_bytes'] / 2**20:.0f} MiB" if g["process_rss"]
           else "not measured") + " (target 2 GiB)")
    a = g.get("adjoint")
    if a:
        lines.append(
            f"   same process, interleaved: forward {a['forward_s']:.2f} s; value+grad with "
            f"per-step checkpoint (today) {a['checkpoint_s']:.2f} s = x{a['ratio_checkpoint']:.2f}"
            f", with the discrete adjoint (checkpoint='adjoint') {a['adjoint_s']:.2f} s = "
            f"x{a['ratio']:.2f} (target <= 3)"
            + (f"; by this process's CPU time x{a['cpu_ratio_checkpoint']:.2f} and "
               f"x{a['cpu_ratio']:.2f}" if "cpu_ratio" in a else "")
            + f", memory {a['peak_memory_bytes'] / 2**20:.0f} MiB"
            f" per device, gradient max rel. diff {a['grad_max_rel_diff']:.1e}; XLA ops per "
            f"run-step {a['xla_ops_per_step_loops']}")
    lines.append(
        f"   XLA ops per run-step, time loops: forward {g['xla_ops_per_step_forward_loops']}, "
        f"value+grad {g['xla_ops_per_step_value_and_grad_loops']}")
    lines.append(f"4. baselines ({b['vehicle']}, {b['terrain']}, {b['speed_mph']:g} mph, "
                 f"{'the whole run' if b['whole_run'] else 'its first'} {b['simulated_s']:.2f} "
                 "s); error vs the reference (absorbed power / RMS / peak):")
    for key in ("reference", "ridejax_rk4", "solve_ivp_rk45_rtol1e-6",
                "solve_ivp_rk45_rtol1e-7", "numpy_rk4"):
        v = b.get(key)
        if not v:
            continue
        if v.get("available") is False:
            lines.append(f"   {key}: not available ({v.get('note')})")
            continue
        e = v.get("errors")
        err = ("(the reference)" if key == "reference" else
               "n/a" if not e else " / ".join(f"{e[k]:+.1e}" for k in
                                              ("absorbed_power_w", "rms_g", "peak_g")))
        lines.append(f"   {key:<24} {v['wall_s'] * 1e3:10.1f} ms  "
                     f"{v['simulated_s_per_s']:9.3g} sim-s/s   {err}")
    ra = r["ratios"]
    lines.append("5. ratios (ridejax batched per-run throughput, simulated s per wall s, over "
                 "each baseline's; single run in brackets):")
    for key in ("solve_ivp", "solve_ivp_rtol1e-7", "numpy_rk4", "reference"):
        a, c = ra.get(f"per_run_throughput_vs_{key}"), ra.get(f"single_run_vs_{key}")
        if a is not None:
            lines.append(f"   vs {key:<20} {a:10.3g}x   [{_g(c)}x]")
    f = r["flops"]
    for name in t:
        fv = f.get(name)
        if fv:
            lines.append(
                f"   {name}: {fv['xla_ops_per_step']:.0f} XLA ops per system-step "
                f"(model {fv['model_flops_per_step']}), {fv['achieved_flops'] / 1e9:.2f} "
                f"GFLOP/s = {_g(fv['fraction_of_peak'], '.1%')} of peak "
                f"{_g((f['peak_fp64_flops'] or 0) / 1e9, '.1f')} GFLOP/s ({f['peak_how']})")
    if r.get("process"):
        from .bench_process import format_process

        lines += format_process(r["process"])
    lines.append(f"(elapsed {r['elapsed_s']:.0f} s)")
    return "\n".join(lines)
