"""The one error type the CLI turns into ``apogee: error: <message>`` and exit 1."""


class CliError(Exception):
    """A run-time failure with a message meant for the user (what, where, what is allowed)."""


def not_built(command: str, issue: int) -> CliError:
    return CliError(f"'apogee {command}' is not built yet (issue {issue})")
