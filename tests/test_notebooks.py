"""The notebooks run from top to bottom in a Jupyter kernel, and show what their text says."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks():
    assert NOTEBOOKS


def _printed(nb) -> str:
    return "".join(out.get("text", "") for cell in nb.cells if cell.cell_type == "code"
                   for out in cell.get("outputs", []))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_the_notebook_runs_from_top_to_bottom(path, tmp_path):
    nb = nbformat.read(path, as_version=4)
    # The install cell (%pip install -e ..) sets up a fresh kernel; this one already has the package.
    nb.cells = [c for c in nb.cells if "install" not in c.metadata.get("tags", [])]
    # Its working directory (where the run directory goes) is a temporary one.
    NotebookClient(nb, timeout=900, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    printed = _printed(nb)
    if path.name == "walkthrough.ipynb":
        # The shipped policy lifts each Table I object from the fixed start in CPU MuJoCo.
        assert printed.count("success=True") == 4, printed
        assert (tmp_path / "runs" / "notebook" / "best.npz").is_file()
        assert "replayed in CPU MuJoCo: 20 steps" in printed  # the tiny run's 20-step episodes
    images = [out for cell in nb.cells for out in cell.get("outputs", [])
              if {"image/png", "image/gif"} & set(out.get("data", {}))]
    if path.name == "walkthrough.ipynb":
        assert len(images) >= 3, "the episode's video and the run's two plots are shown"
    if path.name == "train_on_gpu.ipynb":
        # at toy size on a CPU: the live plot, the exported file, its replay and video
        assert (tmp_path / "runs" / "gpu_notebook" / "policy.npz").is_file()
        assert "replayed in CPU MuJoCo:" in printed, printed
        assert len(images) >= 2, "the live plot and the episode's video are shown"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_the_notebook_is_kept_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    assert not any(cell.get("outputs") or cell.get("execution_count")
                   for cell in nb.cells if cell.cell_type == "code")
