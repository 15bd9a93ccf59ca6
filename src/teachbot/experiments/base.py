"""The experiment interface: one registered class per paper figure/table.

An experiment runs one seed at a time (:meth:`Experiment.run_seed`, executed in a Ray worker)
and returns a :class:`SeedResult`; :mod:`teachbot.experiments.runner` runs N seeds in parallel on
Ray, aggregates curves (mean +- 95 % CI), runs Welch t-tests (scipy.stats) between conditions on
every scalar metric, draws the plots and writes ``report.md``.

    @register("experiment", "her-reach", description="DDPG+HER on fixed/front/sphere goals")
    class HerReach(Experiment):
        conditions = ("fixed", "front", "sphere")
        def run_seed(self, seed, out_dir, quick): ...
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar


@dataclass
class Curve:
    """y over x for one seed (e.g. success rate over env steps)."""

    x: list[float]
    y: list[float]


@dataclass
class SeedResult:
    """What one seed of an experiment produced.

    curves[condition][metric] -> Curve  (drawn as mean +- 95 % CI over seeds per condition)
    scalars[condition][metric] -> float (aggregated and Welch-tested between conditions)
    extra: anything JSON-serialisable the experiment's own ``report_extra`` wants later.
    """

    curves: dict[str, dict[str, Curve]] = field(default_factory=dict)
    scalars: dict[str, dict[str, float]] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)


class Experiment:
    """Subclass, set ``conditions``, implement ``run_seed``."""

    conditions: ClassVar[tuple[str, ...]] = ()
    #: pairs of conditions to Welch-test; None = every pair
    comparisons: ClassVar[tuple[tuple[str, str], ...] | None] = None
    #: metrics where lower is better (for the report's wording only)
    lower_is_better: ClassVar[tuple[str, ...]] = ()
    default_seeds: ClassVar[int] = 4

    def __init__(self, **options: Any):
        self.options = options

    def run_seed(self, seed: int, out_dir: Path, quick: bool = False) -> SeedResult:
        """Run every condition for one seed, writing any per-seed artifacts under ``out_dir``.

        ``quick`` asks for a small budget (tests, CI smoke runs); the full budget otherwise.
        """
        raise NotImplementedError

    def report_extra(self, results: list[SeedResult], out_dir: Path) -> str:
        """Optional extra markdown (tables laid out like the paper's, extra plots) for report.md."""
        return ""
