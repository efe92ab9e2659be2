#!/usr/bin/env python3
"""Where the instructions of an icount case go, by part of the estimator.

    CARGO_PROFILE_BENCH_DEBUG=1 benches/icount.sh --case update   # writes target/icount/callgrind.update.out
    python3 benches/icount-attribute.py update # the parts table (benches/README.md)
    python3 benches/icount-attribute.py update --functions   # per inlined function
    python3 benches/icount-attribute.py update OUT --binary BIN --samples N

callgrind charges an inlined instruction to the source line it came from,
so a `Complex64` product inlined into the frequency loop counts as
`core/src/ops/arith.rs` and most of `update_one` as lines of other files.
This script reads callgrind's per-instruction costs (`--dump-instr=yes`,
which benches/icount.rs sets) and asks `addr2line -i` for each
instruction's inline stack (`CARGO_PROFILE_BENCH_DEBUG=1` builds rlgd's
crates with the line tables and inline scopes it needs; the profile has
none): the instruction goes to the innermost frame in
the estimator crate (or the bench), std and num-complex frames skipped.
Costs are divided by the case's sample count, `--samples N` (default 2000,
that of `fit` and `update`; benches/icount.sh prints each case's). Needs
binutils (`addr2line`).
"""
import collections
import re
import subprocess
import sys

# (part, {file: [functions] or '*'}), first match wins
PARTS = [
    ("fit: push (store the row; where solved: ramp shift, rows out and in; refresh every 4 windows)",
     {"lse.rs": ["accumulate", "push", "push_deferred", "store", "count_refresh", "bring_up_to_date",
                 "add_rows", "add_slice", "add_slice_paired", "mac", "slot_back", "count_f64", "advance", "h_at", "refresh",
                 "is_full", "len"],
      "fit.rs": ["push", "push_deferred", "plain", "is_full", "len"]}),
    ("fit: solve (LDL^T 4x4, 2 channels, RSS) and its Fitted",
     {"lse.rs": ["solve"], "fit.rs": ["solve"]}),
    ("frequency loop (FreqLoop::step, Osc::set_omega)",
     {"freq.rs": ["step", "hold"], "osc.rs": ["set_omega", "exact"]}),
    ("gain/phase (learn, gate, P/Q, G every 4th, taps, phase)",
     {"gain.rs": "*", "smooth.rs": ["step_outer"],
      "mod.rs": ["learn", "gain_gate", "set_gain", "phasor"],
      "recon.rs": ["set_taps", "phase_taps"], "fit.rs": ["phasor"]}),
    ("health (step_state, Health::step/check/output, dither, at_limit)",
     {"health.rs": "*", "mod.rs": ["step_state"], "freq.rs": ["at_limit"]}),
    ("row build (build_row, Osc::step/skip)",
     {"mod.rs": ["build_row", "count_f64"], "osc.rs": ["step", "skip", "build_row", "cs", "omega"]}),
    ("bias (bias_sum, Bias: the level filter, ZeroLag::step)",
     {"bias.rs": "*", "smooth.rs": ["step", "value", "at"], "mod.rs": ["bias_sum"],
      "fit.rs": ["bias_sum"]}),
    ("reconstruction (push_increment, Recon, the centre every 4th)",
     {"recon.rs": "*", "mod.rs": ["push_increment"], "span.rs": ["track_centre", "model_angle"]}),
    ("output (AxisOutput: R_k, strip, residual, holds)",
     {"mod.rs": ["output"], "span.rs": ["record"]}),
    ("entry and glue (update, update_one, advance_period, push_row)",
     {"mod.rs": ["update", "update_one", "advance_period", "push_row", "is_full"], "config.rs": "*"}),
    ("the bench's loop (icount_*, healthy, black_box)", {"icount.rs": "*"}),
]


