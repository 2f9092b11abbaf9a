"""The house's shape, checked on the source: every import points down (no two modules import each
other, directly or around a circle, even lazily inside a function), envs import no learning code,
and metrics and reports read run files, never learners."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "safecrl"


def module_names() -> dict[str, Path]:
    names = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        names[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return names


def import_graph() -> dict[str, set[str]]:
    """Module -> the package's modules it imports anywhere in its file (a parent package, which
    Python imports first anyway, does not count)."""
    modules = module_names()
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, path in modules.items():
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative: from .x import y
                    parts = package.split(".")[:len(package.split(".")) - node.level + 1]
                    base = ".".join(parts + ([base] if base else []))
                submodules = [f"{base}.{alias.name}" for alias in node.names if f"{base}.{alias.name}" in modules]
                targets = submodules or [base]
            else:
                continue
            graph[module] |= {t for t in targets
                              if t in modules and t != module and not module.startswith(t + ".")}
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_circle_finder_finds_a_circle():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert circles({"a": {"b"}, "b": set()}) == []


def test_every_import_points_down():
    graph = import_graph()
    assert "safecrl.algos.hooks" in graph["safecrl.continual.packnet"]  # the graph sees imports
    assert "safecrl.runner" in graph["safecrl.policy"]  # ... lazy ones too
    assert circles(graph) == []


def test_envs_import_no_learning_code_and_reports_read_no_learners():
    graph = import_graph()
    learning = ("safecrl.algos", "safecrl.safety", "safecrl.continual", "safecrl.runner")
    for module, imported in graph.items():
        if module.startswith(("safecrl.envs", "safecrl.report")) or module == "safecrl.metrics":
            assert not [t for t in imported if t.startswith(learning)], module


def test_the_library_imports_nothing_of_the_study_and_runs_no_git():
    """The paper's study (study/) imports the library; the library knows nothing of it, and the
    git operations (the study's commits) are the study's."""
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text())
        imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.Import) for alias in node.names}
        imported |= {node.module for node in ast.walk(tree)
                     if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module}
        study = sorted(m for m in imported if m == "study" or m.startswith("study."))
        where = path.relative_to(PACKAGE.parent)
        assert not study, f"{where} imports {study}: the library must not know the study"
        assert '"git"' not in path.read_text(), f"{where} runs git: that is the study's"


def test_the_library_carries_none_of_the_papers_numbers_or_released_logs():
    """The paper's tables and the released code's logs are the study's data (study/data/): the
    package holds no data files, and no module reads the paper's or the released logs' files."""
    assert not [p for p in PACKAGE.rglob("*") if p.suffix in (".json", ".gz", ".csv")]
    for path in sorted(PACKAGE.rglob("*.py")):
        text = path.read_text()
        for name in ("paper_results", "released_curves", "paper_nf_seed_std", "paper_released_seeds"):
            assert name not in text, f"{path.relative_to(PACKAGE.parent)} names {name}: that is the study's"
