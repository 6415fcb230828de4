"""The CLI package: an explicit command list, no import cycle, one plumbing for both CLIs."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import orthosis.cli
from orthosis.cli.app import CommandLine

CLI_DIR = Path(orthosis.cli.__file__).parent


def _top_level_imports(path: Path) -> set[str]:
    """Modules imported at a module's top level (not inside functions)."""
    names: set[str] = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return names


def test_commands_are_the_explicit_list_one_module_each() -> None:
    assert [c.name for c in orthosis.cli.COMMANDS] == ["simulate", "estimate", "calibrate", "node"]
    for command in orthosis.cli.COMMANDS:
        module = sys.modules[f"orthosis.cli.{command.name}"]
        assert module.COMMAND is command


def test_no_command_module_imports_the_package_or_another_command() -> None:
    """The commands import only the plumbing (orthosis.cli.app): no cycle with the package."""
    modules = sorted(p for p in CLI_DIR.glob("*.py") if p.name != "__init__.py")
    assert {p.stem for p in modules} >= {"app", "simulate", "estimate", "calibrate", "node"}
    for path in modules:
        cli_imports = {m for m in _top_level_imports(path) if m.startswith("orthosis.cli")}
        assert cli_imports <= {"orthosis.cli.app"} | {
            f"orthosis.cli.app.{n}" for n in dir(orthosis.cli.app)
        }, (path.name, cli_imports)
    app = _top_level_imports(CLI_DIR / "app.py")
    assert not any(m.startswith("orthosis.cli") for m in app)


def test_each_command_module_imports_alone_in_a_fresh_interpreter() -> None:
    for name in ("app", "simulate", "estimate", "calibrate", "node"):
        proc = subprocess.run(
            [sys.executable, "-c", f"import orthosis.cli.{name}"],
            capture_output=True,
            text=True,
            check=False,
            timeout=60,
        )
        assert proc.returncode == 0, proc.stderr


def test_hil_uses_the_same_plumbing() -> None:
    import hil.__main__ as hil_cli

    assert isinstance(hil_cli.CLI, CommandLine) and isinstance(orthosis.cli.CLI, CommandLine)
    assert [c.name for c in hil_cli.CLI.commands] == ["run", "replay"]
    # No parser or error handling of its own: the module only describes its commands.
    source = Path(hil_cli.__file__).read_text()
    assert "ArgumentParser(" not in source and "add_subparsers" not in source
    assert "basicConfig" not in source


def test_old_node_cli_import_path_still_works() -> None:
    import orthosis.cli.node
    import orthosis.node_cli

    assert orthosis.node_cli.COMMAND is orthosis.cli.node.COMMAND
    assert orthosis.node_cli.register_node_command() is orthosis.cli.node.COMMAND
    assert [c.name for c in orthosis.cli.COMMANDS] == ["simulate", "estimate", "calibrate", "node"]
