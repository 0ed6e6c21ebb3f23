"""The fixed-step loop written out for one run: Python source made from the run's instances.

:class:`~wmr_cosim.engine.algorithms.FixedStep` would otherwise, at every macro step, unpack
each instance's :class:`~wmr_cosim.engine.instance.HotCalls`, walk its input copies and test
which of its calls it needs. With native FMUs, whose calls cost about a microsecond, that
bookkeeping was a quarter of Fig. 4's stepping loop (docs/performance.md, sections 11 and
12). Here the loop is written once per run as Python source, the way :mod:`dataclasses` and
:func:`collections.namedtuple` write their methods: one block per instance, its slots and
counts as integer literals, its calls and buffers as closure cells, the rows recorded inside
the loop. What a block does is what :func:`~wmr_cosim.engine.algorithms.advance` does (the
same calls in the same order, the same NaN check, the same handling of statuses), and
``tests/test_unrolled.py`` checks the two bit-identical on single- and multi-rate systems,
Gauss-Seidel and Jacobi.

The source holds only integers and names made here (never an instance or variable name from
a scenario or an FMU), so no input can inject code; :attr:`Steps.source` keeps it for a reader.
"""

from __future__ import annotations

import ctypes
import functools
from collections.abc import Callable, Sequence
from types import CodeType
from typing import Any, NamedTuple

import numpy as np

from wmr_cosim.engine import interrupts
from wmr_cosim.engine.instance import DISCARD, HotCalls, Instance
from wmr_cosim.engine.results import Recorder

__all__ = ["Steps"]

_SET, _STEP, _GET = "fmi2SetReal", "fmi2DoStep", "fmi2GetReal"
CHUNK = 32  # instances written into one function; a larger system gets a function per chunk


class Steps:
    """The macro steps of one fixed-step run, as a function written for its instances.

    The function also records the rows (as :meth:`RunContext.record
    <wmr_cosim.engine.algorithms.RunContext.record>` does), so that the master's own loop
    runs once per span of steps rather than once per row.

    Args:
        hots: the instances' hot calls in execution order (an instance with a step multiple
            above 1 reading every output at each of its points).
        multiples: each instance's step multiple.
        jacobi: Jacobi (every due input set from the values of ``t_n`` first) instead of
            Gauss-Seidel.
        start_time: t0 [s].
        base_step: the base step [s]; macro step ``n`` starts at ``t0 + n * base_step``.
        state: the master's value array (slot 0 time, then the values read).
        state_c: the same memory as a ctypes array.
        recorder: the rows recorded.
        record_slots: the slots of the recorded columns.
        contiguous: they are the first slots in order (a row is one memmove).
        record_every: the base steps between two rows.
    """

    def __init__(
        self,
        hots: Sequence[HotCalls],
        multiples: Sequence[int],
        jacobi: bool,
        *,
        start_time: float,
        base_step: float,
        state: np.ndarray,
        state_c: Any,
        recorder: Recorder,
        record_slots: np.ndarray,
        contiguous: bool,
        record_every: int,
    ):
        #: the instances that asked to end the run during the last macro step run
        self.ended: list[Instance] = []
        self.recorder = recorder
        slots = record_slots
        namespace: dict[str, Any] = {
            "t0": float(start_time),
            "h": float(base_step),
            "S": state_c,
            "E": self.ended,
            "P": interrupts.PENDING,
            "R": recorder,
            "take": state.take,
            "slots": slots,
            "mm": ctypes.memmove,
            "sa": state.ctypes.data,
            "nb": 8 * len(slots),
        }
        pairs = list(zip(hots, multiples, strict=True))
        chunks: list[_Chunk] = []  # large systems: functions of CHUNK instances each
        if len(pairs) <= CHUNK:
            blocks = [_Block(i, hot, int(m), namespace, self.ended) for i, (hot, m) in
                      enumerate(pairs)]  # fmt: skip
            plain, full = _body(blocks, jacobi, False), _body(blocks, jacobi, True)
        else:
            plain, full, chunks = _chunks(pairs, jacobi, namespace, self.ended)
        every = int(record_every)
        if contiguous:  # the recorded columns are the first slots in order: one memmove
            head = ["rows = R.rows", "base = rows.ctypes.data", "stride = rows.strides[0]"]
            row = ["mm(base + count * stride, sa, nb)"]
        else:
            head = ["rows = R.rows"]
            row = ['take(slots, out=rows[count], mode="clip")']
        loop = ["for n in range(n0, n_end):", "    t = t0 + n * h"]
        loop += ["    if n + 1 != next_record:"]
        loop += _indent(plain, 8)
        loop += ["        if E or P:", "            return n + 1, next_record", "    else:"]
        loop += _indent(full, 8)
        # an FMU's request to end the run: the master decides about this row
        loop += ["        if E:", "            return n + 1, next_record"]
        loop += ["        S[0] = t0 + (n + 1) * h"]
        loop += _indent(row + ["count += 1"], 8)
        loop += [f"        next_record = n + 1 + {every}"]
        loop += ["        if next_record > stop:", "            next_record = stop"]
        loop += ["        if count == cap or P:", "            return n + 1, next_record"]
        loop += ["return n_end, next_record"]
        lines = ["def steps(n0, n_end, next_record, stop):"]
        lines += _indent(head + ["count = R.count", "cap = len(rows)", "try:"], 4)
        # the rows recorded stay counted when a step raises (a failed run keeps them)
        lines += _indent(loop, 8) + ["    finally:", "        R.count = count"]
        # The objects are the arguments of an enclosing function, so the loop reads them as
        # closure cells (as fast as locals) rather than as globals.
        source = [f"def make({', '.join(namespace)}):"] + _indent(lines, 4)
        source.append("    return steps")
        #: the function's source (for a reader, and for the tests)
        self.source = "".join(chunk.source for chunk in chunks) + "\n".join(source) + "\n"
        scope: dict[str, Any] = {}
        exec(_compiled(self.source), scope)
        for k, chunk in enumerate(chunks):
            made = scope[f"make_{k}"](*chunk.objects.values())
            for name, fn in zip(chunk.functions, made, strict=True):
                namespace[name] = fn
        # positional: matching thousands of keywords to parameters is quadratic in their number
        self._steps: Callable[[int, int, int, int], tuple[int, int]] = scope["make"](
            *namespace.values()
        )

    def run(self, n0: int, n_end: int, next_record: int, stop: int) -> tuple[int, int]:
        """Run macro steps ``n0 ... n_end - 1``, recording a row after each step that ends at
        ``next_record`` (then every ``record_every`` steps, and at ``stop``).

        Args:
            n0: the first macro step.
            n_end: one past the last.
            next_record: the step count after which the next row is recorded.
            stop: the step count at which the run ends (a row is recorded there).

        Returns:
            One past the last step completed and the next ``next_record``. The first is
            ``n_end``, or earlier when an FMU asked to end the run in that step (:attr:`ended`
            holds it; the others completed the step; its row, if due, is not recorded), when a
            signal is pending (:data:`~wmr_cosim.engine.interrupts.PENDING`) or when the
            recorder is full (the next call grows it). A status above warning, a discarded step
            and a non-finite input raise as in :func:`~wmr_cosim.engine.algorithms.advance`.
        """
        if self.ended:
            self.ended.clear()
        if self.recorder.count >= len(self.recorder.rows):
            self.recorder.grow()
        return self._steps(n0, n_end, next_record, stop)


