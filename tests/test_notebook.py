"""docs/examples/quickstart.ipynb runs from top to bottom in a fresh kernel (nbclient), as a
user would run it (its own asserts check the result against the sample's truth)."""

from __future__ import annotations

import nbclient
import nbformat

from .conftest import REPO


def test_the_quickstart_notebook_runs():
    path = REPO / "docs" / "examples" / "quickstart.ipynb"
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(path.parent)}})
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    html = [o["data"]["text/html"] for o in outputs if "text/html" in o.get("data", {})]
    assert any("Total mass" in h and "95 % interval" in h for h in html)  # the Result's own view
