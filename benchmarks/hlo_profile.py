"""Where the work of the tuning loss goes: kernels, operations and bytes per loop body.

Compiles the forward and the value-and-gradient of the front-axle tuning loss (the thesis
FLC, every group free; 16 roads × 3 s, as ``benchmarks/gradient.py``), then reads XLA's
optimised HLO: for each ``while`` body (the time steps: forward, the gradient's forward and
its backward) it counts the kernels one iteration launches (fusions, copies, ...) and the
elementwise operations they execute (ops × elements, from the fused computations) and the
bytes they move (operands read and outputs written, :meth:`Hlo.traffic`), and attributes
all three to the source line of each fusion's root (``metadata`` stack frames), so
"the backward spends 8 k operations in the fuzzy inference" is a measurement, not a guess
(docs/PERFORMANCE.md, run 6).

    python benchmarks/hlo_profile.py [--roads 16] [--duration 3] [--top 12] [--split]
           [--checkpoint step|adjoint|none] [--store-stages] [--cpu-threads N] [--ops]
           [--multi-output]
"""

from __future__ import annotations

import argparse
import collections
import re
import sys
import time

from _common import setup  # noqa: I001

OPTS = setup(sys.argv[1:])

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

# Shapes and ops that move or view data without arithmetic.
_FREE = {
    "parameter",
    "constant",
    "bitcast",
    "broadcast",
    "slice",
    "tuple",
    "get-tuple-element",
    "reshape",
    "iota",
    "dynamic-slice",
    "dynamic-update-slice",
    "concatenate",
    "copy",
    "transpose",
    "pad",
    "convert",
    "reverse",
    "while",  # its body is counted as a loop body of its own
}
#: One HLO instruction: its shape (group 1; a tuple with spaces for a while loop or a
#: multi-output fusion) and its opcode (group 2).
INSTRUCTION = re.compile(r"\s*(?:ROOT )?%?[\w.\-]+ = (.*?) ([a-z][\w\-]*)\(")
_KERNELS = ("fusion", "copy", "concatenate", "dot", "reduce", "custom-call", "sort")
#: One instruction's name (group 1), shape (2), opcode (3) and operand list (4).
_OPERANDS = re.compile(r"\s*(?:ROOT )?%?([\w.\-]+) = (.*?) ([a-z][\w\-]*)\(([^)]*)\)")
_ITEM_BYTES = {"pred": 1, "s8": 1, "u8": 1, "f16": 2, "bf16": 2, "s16": 2, "u16": 2, "f64": 8}
_ITEM_BYTES |= {"s64": 8, "u64": 8, "c64": 8, "c128": 16}


def _elements(shape: str) -> int:
    match = re.match(r"\w+\[([\d,]*)\]", shape)
    n = 1
    for d in filter(None, (match.group(1) if match else "").split(",")):
        n *= int(d)
    return n


def _bytes(shape: str) -> int:
    """Bytes of a shape (a tuple's elements summed)."""
    total = 0
    for m in re.finditer(r"\b([a-z]+\d*)\[([\d,]*)\]", shape):
        n = 1
        for d in filter(None, m.group(2).split(",")):
            n *= int(d)
        total += n * _ITEM_BYTES.get(m.group(1), 4)
    return total


