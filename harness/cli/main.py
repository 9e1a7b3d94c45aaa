"""The ``craneval`` command line. User errors print one line and exit 2; exit 1 means "regression"."""
from __future__ import annotations

import argparse
import sys

from harness.cli.bench import add_parser as add_bench_parser
from harness.cli.evaluate import add_parser as add_evaluate_parser
from harness.cli.gate import add_parsers as add_gate_parsers
from harness.cli.help import document
from harness.cli.loop import add_parser as add_loop_parser
from harness.cli.map import add_parser as add_map_parser
from harness.cli.paper import add_parser as add_paper_parser
from harness.cli.render import add_parsers as add_render_parsers
from harness.cli.sweep import add_parsers as add_sweep_parsers
from harness.experiment.trust import trust_policy
from scenes.errors import HarnessError


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="craneval", description="Validation harness for crane vision.",
                                epilog="craneval COMMAND --help describes each command and its exit codes.")
    p.add_argument("--version", action="version", version=f"craneval {_version()}")
    sub = p.add_subparsers(dest="command", required=True)

    for add in (add_render_parsers, add_bench_parser, add_sweep_parsers, add_paper_parser, add_evaluate_parser,
                add_gate_parsers, add_loop_parser, add_map_parser):
        add(sub)
    document(sub)
    return p


def _version() -> str:
    from harness.provenance import software_versions
    return software_versions()["craneval"] or "(not installed: no package metadata)"


def _trusted_by_command_line(args) -> list[str]:
    """``--allow-module`` patterns, plus the modules the command line names itself (``--module``)."""
    from harness.experiment.trust import module_of
    named = [module_of(m.partition("=")[2]) for m in getattr(args, "module", None) or []]
    return list(getattr(args, "allow_module", None) or []) + [m for m in named if m]


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with trust_policy(_trusted_by_command_line(args)):
            return int(args.func(args) or 0)
    except HarnessError as exc:
        print(f"craneval {args.command}: error: {exc}", file=sys.stderr)
        return int(getattr(exc, "exit_code", 2))  # 2: usage; 3: infrastructure lost (InfrastructureError)
    except KeyboardInterrupt:
        print("craneval: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `craneval results DIR | head`: the reader left, not an error
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
