"""How big each ``ridejax bench`` measurement is (:class:`Sizes`: ``FULL``, ``QUICK``,
``TINY``), the random courses it runs over, and every figure's keys in its report.
"""

from __future__ import annotations

from dataclasses import dataclass

RANDOM_TERRAINS = ("RAND050", "RAND075", "RAND100", "RAND150", "RAND200", "RAND250",
                   "RAND300", "RAND350", "RAND400", "RAND500")


@dataclass(frozen=True)
class Sizes:
    """How big each measurement is.

    Attributes:
        terrains, speeds: the batched grid (``terrains x speeds`` runs).
        seconds: simulated length of every batched and gradient run, s.
        chunk: runs per compiled call (rounded to a multiple of the device count).
        repeats: timed repetitions (the minimum is reported).
        grad_runs: runs in the gradient batch.
        latency_reps: timed repetitions of the single run.
        baseline_steps: samples of the baselines' run (the jeep over BUMPS3 at 10 mph):
            None for the whole run, else its first ``baseline_steps``.
        tight_solve_ivp: also run solve_ivp at ``rtol = 1e-7``.
        side_passes: also run the XLA-defaults pass and the gradient-memory process.
    """

    terrains: int
    speeds: int
    seconds: float
    chunk: int
    repeats: int
    grad_runs: int
    latency_reps: int
    baseline_steps: int | None
    tight_solve_ivp: bool
    side_passes: bool

    @property
    def runs(self) -> int:
        return self.terrains * self.speeds


FULL = Sizes(10, 100, 20.0, 500, 3, 64, 20, None, True, True)
QUICK = Sizes(4, 16, 4.0, 64, 2, 16, 5, 1500, False, False)
TINY = Sizes(2, 4, 0.5, 8, 1, 4, 2, 200, False, False)
"""Smallest sizes (the test suite's): every figure's code path, numbers not meaningful."""

FIGURE_KEYS = {
    "single_run": ("compile_s", "latency_ms", "steps"),
    "throughput": ("steps_per_s", "simulated_s_per_s", "wall_s", "runs", "compile_s"),
    "gradient": ("forward_s", "value_and_grad_s", "ratio", "peak_memory_bytes"),
    "baselines": ("reference", "solve_ivp_rk45_rtol1e-6", "numpy_rk4", "ridejax_rk4"),
    "ratios": ("per_run_throughput_vs_solve_ivp", "per_run_throughput_vs_numpy_rk4",
               "per_run_throughput_vs_reference", "single_run_vs_solve_ivp"),
    "flops": ("xla_ops_per_step", "model_flops_per_step", "peak_fp64_flops",
              "fraction_of_peak"),
}
"""Every figure's keys in the JSON report (``--json``), by section."""
