"""Import structure: the checker's path loads no solver, and the package has no import cycle."""

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

from lmi import DelaySystem, certify, save_certificates, ultimate_bound

LMI = Path(__file__).resolve().parents[2] / "lmi"
#: Modules only solving (cvxpy), the Gaussian radii (scipy.stats), the multiplier search
#: (scipy.optimize) or nothing here (control, scipy.signal) need.
HEAVY = ("cvxpy", "control", "scipy.signal", "scipy.stats", "scipy.optimize")


@pytest.fixture(scope="module")
def cert_file(tmp_path_factory):
    sys_ = DelaySystem(A=[[0.5]], Ad=[[0.2]], E=[[1.0]], domain="discrete")
    path = tmp_path_factory.mktemp("imports") / "cert.json"
    save_certificates(path, [certify(sys_, "wirtinger", 2), ultimate_bound(sys_, 1.0, 2)])
    return path


def _loaded_after(code: str) -> dict:
    tail = f"import json, sys\nprint(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"
    probe = f"{code}\n{tail}"
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_check_path_imports_no_solver(cert_file):
    assert _loaded_after("import lmi.check, lmi.verify") == []
    assert _loaded_after("import lmi") == []
    run = f"from lmi.cli import main\nassert main(['check', {str(cert_file)!r}]) == 0"
    assert _loaded_after(run) == []


def test_solving_still_imports_cvxpy():
    # the probe is not vacuous: the same subprocess sees cvxpy once a problem is solved
    code = "import lmi\nlmi.certify(lmi.DelaySystem(A=[[0.5]], domain='discrete'), 'jensen', 1)"
    assert "cvxpy" in _loaded_after(code)


def _imports(path: Path) -> set[str]:
    """lmi modules imported by ``path`` anywhere except under ``if TYPE_CHECKING:``."""
    tree = ast.parse(path.read_text())
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", "") == "TYPE_CHECKING":
            skip |= {id(n) for b in node.body for n in ast.walk(b)}
    out = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("lmi"):
            if node.module == "lmi":
                out |= {f"lmi.{a.name}" for a in node.names if (LMI / f"{a.name}.py").exists()}
            else:
                out.add(node.module)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("lmi.")}
    return out


def test_no_import_cycle():
    graph = {f"lmi.{p.stem}": _imports(p) for p in LMI.glob("*.py") if p.stem != "__init__"}
    assert "lmi.peak" in graph["lmi.peak_gain"]  # the parser sees the imports
    state: dict[str, int] = {}

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                cycle = [*stack[stack.index(nxt) :], nxt] if nxt in stack else [node, nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if nxt in graph and not state.get(nxt):
                visit(nxt, [*stack, nxt])
        state[node] = 2

    for module in sorted(graph):
        if not state.get(module):
            visit(module, [module])
