"""qsmc: a MuJoCo test bench for fault-tolerant quadrotor control (docs/api.md)."""


def version() -> str:
    """The installed qsmc version (package metadata); light: the CLI's --version and exports use it."""
    from importlib.metadata import PackageNotFoundError, version as _version

    try:
        return _version("qsmc")
    except PackageNotFoundError:
        return "unknown (not installed)"
