"""A small mutation run over famsim's physics and laws (issue 16; not part of ``make test``).

Each mutant is one single-point change of one source file: a comparison flipped (``<`` to
``>=`` and so on), an arithmetic operator swapped (``+``/``-``, ``*``/``/``, ``**`` to
``*``), the operands of a ``-`` or ``/`` swapped, a unary minus dropped, ``min``/``max``
exchanged, an augmented assignment's operator swapped (``-=`` to ``+=``), or a number
constant changed (``c`` to ``2 c``, ``0`` to ``1``). The mutant is
written into a private copy of the package and a targeted subset of the fast unit tests of
that module runs on it in pure-Python mode (``FAMSIM_NOJIT=1``: numba would recompile on
every change), with a timeout; the mutant is *killed* when a test fails (or errors, or
times out) and *survives* when all pass.

To keep the per-mutant cost at a second or two on a shared machine, the parent imports
numpy, scipy, pint and pytest once and forks a child per mutant, which imports famsim from
the mutated copy and runs ``pytest.main`` on the module's tests.

Usage::

    .venv/bin/python tools/mutate.py --list                  # the mutants, counted by module
    .venv/bin/python tools/mutate.py --sample 40 --seed 1     # at most 40 a module, drawn at random
    .venv/bin/python tools/mutate.py --module plant.py --only 12,57   # chosen mutants again
    .venv/bin/python tools/mutate.py --module control/base.py --replace "surface / gains[PHI]=>surface / (2.0 * gains[PHI])"

Results go to ``out/mutation/results.jsonl`` (one line a mutant) and a summary is printed.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import random
import shutil
import signal
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "src" / "famsim"

# the fast unit tests that exercise each module (pure-Python mode: seconds, not minutes)
_LAWS = [
    "tests/control/test_law_algebra.py",
    "tests/control/test_joint_algebra.py",
    "tests/control/test_laws.py::test_model_based_smc_gives_sd_equal_to_minus_r_of_s",
    "tests/control/test_laws.py::test_smic_gives_sd_equal_to_minus_r_of_s_with_a_spring_environment",
    "tests/control/test_laws.py::test_pi_control_of_a_first_order_plant_matches_the_analytic_closed_loop",
    "tests/control/test_laws.py::test_pid_derivative_is_the_filtered_derivative",
    "tests/control/test_laws.py::test_pid_integral_does_not_wind_up_while_saturated",
    "tests/control/test_laws.py::test_commands_stay_finite_and_within_saturation",
    "tests/control/test_laws.py::test_qsmc_and_pismc_push_the_error_back",
]
_PLANT = ["tests/test_affine_accuracy.py", "tests/test_plant.py", "tests/test_plant_dynamics.py"]
TESTS: dict[str, list[str]] = {
    "muscle/braid.py": ["tests/muscle/test_braid.py", "tests/muscle/test_limits.py", *_PLANT],
    "muscle/end_effects.py": ["tests/muscle/test_end_effects.py", "tests/muscle/test_end_volume.py"],
    "muscle/force.py": ["tests/test_geometry.py"],
    "muscle/friction.py": ["tests/muscle/test_friction.py", "tests/muscle/test_limits.py", *_PLANT],
    "muscle/mullins.py": ["tests/muscle/test_mullins.py"],
    "muscle/stiffness.py": ["tests/muscle/test_stiffness.py", "tests/test_plant_dynamics.py"],
    "fluid/pneumatic.py": ["tests/fluid/test_pneumatic.py", *_PLANT],
    "fluid/hydraulic.py": ["tests/fluid/test_hydraulic.py", *_PLANT],
    "plant.py": [*_PLANT, "tests/fluid/test_pneumatic.py", "tests/muscle/test_end_effects.py"],
    "integrate.py": ["tests/test_integrate.py", "tests/test_integrate_time.py"],
    "control/base.py": _LAWS,
    "control/smc.py": _LAWS,
    "control/pid.py": _LAWS,
    "control/impedance.py": _LAWS,
    "control/controller.py": _LAWS,
    "control/joint.py": ["tests/control/test_joint_algebra.py", "tests/control/test_joint.py"],
}

COMPARISON_FLIPS = {
    ast.Lt: ast.GtE,
    ast.LtE: ast.Gt,
    ast.Gt: ast.LtE,
    ast.GtE: ast.Lt,
    ast.Eq: ast.NotEq,
    ast.NotEq: ast.Eq,
}
COMPARISON_STRICTNESS = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt}
OPERATOR_SWAPS = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult, ast.Pow: ast.Mult}


@dataclass
class Mutant:
    module: str  # path under src/famsim
    index: int  # its number among the module's mutants (stable for a given source)
    line: int
    column: int  # character offset of the changed text in the file (tells apart twins on one line)
    kind: str
    before: str
    after: str
    status: str = ""  # killed | survived | timeout | error
    seconds: float = 0.0
    detail: str = ""


def _segment(source_lines: list[str], node: ast.AST) -> tuple[int, int]:
    """Character offsets of ``node`` in the source joined by newlines."""
    starts = [0]
    for line in source_lines:
        starts.append(starts[-1] + len(line))
    begin = starts[node.lineno - 1] + len(source_lines[node.lineno - 1].encode()[: node.col_offset].decode())
    end = starts[node.end_lineno - 1] + len(
        source_lines[node.end_lineno - 1].encode()[: node.end_col_offset].decode()
    )
    return begin, end


def _replacements(node: ast.AST) -> list[tuple[str, ast.AST]]:
    """``(kind, mutated node)`` pairs of the single-point changes of one node."""
    out: list[tuple[str, ast.AST]] = []
    if isinstance(node, ast.Compare) and len(node.ops) == 1:
        op = type(node.ops[0])
        if op in COMPARISON_FLIPS:
            out.append(
                ("comparison flip", ast.Compare(node.left, [COMPARISON_FLIPS[op]()], node.comparators))
            )
        if op in COMPARISON_STRICTNESS:
            out.append(
                (
                    "comparison strictness",
                    ast.Compare(node.left, [COMPARISON_STRICTNESS[op]()], node.comparators),
                )
            )
    elif isinstance(node, ast.BinOp):
        op = type(node.op)
        if op in OPERATOR_SWAPS:
            out.append(("operator swap", ast.BinOp(node.left, OPERATOR_SWAPS[op](), node.right)))
        if op in (ast.Sub, ast.Div):
            out.append(("operands swapped", ast.BinOp(node.right, node.op, node.left)))
    elif isinstance(node, ast.AugAssign) and type(node.op) in OPERATOR_SWAPS:
        out.append(("operator swap", ast.AugAssign(node.target, OPERATOR_SWAPS[type(node.op)](), node.value)))
    elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        out.append(("sign flip", node.operand))
    elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("min", "max"):
        other = "max" if node.func.id == "min" else "min"
        out.append(("min/max swap", ast.Call(ast.Name(other, ast.Load()), node.args, node.keywords)))
    elif (
        isinstance(node, ast.Constant)
        and isinstance(node.value, (int, float))
        and not isinstance(node.value, bool)
    ):
        value = node.value
        changed = 1 if value == 0 else value * 2
        out.append(("constant", ast.Constant(type(value)(changed))))
    return out


class _FunctionBodies(ast.NodeVisitor):
    """The nodes inside function bodies (not docstrings, annotations or decorators)."""

    def __init__(self) -> None:
        self.nodes: list[ast.AST] = []

    def visit_FunctionDef(self, node: ast.FunctionDef) -> None:  # noqa: N802 - ast's naming
        body = node.body
        if (
            body
            and isinstance(body[0], ast.Expr)
            and isinstance(getattr(body[0], "value", None), ast.Constant)
        ):
            body = body[1:]
        for statement in body:
            for inner in ast.walk(statement):
                if isinstance(inner, (ast.JoinedStr, ast.FormattedValue)):
                    continue
                self.nodes.append(inner)

    def visit_ClassDef(self, node: ast.ClassDef) -> None:  # noqa: N802
        self.generic_visit(node)


def _in_message(tree: ast.AST) -> set[int]:
    """ids of nodes inside f-strings and ``raise`` statements (error wording, not physics)."""
    skipped: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.JoinedStr, ast.Raise)):
            skipped.update(id(inner) for inner in ast.walk(node))
    return skipped


def mutants_of(module: str) -> list[Mutant]:
    path = PACKAGE / module
    source = path.read_text()
    tree = ast.parse(source)
    lines = source.splitlines(keepends=True)
    skipped = _in_message(tree)
    visitor = _FunctionBodies()
    visitor.visit(tree)
    found: list[Mutant] = []
    seen: set[tuple[int, int, str, str]] = set()
    for node in visitor.nodes:
        if id(node) in skipped or not hasattr(node, "lineno"):
            continue
        for kind, replacement in _replacements(node):
            begin, end = _segment(lines, node)
            before = source[begin:end]
            after = ast.unparse(replacement)
            if isinstance(replacement, ast.AugAssign):  # a statement: its own text, no parentheses
                pass
            elif isinstance(replacement, (ast.BinOp, ast.Compare)):
                after = f"({after})"
            key = (begin, end, kind, after)
            if key in seen:
                continue
            seen.add(key)
            mutated = source[:begin] + after + source[end:]
            try:
                ast.parse(mutated)
            except SyntaxError:
                continue
            found.append(Mutant(module, len(found), node.lineno, begin, kind, before, after))
            found[-1]._span = (begin, end)  # type: ignore[attr-defined]
    return found


def mutated_source(mutant: Mutant) -> str:
    source = (PACKAGE / mutant.module).read_text()
    begin, end = mutant._span  # type: ignore[attr-defined]
    return source[:begin] + mutant.after + source[end:]


def _run_child(copy: Path, mutant: Mutant, tests: list[str], log: Path) -> int:
    """In the forked child: import famsim from the mutated copy, run the tests, exit."""
    os.environ["FAMSIM_NOJIT"] = "1"
    sys.dont_write_bytecode = True
    sys.path.insert(0, str(copy.parent))
    for name in [n for n in sys.modules if n == "famsim" or n.startswith("famsim.")]:
        del sys.modules[name]
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    import pytest

    code = pytest.main(["-x", "-q", "-p", "no:cacheprovider", "-p", "no:randomly", *tests])
    return int(code)


def run_mutant(copy: Path, mutant: Mutant, timeout: float) -> None:
    target = copy / mutant.module
    original = target.read_text()
    target.write_text(mutated_source(mutant))
    tests = [t for t in TESTS[mutant.module] if (ROOT / t.split("::")[0]).exists()]
    log = copy.parent / "child.log"
    started = time.monotonic()
    pid = os.fork()
    if pid == 0:  # the child
        try:
            os.chdir(ROOT)
            code = _run_child(copy, mutant, tests, log)
        except BaseException:  # noqa: BLE001 - anything the mutant breaks is a kill
            code = 99
        os._exit(code)
    status = None
    while time.monotonic() - started < timeout:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        time.sleep(0.05)
    else:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    target.write_text(original)
    mutant.seconds = round(time.monotonic() - started, 2)
    if status is None:
        mutant.status = "timeout"
        return
    code = os.waitstatus_to_exitcode(status)
    mutant.status = "survived" if code == 0 else "killed"
    if code not in (0, 1):
        mutant.status = "killed"
        mutant.detail = f"exit {code}"
    if mutant.status == "killed":
        text = log.read_text(errors="replace").splitlines()
        failed = [line for line in text if line.startswith(("FAILED", "ERROR"))]
        mutant.detail = (failed[0] if failed else (text[-1] if text else mutant.detail))[:200]


def summarize(journals: list[Path]) -> int:
    """A table by module of the mutants run (each counted once: its latest result) and the survivors."""
    latest: dict[tuple, dict] = {}
    for journal in journals:
        for line in journal.read_text().splitlines():
            record = json.loads(line)
            if record["kind"] == "baseline":
                continue
            if record.get("column") is None and record["index"] >= 0:  # a journal from before the column
                record["column"] = mutants_of(record["module"])[record["index"]].column
            key = (
                record["module"],
                record["line"],
                record.get("column"),
                record["kind"],
                record["before"],
                record["after"],
            )
            latest[key] = record
    modules: dict[str, dict[str, int]] = {}
    for record in latest.values():
        counts = modules.setdefault(record["module"], {})
        counts[record["status"]] = counts.get(record["status"], 0) + 1
    print("| module | mutants in the file | run | killed | survived |")
    print("| --- | --- | --- | --- | --- |")
    total = {"run": 0, "killed": 0, "survived": 0, "all": 0}
    for module in TESTS:
        if module not in modules:
            continue
        counts = modules[module]
        run = sum(counts.values())
        killed = counts.get("killed", 0) + counts.get("timeout", 0)
        everything = len(mutants_of(module))
        print(f"| {module} | {everything} | {run} | {killed} | {counts.get('survived', 0)} |")
        for name, value in (("run", run), ("killed", killed), ("survived", counts.get("survived", 0))):
            total[name] += value
        total["all"] += everything
    print(f"| all | {total['all']} | {total['run']} | {total['killed']} | {total['survived']} |")
    print(f"score {total['killed']}/{total['run']} = {total['killed'] / max(total['run'], 1):.1%}")
    for record in sorted(latest.values(), key=lambda r: (r["module"], r["line"])):
        if record["status"] == "survived":
            print(
                f"survived {record['module']}:{record['line']} {record['kind']}: {record['before']!r} -> {record['after']!r}"
            )
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--module", action="append", help="a module under src/famsim (repeatable)")
    parser.add_argument("--sample", type=int, default=0, help="at most this many mutants a module (0: all)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the sample")
    parser.add_argument("--only", help="comma-separated mutant numbers (with one --module)")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds a mutant's tests may take")
    parser.add_argument("--list", action="store_true", help="count the mutants and stop")
    parser.add_argument(
        "--replace",
        action="append",
        metavar="OLD=>NEW",
        help="a hand-written mutant of the one --module: its first OLD replaced by NEW (repeatable)",
    )
    parser.add_argument(
        "--baseline",
        action="store_true",
        help="run each module's tests on the unchanged copy (all must pass)",
    )
    parser.add_argument("--out", default=str(ROOT / "out" / "mutation" / "results.jsonl"))
    parser.add_argument(
        "--summary",
        nargs="+",
        metavar="JSONL",
        help="merge journals (the latest result of a mutant wins) and report",
    )
    args = parser.parse_args(argv)
    if args.summary:
        return summarize([Path(name) for name in args.summary])
    modules = args.module or list(TESTS)
    plan: list[Mutant] = []
    for module in modules:
        if module not in TESTS:
            parser.error(f"unknown module {module!r}; choose from {', '.join(TESTS)}")
        found = mutants_of(module)
        if args.baseline:
            found = [Mutant(module, -1, 0, 0, "baseline", "", "")]
            found[0]._span = (0, 0)  # type: ignore[attr-defined]
        elif args.replace:
            source = (PACKAGE / module).read_text()
            found = []
            for number, pair in enumerate(args.replace):
                old, new = pair.split("=>")
                begin = source.index(old)
                found.append(
                    Mutant(module, -2 - number, source.count("\n", 0, begin) + 1, begin, "by hand", old, new)
                )
                found[-1]._span = (begin, begin + len(old))  # type: ignore[attr-defined]
        elif args.only:
            wanted = {int(i) for i in args.only.split(",")}
            found = [m for m in found if m.index in wanted]
        elif args.sample and len(found) > args.sample:
            found = sorted(
                random.Random(f"{args.seed}:{module}").sample(found, args.sample), key=lambda m: m.index
            )
        print(f"{module}: {len(mutants_of(module))} mutants, {len(found)} to run", flush=True)
        plan.extend(found)
    if args.list:
        return 0
    # preload what every child needs, so that each fork starts warm
    import numpy  # noqa: F401
    import pint  # noqa: F401
    import pytest  # noqa: F401
    import scipy.integrate  # noqa: F401
    import scipy.optimize  # noqa: F401

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    # a terminated run still removes its copy (the finally below)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    workspace = Path(tempfile.mkdtemp(prefix="famsim-mutants-"))
    copy = workspace / "famsim"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    counts: dict[str, int] = {}
    try:
        with out.open("a") as journal:
            for number, mutant in enumerate(plan, 1):
                run_mutant(copy, mutant, args.timeout)
                counts[mutant.status] = counts.get(mutant.status, 0) + 1
                record = {k: v for k, v in asdict(mutant).items()}
                journal.write(json.dumps(record) + "\n")
                journal.flush()
                mark = "SURVIVED " if mutant.status == "survived" else ""
                print(
                    f"[{number}/{len(plan)}] {mark}{mutant.status} {mutant.module}:{mutant.line} #{mutant.index} "
                    f"{mutant.kind}: {mutant.before!r} -> {mutant.after!r} ({mutant.seconds:.1f} s)",
                    flush=True,
                )
    finally:
        shutil.rmtree(workspace, ignore_errors=True)
    detected = counts.get("killed", 0) + counts.get("timeout", 0)
    total = sum(counts.values())
    print(f"{total} mutants: {counts}; score {detected}/{total} = {detected / max(total, 1):.1%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