class _Chunk(NamedTuple):
    """The functions of CHUNK instances: their maker's source, its arguments, their names."""

    source: str
    objects: dict[str, Any]
    functions: list[str]


def _chunks(
    pairs: list[tuple[HotCalls, int]],
    jacobi: bool,
    namespace: dict[str, Any],
    ended: list[Instance],
) -> tuple[list[str], list[str], list[_Chunk]]:
    """A system of more than :data:`CHUNK` instances: each run of CHUNK instances gets
    functions of its own (Gauss-Seidel: the plain and the full step; Jacobi: the inputs,
    and the plain and the full steps and reads), which the loop calls in order. CPython
    compiles one function with tens of thousands of closure cells in time that grows
    faster than their number; in chunks it grows with it.

    Returns:
        The loop's lines of a plain and of a full step, and the chunks (``make_K`` in their
        sources); ``namespace`` gets a placeholder for each function, set once it is made.
    """
    plain: list[str] = []
    full: list[str] = []
    inputs: list[str] = []
    calls = {"inputs": inputs, "plain": plain, "full": full}  # the loop's calls, by piece
    chunks = []
    for k, first in enumerate(range(0, len(pairs), CHUNK)):
        local: dict[str, Any] = {"S": namespace["S"]}
        blocks = [_Block(i, hot, int(m), local, ended) for i, (hot, m) in
                  enumerate(pairs[first : first + CHUNK], start=first)]  # fmt: skip
        if jacobi:
            pieces = {
                "inputs": _inputs(blocks),
                "plain": _steps_and_reads(blocks, full=False),
                "full": _steps_and_reads(blocks, full=True),
            }
        else:
            pieces = {"plain": _body(blocks, False, False), "full": _body(blocks, False, True)}
        names = []
        source = [f"def make_{k}({', '.join(local)}):"]
        for piece, lines in pieces.items():
            if not lines:
                continue
            name = f"{piece}_{k}"
            names.append(name)
            namespace[name] = None
            source += [f"    def {name}(n, t):"] + _indent(lines, 8)
            calls[piece].append(f"{name}(n, t)")
        source.append(f"    return {', '.join(names)}," if names else "    return ()")
        chunks.append(_Chunk("\n".join(source) + "\n", local, names))
    return inputs + plain, inputs + full, chunks


