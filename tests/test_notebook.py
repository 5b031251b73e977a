"""examples/quickstart.ipynb runs top to bottom (issue 15 item 3), in a kernel of this Python.

The kernel is this interpreter (``sys.executable -m ipykernel_launcher``), declared by a
kernelspec written into a temporary ``JUPYTER_PATH``: not whatever ``python3`` kernel the
machine has registered, which may lack slipgait.  The test skips, saying so, only when that
kernel cannot be started (ipykernel missing, no local sockets); an error in any cell fails it.
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat", reason="nbformat is in the test extra")
nbclient = pytest.importorskip("nbclient", reason="nbclient is in the test extra")

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "quickstart.ipynb"
KERNEL = "slipgait-test-venv"


def _kernelspec(root: Path) -> None:
    spec = root / "kernels" / KERNEL
    spec.mkdir(parents=True)
    (spec / "kernel.json").write_text(
        json.dumps(
            {
                "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
                "display_name": "slipgait tests (this venv)",
                "language": "python",
            }
        ),
        encoding="utf-8",
    )


def test_the_committed_notebook_has_no_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code
    for cell in code:
        assert cell.outputs == [] and cell.execution_count is None, cell.source[:60]


@pytest.fixture()
def kernel_name(tmp_path, monkeypatch):
    pytest.importorskip("ipykernel", reason="ipykernel (test extra) runs the notebook's kernel")
    jupyter = tmp_path / "jupyter"
    _kernelspec(jupyter)
    monkeypatch.setenv("JUPYTER_PATH", str(jupyter))
    monkeypatch.setenv("MPLBACKEND", "Agg")  # the notebook's %matplotlib inline replaces it
    from jupyter_client.kernelspec import KernelSpecManager

    # the spec itself must be found (a mistake here is this test's, not a missing kernel)
    assert KernelSpecManager().get_kernel_spec(KERNEL).argv[0] == sys.executable
    return KERNEL


def test_quickstart_runs_top_to_bottom(tmp_path, kernel_name):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    work = tmp_path / "work"
    work.mkdir()
    client = nbclient.NotebookClient(
        nb,
        kernel_name=kernel_name,
        timeout=180,
        startup_timeout=60,
        resources={"metadata": {"path": str(work)}},
    )
    t0 = time.perf_counter()
    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(client.setup_kernel())
        except Exception as exc:  # noqa: BLE001 - whatever stops the kernel from starting
            pytest.skip(f"no Jupyter kernel could be started here ({type(exc).__name__}: {exc})")
        # a cell that raises fails the test here (CellExecutionError: the cell, its traceback)
        for index, cell in enumerate(nb.cells):
            client.execute_cell(cell, index)
    wall = time.perf_counter() - t0
    code = [c for c in nb.cells if c.cell_type == "code"]
    outputs = [o for c in code for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    # every code cell ran, in order
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1))
    # the figures show as images: the 7 paper figures, the feedback's deviation, the loaded fig08
    pngs = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(pngs) >= 9, len(pngs)
    # the directory the notebook wrote, read back, re-simulated: the same trajectory (to the
    # 15 significant digits of trajectory.csv, on quantities of order 0.1-30)
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    line = next(x for x in text.splitlines() if x.startswith("largest difference"))
    assert float(line.rsplit(":", 1)[1]) < 1e-9, line
    assert (work / "results" / "quickstart" / "trajectory.csv").is_file()
    print(f"the notebook ran in {wall:.1f} s")  # how long is a benchmark's question
