"""What :func:`marths.testing.check_block` finds: one :class:`Check` per property, in a :class:`CheckReport`."""

from __future__ import annotations

from dataclasses import dataclass, field


class CheckFailure(AssertionError):
    """One check found the block wrong; the message is one line saying what and where."""


class BlockCheckError(AssertionError):
    """:func:`marths.testing.check_block` found the block wrong; the message lists every failed check, one a line.
    ``report`` is the whole :class:`CheckReport`."""

    def __init__(self, report: "CheckReport"):
        super().__init__(report.failure_text())
        self.report = report


@dataclass
class Check:
    """One property of the block: its ``name`` (``"contract"``, ``"declarations"``, ``"in place"``, ``"reset"``,
    ``"non-finite input"``, ``"capabilities"``, ``"lti"``, ``"run"``), whether it holds (``ok``; None: not checked)
    and what was found (``message``: one line)."""

    name: str
    ok: bool | None
    message: str = ""

    def line(self) -> str:
        mark = {True: "ok", False: "FAILED", None: "not checked"}[self.ok]
        return f"{self.name}: {mark}" + (f" ({self.message})" if self.message else "")


@dataclass
class CheckReport:
    """The result of :func:`marths.testing.check_block`.

    ``kind`` and ``name`` say what was checked (a registered name, or the block's class); ``block`` is the block
    itself (None when it could not be built), ``capabilities`` the optional protocols of :mod:`marths.blocks` it
    has (``"Linear"``, ``"Named"``, ...), ``checks`` one :class:`Check` per property, ``blocks`` the assembled test
    it was checked and run in (a :class:`marths.Blocks`; None for an integrator or a block not built) and
    ``result`` the :class:`marths.RunResult` of its one-second run (None for an integrator or with ``run=False``).
    ``str(report)`` is one line per check.
    """

    kind: str
    name: str
    block: object = None
    capabilities: tuple = ()
    checks: list = field(default_factory=list)
    blocks: object = None
    result: object = None

    @property
    def ok(self) -> bool:
        """True when no check failed."""
        return not self.failures

    @property
    def failures(self) -> list:
        """The checks that failed."""
        return [c for c in self.checks if c.ok is False]

    def check(self, name: str) -> Check:
        """The check called ``name``."""
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(f"no check named {name!r} (checks: {', '.join(c.name for c in self.checks)})")

    def failure_text(self) -> str:
        head = f"the {self.kind} '{self.name}' fails {len(self.failures)} check(s) of marths.testing.check_block:"
        return "\n".join([head] + [f"  {c.name}: {c.message}" for c in self.failures])

    def __str__(self) -> str:
        caps = ", ".join(self.capabilities) or "none"
        what = "not built" if self.block is None else f"{type(self.block).__name__}; optional capabilities: {caps}"
        lines = [f"{self.kind} '{self.name}' ({what})"]
        return "\n".join(lines + [f"  {c.line()}" for c in self.checks])
