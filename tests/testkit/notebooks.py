"""Running a notebook of the docs top to bottom, as a reader would in the project's environment.

`run_notebook` executes every cell of a notebook with nbclient on an IPython kernel of the
interpreter running the tests (the venv's ``python3``: ``sys.executable -m ipykernel_launcher``,
whatever kernel specs the user has installed), in the notebook's own folder, and returns the
executed notebook; a cell that raises fails with the cell's source and the error, a cell that
runs longer than ``timeout`` fails with the timeout. `cell_text` gathers what the cells printed,
for the tests to check. Running a notebook starts a kernel process: a test that does is a
``graph`` test (and ``slow`` when it takes more than about 30 s).
"""

from __future__ import annotations

from pathlib import Path
import sys

from jupyter_client.kernelspec import KernelSpec
from jupyter_client.manager import AsyncKernelManager
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError, CellTimeoutError
import nbformat
from nbformat import NotebookNode

#: The kernel's name, as the notebooks' metadata give it.
KERNEL_NAME = 'python3'
#: [s] default time a cell may take.
CELL_TIMEOUT = 300.0


class NotebookError(AssertionError):
    """A notebook's cell raised or ran out of time; the message names the notebook and cell."""


class VenvKernelManager(AsyncKernelManager):
    """A kernel manager whose kernel, whatever its name, is this interpreter's ipykernel: no
    user- or system-wide kernel spec can take its place."""

    @property
    def kernel_spec(self) -> KernelSpec:
        if self._kernel_spec is None:
            self._kernel_spec = KernelSpec(
                argv=[sys.executable, '-m', 'ipykernel_launcher', '-f', '{connection_file}'],
                display_name=f'Python 3 ({sys.executable})', language='python',
                resource_dir='')
        return self._kernel_spec


def run_notebook(path: str | Path, timeout: float = CELL_TIMEOUT) -> NotebookNode:
    """Execute the notebook at ``path`` top to bottom in its folder; the executed notebook.

    ``timeout`` [s] is the time one cell may take. Raises `NotebookError` naming the
    notebook and the failing cell (its source and error) when a cell raises or times out.
    The kernel is stopped in every case.
    """
    path = Path(path).resolve()
    notebook = nbformat.read(path, as_version=4)
    client = NotebookClient(
        notebook, timeout=int(timeout), kernel_name=KERNEL_NAME,
        kernel_manager_class=VenvKernelManager,
        resources={'metadata': {'path': str(path.parent)}})
    try:
        client.execute()
    except CellTimeoutError as error:
        raise NotebookError(f'{path.name}: a cell ran longer than {timeout:g} s: '
                             f'{error}') from None
    except CellExecutionError as error:
        raise NotebookError(f'{path.name}: a cell raised:\n{error}') from None
    return notebook


def cell_text(notebook: NotebookNode) -> str:
    """Everything the notebook's code cells printed or showed as text, in order."""
    parts = []
    for cell in notebook.cells:
        if cell.cell_type != 'code':
            continue
        for output in cell.get('outputs', []):
            if output.output_type == 'stream':
                parts.append(output.text)
            elif output.output_type in ('execute_result', 'display_data'):
                parts.append(output.get('data', {}).get('text/plain', ''))
    return '\n'.join(parts)
