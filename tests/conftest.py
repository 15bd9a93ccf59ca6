import os

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("RAY_DEDUP_LOGS", "0")
# CPU is the tested default: device="auto" would pick CUDA on a GPU machine (bench_gpu.py covers that)
os.environ.setdefault("TEACHBOT_DEVICE", "cpu")
if os.environ.get("PYTEST_XDIST_WORKER"):
    # scripts/test.sh runs one pytest worker per core: one thread each (and in the commands the
    # tests start), not one per core in every worker
    for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


@pytest.fixture(autouse=True)
def _every_saved_figure_is_readable(monkeypatch: pytest.MonkeyPatch):
    """Every figure a test saves must have axis labels, legends for several series, distinct
    colours per legend entry (issue 20: "every plot with labelled axes, distinct colours and
    legends"); see :func:`teachbot.plots.figure_problems`. The test that drew it fails."""
    import matplotlib.figure

    from teachbot.plots import figure_problems

    found: list[str] = []
    original = matplotlib.figure.Figure.savefig

    def checked(self, fname, *args, **kwargs):  # type: ignore[no-untyped-def]
        what = fname if isinstance(fname, (str, os.PathLike)) else (self.get_suptitle() or "a figure")
        found.extend(f"{what}: {p}" for p in figure_problems(self))
        return original(self, fname, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", checked)
    yield
    assert not found, "unreadable figure(s):\n" + "\n".join(found)