class Hlo:
    """The computations, stack frames and while bodies of one optimised HLO module text."""

    def __init__(self, text: str):
        self.comps: dict[str, list[str]] = {}
        self._parsed: dict[str, dict] = {}
        files, funcs, self.locs, self.frames = {}, {}, {}, {}
        section, current = None, None
        for line in text.splitlines():
            if line in ("FileNames", "FunctionNames", "FileLocations", "StackFrames"):
                section = line
                continue
            if section:
                m = re.match(r"(\d+) (.*)", line)
                if not m:
                    section = None
                elif section == "FileNames":
                    files[int(m.group(1))] = m.group(2).strip('"').split("/")[-1]
                elif section == "FunctionNames":
                    funcs[int(m.group(1))] = m.group(2).strip('"')
                elif section == "FileLocations":
                    f = re.search(r"file_name_id=(\d+) function_name_id=(\d+) line=(\d+)", line)
                    self.locs[int(m.group(1))] = (
                        f"{files[int(f.group(1))]}:{f.group(3)}",
                        funcs[int(f.group(2))].split("<locals>.")[-1],
                    )
                else:
                    f = re.search(r"file_location_id=(\d+)", line)
                    self.frames[int(m.group(1))] = int(f.group(1))
                if section:
                    continue
            if not line.startswith(" "):
                m = re.match(r"^(ENTRY )?%?([\w.\-]+) .*\{$", line)
                if m:
                    current = m.group(2)
                    self.comps[current] = []
                    continue
            if current is not None and line.startswith("  "):
                self.comps[current].append(line)
        self.bodies = sorted(
            {
                m.group(1)
                for lines in self.comps.values()
                for line in lines
                if (m := re.search(r"while\(.*body=%?([\w.\-]+)", line))
            },
            key=lambda b: -len(self.comps[b]),
        )

    def work(self, comp: str, by_op: collections.Counter | None = None) -> int:
        """Elementwise operations of one execution of ``comp`` (fusions opened), also
        added to ``by_op`` per opcode when given."""
        total = 0
        for line in self.comps.get(comp, []):
            m = INSTRUCTION.match(line)
            if not m or m.group(2) in _FREE:
                continue
            if m.group(2) == "fusion":
                total += self.work(re.search(r"calls=%?([\w.\-]+)", line).group(1), by_op)
            else:
                total += _elements(m.group(1))
                if by_op is not None:
                    by_op[m.group(2)] += _elements(m.group(1))
        return total

    def kernels(self, comp: str):
        """``(name, opcode, side, where, line)`` of each kernel one execution of ``comp``
        launches: ``side`` ``"bwd"`` for a transpose's (reverse mode), ``"fwd"`` otherwise,
        ``where`` its root's ``"file:line function"``."""
        for line in self.comps.get(comp, []):
            m = INSTRUCTION.match(line)
            if not m or m.group(2) not in _KERNELS:
                continue
            name = re.match(r"\s*(?:ROOT )?%?([\w.\-]+) =", line).group(1)
            op_name = re.search(r'op_name="([^"]+)"', line)
            side = "bwd" if op_name and "transpose" in op_name.group(1) else "fwd"
            yield name, m.group(2), side, self._where(line), line

    def profile(self, body: str):
        """Kernels, elementwise operations and bytes moved (read + written, :meth:`traffic`)
        of one loop body's iteration, each by (fwd / bwd, opcode, source line)."""
        kernels, ops, moved = collections.Counter(), collections.Counter(), collections.Counter()
        for _, opcode, side, where, line in self.kernels(body):
            key = (side, opcode if opcode != "fusion" else "", where)
            kernels[key] += 1
            moved[key] += sum(self.traffic(body, line))
            if opcode == "fusion":
                ops[key] += self.work(re.search(r"calls=%?([\w.\-]+)", line).group(1))
        return kernels, ops, moved

    def _instructions(self, comp: str) -> dict:
        """``{name: (shape, opcode, operands, line)}`` of one computation."""
        if comp not in self._parsed:
            out = {}
            for line in self.comps.get(comp, []):
                m = _OPERANDS.match(line)
                if m:
                    operands = re.findall(r"%([\w.\-]+)", m.group(4))
                    out[m.group(1)] = (m.group(2), m.group(3), operands, line)
            self._parsed[comp] = out
        return self._parsed[comp]

    def traffic(self, comp: str, line: str) -> tuple[int, int]:
        """(bytes read, bytes written) by one kernel (a line of ``comp``): its operands and
        its output, where a fused slice of an operand reads only the slice and a
        dynamic-update-slice writes only its update in place (the adjoint's per-step stores
        into an ``(n_steps, ...)`` buffer). An upper bound on the memory traffic (what stays
        in registers inside a fusion is not counted; every operand is read once)."""
        here = self._instructions(comp)
        m = _OPERANDS.match(line)
        if not m:
            return 0, 0
        operands = re.findall(r"%([\w.\-]+)", m.group(4))
        sizes = [_bytes(here[o][0]) if o in here else 0 for o in operands]
        written = _bytes(m.group(2))
        called = re.search(r"calls=%?([\w.\-]+)", line)
        if m.group(3) == "fusion" and called:
            inner = self._instructions(called.group(1))
            for name, (_, op, _, ins_line) in inner.items():
                if op != "parameter":
                    continue
                index = int(re.search(r"parameter\((\d+)\)", ins_line).group(1))
                uses = [v for v in inner.values() if name in v[2]]
                if uses and all(u[1] in ("slice", "dynamic-slice") for u in uses):
                    sizes[index] = sum(_bytes(u[0]) for u in uses)
                elif uses and all(u[1] == "dynamic-update-slice" and u[2][0] == name for u in uses):
                    sizes[index] = 0  # updated in place
            root = next(v for v in inner.values() if v[3].lstrip().startswith("ROOT"))
            outputs = [inner[o] for o in root[2]] if root[1] == "tuple" else [root]
            written = sum(
                _bytes(inner[o[2][1]][0]) if o[1] == "dynamic-update-slice" else _bytes(o[0])
                for o in outputs
            )
        return sum(sizes), written

    def _where(self, line: str) -> str:
        """``"file:line function"`` of one instruction (its stack frame), ``"? "`` if none."""
        frame = re.search(r"stack_frame_id=(\d+)", line)
        where = self.locs.get(self.frames.get(int(frame.group(1))), ("?", "")) if frame else None
        return f"{where[0]} {where[1]}" if where else "? "

    def multi_output(self, body: str) -> collections.Counter:
        """The multi-output fusions of one loop body, counted by the source lines of their
        outputs (``{line: outputs}``): which sibling kernels XLA merged (what
        ``xla_cpu_use_multi_output_fusion`` does, attempt 65)."""
        groups = collections.Counter()
        for line in self.comps[body]:
            if " fusion(" not in line or not re.search(r"= \(", line):
                continue
            lines = self.comps[re.search(r"calls=%?([\w.\-]+)", line).group(1)]
            named = {}
            for entry in lines:
                m = re.match(r"\s*(?:ROOT )?%?([\w.\-]+) = ", entry)
                if m:
                    named[m.group(1)] = entry
            root = next(entry for entry in lines if entry.strip().startswith("ROOT"))
            outputs = re.findall(r"%([\w.\-]+)", root.split("tuple(", 1)[-1])
            where = collections.Counter(self._where(named.get(o, "")) for o in outputs)
            groups[tuple(sorted(where.items()))] += 1
        return groups


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    parser.add_argument("--roads", type=int, default=16)
    parser.add_argument("--duration", type=float, default=3.0)
    parser.add_argument("--top", type=int, default=12, help="source lines shown per body")
    parser.add_argument("--split", action="store_true", help="split FLC parameters")
    parser.add_argument(
        "--store-stages", action="store_true", help="fast.front_axle(store_stages=True)"
    )
    parser.add_argument("--checkpoint", default="step", choices=("step", "adjoint", "none"))
    parser.add_argument("--cpu-threads", default=None)
    parser.add_argument("--retain-memory", action="store_true", help="as the other benchmarks")
    parser.add_argument(
        "--ops", action="store_true", help="also each loop body's operations by opcode"
    )
    parser.add_argument(
        "--multi-output",
        action="store_true",
        help="also each loop body's multi-output fusions by their outputs' source lines "
        "(with XLA_FLAGS=--xla_backend_extra_options=xla_cpu_use_multi_output_fusion)",
    )
    args = parser.parse_args()
    from gradient import TUNABLE, losses, roads

    batch = roads(args.roads, args.duration)
    loss = losses(
        "fast",
        pack_params=not args.split,
        checkpoint=None if args.checkpoint == "none" else args.checkpoint,
        store_stages=True if args.store_stages else "auto",
    )
    raw = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), TUNABLE.raw)
    programs = {
        "forward": lambda p, r: loss(p, r)[0],
        "value and gradient": jax.value_and_grad(lambda p, r: loss(p, r)[0]),
    }
    for label, fn in programs.items():
        t0 = time.process_time()
        lowered = jax.jit(fn).lower(raw, batch)
        t1 = time.process_time()
        compiled = lowered.compile()
        t2 = time.process_time()
        cost = compiled.cost_analysis()
        cost = cost[0] if isinstance(cost, list) else cost
        hlo = Hlo(compiled.as_text())
        print(
            f"\n== {label}: lowering {t1 - t0:.2f} CPU s, XLA compile {t2 - t1:.2f} CPU s, "
            f"XLA flops {cost.get('flops', 0):.0f} per pass"
        )
        for body in hlo.bodies:
            kernels, ops, moved = hlo.profile(body)
            n_k, n_ops = sum(kernels.values()), sum(ops.values())
            if n_k < 20:  # the chunk-level loops: a few kernels per 100 steps
                continue
            print(
                f"  loop body {body}: {n_k} kernels, {n_ops} elementwise ops, "
                f"{sum(moved.values()) / 2**10:.0f} KiB moved per iteration"
            )
            for key, n in ops.most_common(args.top):
                if n:
                    print(
                        f"    {n:7d} ops {kernels[key]:4d} kernels {moved[key] / 2**10:7.1f} KiB"
                        f"  {key[0]} {key[2]}"
                    )
            copies = sum(v for k, v in kernels.items() if k[1] == "copy")
            print(f"    ({copies} copies)")
            if args.ops:  # which arithmetic: e.g. what a fusion change removes (run 10)
                by_op = collections.Counter()
                hlo.work(body, by_op)
                print("    by opcode: " + ", ".join(f"{k} {v}" for k, v in by_op.most_common(10)))
            if args.multi_output:  # which siblings XLA merged into one kernel
                groups = hlo.multi_output(body)
                print(f"    {sum(groups.values())} multi-output fusions; by outputs' lines:")
                for where, n in groups.most_common(args.top):
                    print(f"    {n:4d} x " + ", ".join(f"{w} ({k})" for w, k in where))


if __name__ == "__main__":
    main()
