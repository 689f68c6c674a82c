"""The foundation every layer may import: the configuration framework and the error types.

It imports nothing else of slipwalk. Above it, :mod:`slipwalk.estimation` and
:mod:`slipwalk.sim` (which know nothing of each other), then :mod:`slipwalk.controller`
(which may use the estimation), then the application (the rest of :mod:`slipwalk`); the
contract in ``pyproject.toml`` (``[tool.importlinter]``, checked by ``make lint``) keeps
every import pointing down.
"""
