"""experiments/analysis.ipynb runs top to bottom on a small results directory."""

from __future__ import annotations

from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parents[2] / "experiments" / "analysis.ipynb"


@pytest.mark.parametrize("folder", ["results_dir", "pruned_results_dir"])
def test_analysis_notebook(tmp_path, request, folder):
    """The parameter cell takes the results folder; every cell runs; figures are shown;
    the same on a folder that keeps only the best runs' plans."""
    results_dir = request.getfixturevalue(folder)
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    params = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    assert len(params) == 1 and "results_dir =" in params[0].source
    figures = tmp_path / "figures"
    params[0].source = f"results_dir = {str(results_dir)!r}\nfigures_dir = {str(figures)!r}"
    client = nbclient.NotebookClient(nb, timeout=120, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    # comparison, convergence, then 3D, map and state-time for each of the two cases
    assert len(images) == 2 + 3 * 2
    assert len(list(figures.glob("*.png"))) == 8
    text = "".join(o.get("text", "") for o in outputs)
    assert "4 runs in" in text and "3 finished" in text
