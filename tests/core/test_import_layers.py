"""Data flows one way: every import between gaitpref's packages runs downward through
LAYERS (lazy imports inside functions included), so there is no cycle and no upward arrow.
A new package (or top-level module) must be placed in a layer here."""

import ast
from pathlib import Path

import gaitpref

# lowest first; a module may import from strictly lower layers only (none beside it)
LAYERS = (
    ("errors",),
    ("files", "executor", "config"),  # config: the one coercer and builder of typed configs
    ("robot",),  # the model, its figures and kinematics
    ("task",),  # omega, the gaits, the envelopes, the reward
    ("sim",),  # the physics core, the batched env, records, rendering
    ("policies",),
    ("rollout",),
    ("deploy", "language", "preference"),
    ("train", "study"),
    ("app",),
    ("cli",),
    ("bench",),
)
RANK = {name: rank for rank, names in enumerate(LAYERS) for name in names}
ROOT = Path(gaitpref.__file__).parent


def _package(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if parts[0] == "gaitpref" and len(parts) > 1 else None


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "gaitpref":
                out |= {f"gaitpref.{alias.name}" for alias in node.names}
            else:
                out.add(node.module)
        elif isinstance(node, ast.Import):
            out |= {alias.name for alias in node.names}
    return {p for p in map(_package, out) if p}


def edges() -> set[tuple[str, str, str]]:
    """(importing package, imported package, file) for every import across packages."""
    out = set()
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT)
        source = rel.parts[0] if len(rel.parts) > 1 else rel.stem
        if source == "__init__":
            continue
        out |= {(source, target, str(rel)) for target in _imports(path) if target != source}
    return out


def test_every_package_has_a_layer():
    found = {p.name for p in ROOT.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    found |= {p.stem for p in ROOT.glob("*.py") if p.stem != "__init__"}
    assert found - set(RANK) == set()


def test_imports_run_downward_only():
    upward = sorted(f"{file}: {source} -> {target}" for source, target, file in edges()
                    if RANK[target] >= RANK[source])
    assert upward == []


def test_the_check_sees_an_upward_import(tmp_path):
    path = tmp_path / "reward.py"
    path.write_text("def f():\n    from gaitpref.sim import vec_env\n")
    assert _imports(path) == {"sim"} and RANK["sim"] > RANK["task"]
