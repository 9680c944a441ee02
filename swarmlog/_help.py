"""`--help` as a well-kept CLI shows it, on the typer this project installs.

Typer 0.29's rich help prints a type column for every parameter, flags included (`--force
<bool>`, `--help <bool>`), Python types as metavars (`<list[str]>`), and required arguments
in braces (`{recording}`). swarmlog names a metavar for every option that takes a value; these
three small overrides drop the type of a flag, let an argument's name stand for its type, and
write arguments in capitals (`RECORDING`, `[SCENARIO]`, `RUNS...`). Each is applied only where
the attribute it overrides exists, so an older typer keeps its own (classic) help.
"""

from __future__ import annotations

import typer.core as core


def _option_type(self, ctx):
    if getattr(self, "is_flag", False) or getattr(self, "count", False):
        return None  # a flag takes no value
    return _ORIGINAL_OPTION(self, ctx)


def _argument_type(self, ctx):
    return None  # the name column shows the metavar


def _usage_name(self) -> str:
    name = (self.metavar or self.name or "").upper()
    if self.nargs != 1:
        name += "..."
    return name if self.required else f"[{name}]"


_ORIGINAL_OPTION = getattr(core.TyperOption, "display_type_rich", None)


def install() -> None:
    if _ORIGINAL_OPTION is not None:
        core.TyperOption.display_type_rich = _option_type
    if hasattr(core.TyperArgument, "display_type_rich"):
        core.TyperArgument.display_type_rich = _argument_type
    if hasattr(core.TyperArgument, "_usage_display_name"):
        core.TyperArgument._usage_display_name = _usage_name
