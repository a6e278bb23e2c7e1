"""House rules that a test can check: the library never imports prefect; the CLI loads flows lazily."""
import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_rigor_never_imports_prefect():
    offenders = [str(p.relative_to(ROOT)) for p in (ROOT / "rigor").rglob("*.py") if "prefect" in _imports(p)]
    assert offenders == []


def test_importing_the_library_and_cli_does_not_load_prefect():
    code = ("import sys, rigor.cli, rigor.pipeline.run, rigor.pipeline.prepare; "
            "rigor.cli.build_parser(); print('prefect' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "False"
