"""The notebooks of notebooks/ run top to bottom (integration), and are clean.

Notebooks are found from the folder, so a new notebook is tested by adding
it. Each one runs in a fresh kernel of this environment's Python (nbclient's
``python3`` kernel is the ipykernel installed beside the tests; nothing needs
``python -m ipykernel install``), with the notebook's folder as the working
directory and the files it writes sent to a temporary folder
(``TRAJSCALE_NOTEBOOK_OUT``). A cell that raises, including a failed
``assert`` on the notebook's key numbers, fails the test.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

NOTEBOOK_DIR = Path(__file__).resolve().parent.parent / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
CELL_TIMEOUT = 600  # [s], per cell

#: Appended to each notebook run: which Python the kernel is.
_WHICH_PYTHON = "import sys\nprint(sys.prefix)"
#: Terminal colour codes in IPython tracebacks.
_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def _ids(path: Path) -> str:
    return path.name


def test_notebooks_are_found():
    assert NOTEBOOKS, f"no notebook found in {NOTEBOOK_DIR}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids)
def test_notebook_is_committed_without_outputs(path):
    """Unit: valid nbformat, no outputs or execution counts (small, readable)."""
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    dirty = [
        i
        for i, cell in enumerate(nb.cells)
        if cell.cell_type == "code"
        and (cell.get("outputs") or cell.get("execution_count") is not None)
    ]
    assert not dirty, (
        f"{path.name}: code cells {dirty} hold outputs or execution counts; "
        "clear all outputs before committing"
    )


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids)
def test_notebook_runs(path, tmp_path, monkeypatch):
    """Integration: every cell runs without error, in this environment's Python."""
    monkeypatch.setenv("TRAJSCALE_NOTEBOOK_OUT", str(tmp_path / "out"))
    # No IPython profile or startup file of the user's leaks into the run.
    monkeypatch.setenv("IPYTHONDIR", str(tmp_path / "ipython"))
    nb = nbformat.read(path, as_version=4)
    n_cells = len(nb.cells)
    nb.cells.append(nbformat.v4.new_code_cell(_WHICH_PYTHON))
    client = NotebookClient(
        nb,
        timeout=CELL_TIMEOUT,
        kernel_name="python3",
        resources={"metadata": {"path": str(path.parent)}},
    )
    failure = None
    try:
        client.execute()
    except CellExecutionError as exc:
        failure = _ANSI.sub("", str(exc))  # the cell and its traceback
    if failure is not None:
        pytest.fail(f"{path.name}: a cell failed:\n{failure}", pytrace=False)

    for i, cell in enumerate(nb.cells[:n_cells]):
        if cell.cell_type != "code":
            continue
        assert cell.execution_count is not None, f"{path.name}: cell {i} did not run"
        errors = [out for out in cell.outputs if out.output_type == "error"]
        assert not errors, f"{path.name}: cell {i} raised {errors[0].ename}"

    printed = "".join(
        out.get("text", "")
        for out in nb.cells[-1].outputs
        if out.output_type == "stream" and out.name == "stdout"
    ).strip()
    assert Path(printed).resolve() == Path(sys.prefix).resolve(), (
        f"the kernel ran the Python of {printed!r}, not the tests' {sys.prefix!r}"
    )
