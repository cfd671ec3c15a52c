"""Count `Any` in the public API annotations of gatsbi_cli: `python bench/api_any.py .`

Public: modules whose dotted path has no part starting with '_' (except __init__), top-level
functions/classes not starting with '_', their public methods, and annotated class attributes.
Counts every `Any` name in parameter/return/attribute annotations.
"""

import ast
import collections
import pathlib
import re
import sys

root = pathlib.Path(sys.argv[1]) / "gatsbi_cli"


def n_any(ann):
    if ann is None:
        return 0
    s = ast.unparse(ann) if not isinstance(ann, ast.Constant) else str(ann.value)
    import re

    return len(re.findall(r"\bAny\b", s)) + sum(len(re.findall(rf"\b{a}\b", s)) for a in aliases)


def fn_count(f):
    a = f.args
    c = sum(n_any(x.annotation) for x in a.posonlyargs + a.args + a.kwonlyargs)
    c += n_any(a.vararg.annotation) if a.vararg else 0
    c += n_any(a.kwarg.annotation) if a.kwarg else 0
    return c + n_any(f.returns)


# module-level aliases whose value mentions Any count as Any where used (e.g. JsonDict), plain
# or annotated with TypeAlias
aliases = set()
for f in sorted(root.rglob("*.py")):
    for node in ast.parse(f.read_text()).body:
        if (
            isinstance(node, ast.Assign)
            and len(node.targets) == 1
            and isinstance(node.targets[0], ast.Name)
        ) and re.search(r"\bAny\b", ast.unparse(node.value)):
            aliases.add(node.targets[0].id)
        elif (  # `X: TypeAlias = ...` hides Any just as well
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and node.value is not None
            and "TypeAlias" in ast.unparse(node.annotation)
            and re.search(r"\bAny\b", ast.unparse(node.value))
        ):
            aliases.add(node.target.id)
per = collections.Counter()
for f in sorted(root.rglob("*.py")):
    rel = f.relative_to(root.parent)
    if any(p.startswith("_") and p != "__init__.py" and p != "__main__.py" for p in rel.parts):
        continue
    if rel.parts[1:2] == ("cli",):
        continue  # click commands are not a library API
    tree = ast.parse(f.read_text())
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not node.name.startswith(
            "_"
        ):
            per[str(rel)] += fn_count(node)
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            for b in node.body:
                if isinstance(b, (ast.FunctionDef, ast.AsyncFunctionDef)) and (
                    not b.name.startswith("_") or b.name == "__init__"
                ):
                    per[str(rel)] += fn_count(b)
                elif (
                    isinstance(b, ast.AnnAssign)
                    and isinstance(b.target, ast.Name)
                    and not b.target.id.startswith("_")
                ):
                    per[str(rel)] += n_any(b.annotation)
print("aliases counted as Any:", sorted(aliases))
print("total", sum(per.values()))
for k, v in per.most_common():
    if v:
        print(f"{v:4d} {k}")