@functools.lru_cache(maxsize=32)
def _compiled(source: str) -> CodeType:
    """The code of ``source`` (kept: the runs of a sweep or a benchmark write the same)."""
    return compile(source, "<wmr_cosim fixed-step loop>", "exec")


def _indent(lines: list[str], spaces: int) -> list[str]:
    pad = " " * spaces
    return [pad + line for line in lines]


def _body(blocks: list[_Block], jacobi: bool, full: bool) -> list[str]:
    """One macro step from ``t``: the blocks in order (Jacobi: every due input first)."""
    if jacobi:
        return _inputs(blocks) + _steps_and_reads(blocks, full)
    lines: list[str] = []
    for block in blocks:
        lines += block.due(block.inputs() + block.step() + block.outputs(full))
    return lines


def _inputs(blocks: list[_Block]) -> list[str]:
    """Jacobi's first half: each due block sets its inputs."""
    return [line for block in blocks for line in block.due(block.inputs())]


def _steps_and_reads(blocks: list[_Block], full: bool) -> list[str]:
    """Jacobi's second half: each due block steps and reads."""
    return [line for block in blocks for line in block.due(block.step() + block.outputs(full))]


class _Block:
    """The source of one instance's set/step/get, its objects bound in ``namespace``."""

    def __init__(
        self, i: int, hot: HotCalls, multiple: int, namespace: dict[str, Any], ended: list
    ):
        self.i, self.hot, self.multiple = i, hot, multiple
        inst = hot.instance
        # Names are the index and a fixed prefix only (nothing from a scenario or an FMU).
        bind = {
            "c": hot.component,
            "sr": hot.set_real,
            "ivr": hot.in_vr,
            "ib": hot.in_buf,
            "ds": hot.do_step,
            "hh": float(hot.step_size),
            "gr": hot.get_real,
            "ovr": hot.out_vr,
            "ob": hot.out_buf,
            "cvr": hot.conn_vr,
            "fin": inst.check_finite,
            "chk": inst.check,
            "sgi": inst.set_generic_inputs,
            "rgo": inst.read_generic_outputs,
            "end": _step_status(inst, ended),
        }
        for key, value in bind.items():
            namespace[self.name(key)] = value
        for j, (_, source) in enumerate(hot.in_sources):
            namespace[self.name(f"src{j}_")] = source

    def name(self, key: str) -> str:
        return f"{key}{self.i}"

    def due(self, lines: list[str]) -> list[str]:
        """``lines`` under the test of this instance's communication points."""
        if self.multiple == 1 or not lines:
            return lines
        return [f"if not n % {self.multiple}:"] + _indent(lines, 4)

    def inputs(self) -> list[str]:
        hot, n = self.hot, self.name
        lines = []
        if hot.n_in:
            values = []
            for j, k in hot.in_copies:
                v = f"v{self.i}_{int(j)}"
                lines.append(f"{n('ib')}[{int(j)}] = {v} = S[{int(k)}]")
                values.append(v)
            for s, (j, _) in enumerate(hot.in_sources):
                v = f"v{self.i}_{int(j)}"
                lines.append(f"{n('ib')}[{int(j)}] = {v} = {n(f'src{s}_')}(t)")
                values.append(v)
            if values:
                # the sum is finite when every value is (an overflow only costs the full check,
                # which then finds nothing); x - x is 0.0 for finite x and NaN otherwise
                lines.append(f"x = {' + '.join(values)}")
                lines += ["if x - x:", f"    {n('fin')}(t)"]
            lines.append(f"st = {n('sr')}({n('c')}, {n('ivr')}, {int(hot.n_in)}, {n('ib')})")
            lines += ["if st:", f"    {n('chk')}(st, {_SET!r}, t)"]
        if hot.generic_in:
            lines.append(f"{n('sgi')}(t)")
        return lines

    def step(self) -> list[str]:
        n = self.name
        return [
            f"st = {n('ds')}({n('c')}, t, {n('hh')}, 1)",
            "if st:",
            f"    {n('end')}(st, t)",
        ]

    def outputs(self, full: bool) -> list[str]:
        hot, n = self.hot, self.name
        vr, count = (n("ovr"), hot.n_out) if full else (n("cvr"), hot.n_conn)
        lines = []
        if count:
            lines.append(f"st = {n('gr')}({n('c')}, {vr}, {int(count)}, {n('ob')})")
            lines += ["if st:", f"    {n('chk')}(st, {_GET!r}, t)"]
        if hot.generic_out:
            lines.append(f"{n('rgo')}(t)")
        return lines


def _step_status(inst: Instance, ended: list[Instance]) -> Callable[[int, float], None]:
    """What a non-OK status of ``fmi2DoStep`` does: a warning is counted, an FMU's request to
    end the run is noted in ``ended`` (the others complete the step), anything else raises."""

    def status(code: int, t: float) -> None:
        if code == DISCARD and inst.accept_termination(t):
            ended.append(inst)
            return
        inst.check(code, _STEP, t)

    return status
