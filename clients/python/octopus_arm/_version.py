"""The client's version, written here only: ``pyproject.toml`` reads it, ``octopus_arm`` and
the client's ``hello`` name use it."""

__version__ = "0.1.0"