def costs(path):
    """Self cost per instruction address; the binary callgrind ran."""
    cost = collections.Counter()
    pos = [0, 0]
    in_call = False
    binary = None
    for raw in open(path):
        line = raw.rstrip("\n")
        if line.startswith("cmd:"):
            binary = line.split()[1]
            continue
        if line.startswith("calls="):
            in_call = True  # the next cost line is the call's inclusive cost
            continue
        if not line or not (line[0].isdigit() or line[0] in "+-*"):
            continue
        parts = line.split()
        for i in range(2):  # positions: instr line (subposition compression)
            p = parts[i]
            if p == "*":
                continue
            pos[i] = pos[i] + int(p, 0) if p[0] in "+-" else int(p, 0)
        if in_call:
            in_call = False
            continue
        cost[pos[0]] += int(parts[2]) if len(parts) > 2 else 0
    return cost, binary


def inline_stacks(binary, addrs):
    """addr -> [(function, file:line)], innermost first (addr2line -i)."""
    inp = "".join(f"{a:#x}\n" for a in addrs)
    out = subprocess.run(["addr2line", "-i", "-f", "-C", "-a", "-e", binary],
                         input=inp, capture_output=True, text=True, check=True).stdout.split("\n")
    res, cur, frames, i = {}, None, [], 0
    while i < len(out):
        if out[i].startswith("0x"):
            if cur is not None:
                res[cur] = frames
            cur, frames = int(out[i], 16), []
            i += 1
        elif i + 1 < len(out):
            frames.append((out[i], out[i + 1]))
            i += 2
        else:
            i += 1
    if cur is not None:
        res[cur] = frames
    return res


def main():
    argv = sys.argv[1:]
    samples = 2000.0
    if "--samples" in argv:
        i = argv.index("--samples")
        samples = float(argv[i + 1])
        del argv[i:i + 2]
    binary = None
    if "--binary" in argv:  # the binary callgrind ran, if rebuilt since
        i = argv.index("--binary")
        binary = argv[i + 1]
        del argv[i:i + 2]
    args = [a for a in argv if not a.startswith("--")]
    case = args[0] if args else "update"
    path = args[1] if len(args) > 1 else f"target/icount/callgrind.{case}.out"
    cost, ran = costs(path)
    binary = binary or ran
    sections = subprocess.run(["readelf", "-S", binary], capture_output=True, text=True).stdout
    if ".debug_line" not in sections:
        sys.exit(f"{binary} has no line tables: measure with "
                 f"CARGO_PROFILE_BENCH_DEBUG=1 benches/icount.sh --case {case}")
    addrs = [a for a in cost if cost[a]]
    stacks = inline_stacks(binary, addrs)
    per_fn = collections.Counter()
    for a in addrs:
        key = "other: " + (stacks.get(a) or [("?", "")])[0][0]
        for fn, loc in stacks.get(a, []):
            if "/estimator/src/" in loc or "benches/icount" in loc:
                f = loc.split(":")[0].split("/")[-1]
                key = f"{f}: {re.sub(r'<.*?>', '', fn).split('::')[-1]}"
                break
        per_fn[key] += cost[a]
    total = sum(per_fn.values())
    if "--functions" in sys.argv:
        for k, v in per_fn.most_common():
            if v / samples >= 0.5:
                print(f"{v / samples:8.1f}  {k}")
        print(f"{total / samples:8.1f}  total")
        return
    parts = collections.Counter()
    for k, v in per_fn.items():
        f, _, fn = k.partition(": ")
        for name, files in PARTS:
            if f in files and (files[f] == "*" or fn in files[f]):
                parts[name] += v
                break
        else:
            parts["other (" + k + ")"] += v
    print("| part | instructions | share |\n|---|---:|---:|")
    for k, v in parts.most_common():
        if v / samples < 0.5:
            continue
        print(f"| {k} | {v / samples:.0f} | {100 * v / total:.0f} % |")
    print(f"| **total** | **{total / samples:.1f}** | |")


if __name__ == "__main__":
    main()
