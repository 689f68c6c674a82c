"""Benchmarks of the per-tick code (``slipwalk bench``): medians over repeated blocks.

Timings are wall-clock with ``time.perf_counter`` on the current machine; the block median
resists a busy neighbour better than a mean. Each figure is also given as a share of the
1 kHz control budget (1000 us per tick).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

from estimation.config import EstimatorConfig
from estimation.slip_predictor import FootSlipPredictor, predict_batch
from estimation.synthetic import SyntheticFoot, simulate_foot

__all__ = ["bench_estimator", "time_blocks"]

BUDGET_US = 1000.0


def time_blocks(fn: Callable[[], Any], calls_per_block: int, blocks: int) -> list[float]:
    """Microseconds per call of ``fn`` in each of ``blocks`` blocks."""
    out = []
    for _ in range(blocks):
        t0 = time.perf_counter()
        for _ in range(calls_per_block):
            fn()
        out.append((time.perf_counter() - t0) / calls_per_block * 1e6)
    return out


def _two_feet_ticker(cfg: EstimatorConfig, cols: list[list[float]]) -> Callable[[], None]:
    """A callable that runs one tick of both feet's predictors on the next recorded sample."""
    left, right = FootSlipPredictor(cfg), FootSlipPredictor(cfg)
    n = len(cols[0])
    k = 0

    def tick() -> None:
        nonlocal k
        i = k % n
        j = (i + n // 2) % n
        left.update(cols[0][i], cols[1][i], cols[2][i], cols[3][i], cols[4][i])
        right.update(cols[0][j], cols[1][j], cols[2][j], cols[3][j], cols[4][j])
        k += 1

    return tick


def bench_estimator(samples: int = 20000, blocks: int = 15) -> dict[str, Any]:
    """Predictor update for both feet (us per tick) and batch replay (samples per second)."""
    data = simulate_foot(SyntheticFoot(seed=1))
    n = len(data["label"])
    cols = [list(map(float, data[c])) for c in ("fx", "fy", "fz", "ax", "ay")]
    results: dict[str, Any] = {}
    for name, cfg in (
        ("paper_xy_force", EstimatorConfig()),
        ("norm_coefficient", EstimatorConfig(axes="norm", domain="coefficient")),
    ):
        per_tick = time_blocks(_two_feet_ticker(cfg, cols), samples // blocks, blocks)
        med = statistics.median(per_tick)
        signals = {c: data[c] for c in ("fx", "fy", "fz", "ax", "ay")}
        rates = []
        for _ in range(3):
            t0 = time.perf_counter()
            predict_batch(cfg, signals)
            rates.append(n / (time.perf_counter() - t0))
        results[name] = {
            "update_both_feet_us_median": med,
            "update_both_feet_us_p90": sorted(per_tick)[int(0.9 * (len(per_tick) - 1))],
            "share_of_1khz_budget": med / BUDGET_US,
            "batch_samples_per_s_median": statistics.median(rates),
        }
    return results
