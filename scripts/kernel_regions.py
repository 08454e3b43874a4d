"""Where the time goes inside one compiled piece of the step: each loop nest of its C++ kernel.

    python scripts/kernel_regions.py --find atan2 4096L    # the newest cached module whose code has both
    python scripts/kernel_regions.py --module PATH.py [--calls 100] [--top 15]

On a CPU each compiled piece of the step (`sim.world`: drive, substep, finish) is essentially
one C++ kernel, so `torch.profiler` sees one opaque call. Inside it, inductor writes one
`#pragma omp for` loop nest per fused group of ops. This script copies an inductor output
module (from its disk cache, /tmp/torchinductor_$USER: run the step compiled once first),
puts a barrier and a clock read before every loop nest, and runs the module's own benchmark
(`get_args`: random inputs of the real shapes, dtypes and strides) on 2 threads. It prints
each nest's share of the kernel's time with its loop sizes and the counts of generated
vector lines (`tmps`), loads and stores. The extra barriers add a few microseconds each.
Random inputs are not the step's data, but the step's code has no data-dependent branch,
so the split is close (the substep kernel ran 19 ms here on them and 14 ms in the step).
"""

from __future__ import annotations

import argparse
import getpass
import glob
import os
import re
import subprocess
import sys
import tempfile


def newest_module(texts: list[str]) -> str:
    """The most recently written inductor output module whose source contains every text."""
    root = os.path.join(tempfile.gettempdir(), f"torchinductor_{getpass.getuser()}")
    hits = [p for p in glob.glob(os.path.join(root, "*", "*.py"))
            if all(t in open(p, errors="ignore").read() for t in texts)]
    if not hits:
        sys.exit(f"no module in {root} contains all of {texts}: run the compiled step once first, or pass --module.")
    return max(hits, key=os.path.getmtime)


def instrument(src: str, calls: int) -> tuple[str, list[str]]:
    """The module's first C++ kernel with a clock read before every loop nest, and a short
    description of each nest (loop sizes, vector lines, loads, stores)."""
    head, rest = src.split("r'''", 1)
    body, tail = rest.split("'''", 1)
    nests = body.split("#pragma omp for")[1:]
    if not nests:
        sys.exit("the module's first kernel has no '#pragma omp for' loop nest to time.")
    info = []
    for p in nests:
        sizes = re.findall(r"x\d<static_cast<int64_t>\((\d+)L\)", p)
        info.append(f"{'x'.join(sizes[:4]):>16} tmps {len(re.findall(r'auto tmp[0-9]+ =', p)):4d} "
                    f"loads {len(re.findall(r'loadu[(]|::from[(][a-z]', p)):3d} stores {len(re.findall(r'[.]store[(]', p)):3d}")
    n = len(nests)
    pre = (f"#include <chrono>\n#include <cstdio>\nstatic double acc_[{n}]; static long calls_ = 0; static double last_;\n"
           "static inline double now_() { return std::chrono::duration<double>("
           "std::chrono::steady_clock::now().time_since_epoch()).count(); }\n")
    body = body.replace("#include <torch/csrc/inductor/cpp_prefix.h>", "#include <torch/csrc/inductor/cpp_prefix.h>\n" + pre, 1)
    k = iter(range(n))

    def clock(m: re.Match) -> str:
        i = next(k)
        read = "last_ = now_();" if i == 0 else f"double t = now_(); acc_[{i - 1}] += t - last_; last_ = t;"
        return "#pragma omp barrier\nif (omp_get_thread_num() == 0) { " + read + " }\n" + m.group(0)

    body = re.sub(r"#pragma omp for", clock, body)
    report = (f"{{ double t = now_(); acc_[{n - 1}] += t - last_; if (++calls_ == {calls}) {{ "
              f"for (int q = 0; q < {n}; q++) fprintf(stderr, \"REGION %d %.6f\\n\", q, acc_[q] / calls_ * 1e3); }} }}\n")
    end = "    inductor_cpu_integer_div_error_flag = nullptr;"
    if end not in body:
        sys.exit("unexpected kernel layout: no end-of-kernel marker to report at.")
    body = body.replace(end, report + end, 1)
    return head + "r'''" + body + "'''" + tail, info


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--module", help="an inductor output module (.py)")
    g.add_argument("--find", nargs="+", help="take the newest cached module whose code contains all these texts")
    p.add_argument("--calls", type=int, default=100, help="kernel calls to average over (the benchmark makes >= 100)")
    p.add_argument("--top", type=int, default=15, help="how many of the costliest loop nests to list")
    a = p.parse_args()
    path = a.module or newest_module(a.find)
    src, info = instrument(open(path).read(), a.calls)
    with tempfile.TemporaryDirectory() as tmp:
        mod = os.path.join(tmp, "instrumented.py")
        open(mod, "w").write(src)
        env = dict(os.environ, OMP_NUM_THREADS="2")
        run = subprocess.run([sys.executable, mod], capture_output=True, text=True, env=env)
    ms = {int(m.group(1)): float(m.group(2)) for m in re.finditer(r"REGION (\d+) ([0-9.]+)", run.stderr)}
    if not ms:
        sys.exit(f"the instrumented module reported nothing; its stderr ends:\n{run.stderr[-2000:]}")
    total = sum(ms.values())
    print(f"{path}\n{len(info)} loop nests, {total:.2f} ms per kernel call (mean of {a.calls})")
    for i in sorted(ms, key=ms.get, reverse=True)[:a.top]:
        print(f"nest {i:3d} {ms[i]:7.3f} ms {100 * ms[i] / total:5.1f}%  {info[i]}")


if __name__ == "__main__":
    main()
