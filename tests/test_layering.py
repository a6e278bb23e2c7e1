"""House rules that a test can check (docs/architecture.md §1): which layer may import which, the library never
imports prefect, the CLI loads flows lazily.

Every import counts, also one inside a function (a lazy import is still a dependency)."""
import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# package -> the rigor packages it may import (besides itself). Third-party libraries are not restricted here,
# except prefect (RULES_FORBIDDEN_THIRD_PARTY).
ALLOWED = {
    "rigor.method": {"rigor.core", "rigor.geometry", "rigor.config", "rigor.errors"},
    "rigor.core": {"rigor.geometry", "rigor.errors"},
    "rigor.geometry": {"rigor.errors"},
    "rigor.backends": {"rigor.core", "rigor.geometry", "rigor.config", "rigor.errors", "rigor.io",
                       "rigor.synthetic"},
    "rigor.eval": {"rigor.core", "rigor.geometry", "rigor.config", "rigor.errors", "rigor.io"},
}
FORBIDDEN_THIRD_PARTY = {"prefect"}


def imported_modules(source: str) -> set[str]:
    """Absolute module names imported anywhere in ``source`` (``from a.b import c`` gives ``a.b`` and
    ``a.b.c``: c may be a module)."""
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names |= {f"{node.module}.{a.name}" for a in node.names}
    return names


def _within(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


def violations(root: Path, allowed: dict[str, set[str]] = ALLOWED) -> list[str]:
    """``file: imported module`` for every import that breaks ``allowed`` or imports a forbidden library."""
    out = []
    for path in sorted((root / "rigor").rglob("*.py")):
        module = ".".join(path.relative_to(root).with_suffix("").parts)
        rel = path.relative_to(root)
        for name in sorted(imported_modules(path.read_text())):
            if name.split(".")[0] in FORBIDDEN_THIRD_PARTY:
                out.append(f"{rel}: {name}")
            for package, ok in allowed.items():
                if not _within(module, package) or not _within(name, "rigor"):
                    continue
                # the package itself, the allowed packages, and `from rigor import x` of an allowed x
                if _within(name, package) or any(_within(name, a) for a in ok):
                    continue
                if name == "rigor":
                    continue
                out.append(f"{rel}: {name}")
    return out


def test_layers_import_only_what_they_may():
    assert violations(ROOT) == []


def test_the_check_catches_a_forbidden_import(tmp_path):
    """The rule is not vacuous: a method module that imports the evaluation, a backend that imports the
    method, an eval module that imports the method and a lazy prefect import are each reported."""
    for rel, line in [("rigor/method/stage.py", "from rigor.eval.trajectory import trajectory_metrics"),
                      ("rigor/backends/b.py", "from rigor.method.render import equirect_to_views"),
                      ("rigor/eval/e.py", "import rigor.method.graph"),
                      ("rigor/io/x.py", "def f():\n    import prefect\n")]:
        path = tmp_path / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(line + "\n")
    found = violations(tmp_path)
    assert found == ["rigor/backends/b.py: rigor.method.render",
                     "rigor/backends/b.py: rigor.method.render.equirect_to_views",
                     "rigor/eval/e.py: rigor.method.graph",
                     "rigor/io/x.py: prefect",
                     "rigor/method/stage.py: rigor.eval.trajectory",
                     "rigor/method/stage.py: rigor.eval.trajectory.trajectory_metrics"]


def test_the_method_may_use_its_allowed_layers(tmp_path):
    path = tmp_path / "rigor/method/ok.py"
    path.parent.mkdir(parents=True)
    path.write_text("import numpy\nfrom rigor.core.prediction import BlockPrediction\n"
                    "from rigor.config.stages import GraphConfig\nfrom rigor.method.blocks import Block\n")
    assert violations(tmp_path) == []


def test_importing_the_library_and_cli_does_not_load_prefect():
    code = ("import sys, rigor.cli, rigor.pipeline.run, rigor.pipeline.prepare; "
            "rigor.cli.build_parser(); print('prefect' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "False"
