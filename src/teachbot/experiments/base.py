"""The experiment interface: one registered class per paper figure/table.

An experiment runs one seed at a time (:meth:`Experiment.run_seed`, executed in a Ray worker)
and returns a :class:`SeedResult`; :mod:`teachbot.experiments.runner` runs N seeds in parallel on
Ray; :mod:`teachbot.experiments.summary` aggregates curves (mean with a 95 % percentile-bootstrap
band) and scalars (mean, bootstrap interval, IQM), compares conditions (probability of
improvement, mean difference, Welch's t only at n >= 3 per group; see :mod:`teachbot.stats`),
draws the plots and writes ``report.md``.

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


#: x-axis labels of the registered experiments' curves, by module (what their Curve.x counts)
X_LABELS: dict[str, str] = {
    "her_reach": "epoch",
    "ebnn": "episode",
    "pets_step_response": "time step within the evaluation episode",
    "perception_arm": "env steps",
    "hitl": "robot step",
    "idk": "epoch",
    "trivial": "episode",
    "pets_vs_ddpg": "env steps",
}


def x_label_of(exp: Experiment) -> str:
    return exp.x_label or X_LABELS.get(type(exp).__module__.rsplit(".", 1)[-1], "step")


class Experiment:
    """Subclass, set ``conditions``, implement ``run_seed``."""

    conditions: ClassVar[tuple[str, ...]] = ()
    #: pairs of conditions to Welch-test; None = every pair
    comparisons: ClassVar[tuple[tuple[str, str], ...] | None] = None
    #: metrics where lower is better (for the report's wording only)
    lower_is_better: ClassVar[tuple[str, ...]] = ()
    #: what the curves' x axis counts (plot label); None = :data:`X_LABELS` by module, else "step"
    x_label: ClassVar[str | None] = None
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
