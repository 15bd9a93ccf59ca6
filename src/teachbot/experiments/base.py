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


def check_options(who: str, options: dict[str, Any], known: dict[str, str]) -> None:
    """Refuse option names the experiment does not read (a misspelt ``--set`` must not be ignored)."""
    from teachbot.config import ConfigError

    prefixes = tuple(k for k in known if k.endswith("."))
    bad = sorted(k for k in options if k not in known and not (prefixes and k.startswith(prefixes)))
    if bad:
        names = ", ".join(k + "<field>" if k.endswith(".") else k for k in sorted(known)) or "(none)"
        raise ConfigError(f"{who}: unknown experiment option(s) {bad}; known: {names}")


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
    #: the options this experiment reads (``--set NAME=VALUE``), name -> one doc line; None = the
    #: subclass validates its own options in ``__init__``. Names ending in ``.`` are prefixes
    #: (``"agent."`` accepts ``agent.lr`` etc., checked later against the agent's config).
    option_docs: ClassVar[dict[str, str] | None] = None

    def __init__(self, **options: Any):
        if self.option_docs is not None:
            check_options(type(self).__name__, options, self.option_docs)
        self.options = options

    def run_seed(self, seed: int, out_dir: Path, quick: bool = False) -> SeedResult:
        """Run every condition for one seed, writing any per-seed artifacts under ``out_dir``.

        ``quick`` asks for a small budget (tests, CI smoke runs); the full budget otherwise.
        """
        raise NotImplementedError

    def report_extra(self, results: list[SeedResult], out_dir: Path) -> str:
        """Optional extra markdown (tables laid out like the paper's, extra plots) for report.md."""
        return ""
