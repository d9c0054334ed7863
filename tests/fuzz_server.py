"""The fuzz harness's case runner: imports stlc once, then runs each case in a forked child.

Protocol (one JSON object per line on stdin and stdout)::

    in:  {"argv": [...], "cwd": "/tmp/case", "timeout": 30, "memory": 3221225472}
    out: {"rc": int | null, "signal": int | null, "timed_out": bool, "maxrss_kib": int,
          "seconds": float}

The child sets its limits with ``resource.setrlimit`` (address space and CPU time), changes to
the case folder, sends stdout and stderr to ``stdout.txt`` and ``stderr.txt`` there, runs
``stlc.cli.main(argv)`` and exits with its return code.  Forking from a process that has already
imported numpy, sympy and lark makes a case cost milliseconds instead of a second of imports.
This process starts with one BLAS thread (``OPENBLAS_NUM_THREADS=1``), so forking is safe.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import sys
import time


def _child(case: dict) -> None:
    mem = int(case.get("memory", 3 << 30))
    resource.setrlimit(resource.RLIMIT_AS, (mem, mem))
    cpu = int(case.get("timeout", 30)) + 1
    resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu))
    os.chdir(case["cwd"])
    out = os.open("stdout.txt", os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    err = os.open("stderr.txt", os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(out, 1)
    os.dup2(err, 2)
    sys.stdout = os.fdopen(1, "w", buffering=1)
    sys.stderr = os.fdopen(2, "w", buffering=1)
    sys.stdin = open(os.devnull)
    rc = 99
    try:
        from stlc.cli import main

        rc = int(main(case["argv"]))
    except SystemExit as exc:                 # argparse --help and the like
        rc = int(exc.code or 0) if isinstance(exc.code, int) else 2
    except MemoryError:
        sys.stderr.write("fuzz: MemoryError\n")
        rc = 98
    except BaseException as exc:  # noqa: BLE001 - anything escaping main() is a finding
        import traceback

        traceback.print_exc()
        sys.stderr.write(f"fuzz: escaped main(): {type(exc).__name__}\n")
        rc = 97
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except Exception:  # noqa: BLE001
            pass
    os._exit(rc)


def _run(case: dict) -> dict:
    t0 = time.perf_counter()
    pid = os.fork()
    if pid == 0:
        try:
            _child(case)
        finally:
            os._exit(96)
    deadline = t0 + float(case.get("timeout", 30))
    timed_out = False
    while True:
        done, status, usage = os.wait4(pid, os.WNOHANG)
        if done:
            break
        if time.perf_counter() > deadline:
            os.kill(pid, signal.SIGKILL)
            timed_out = True
            done, status, usage = os.wait4(pid, 0)
            break
        time.sleep(0.005)
    rc = os.waitstatus_to_exitcode(status) if hasattr(os, "waitstatus_to_exitcode") else status >> 8
    sig = -rc if rc < 0 else None
    return {"rc": None if sig else rc, "signal": sig, "timed_out": timed_out,
            "maxrss_kib": int(usage.ru_maxrss), "seconds": time.perf_counter() - t0}


def main() -> None:
    import stlc.cli  # noqa: F401 - import once, before any fork
    import stlc.certify  # noqa: F401
    import stlc.monitor  # noqa: F401
    import stlc.pipeline  # noqa: F401
    import stlc.report.view  # noqa: F401
    import stlc.symbolic  # noqa: F401
    import stlc.validate  # noqa: F401
    import stlc.spec.parse as P

    P._parser()
    P._expr_parser()              # the models' expression parser (0.4 s to build)
    stlc.cli.build_parser()       # imports every command module now, once
    # what `check`, `certify` and `models` import lazily (scipy.linalg alone is 0.4 s): a
    # forked child would otherwise pay these imports again in every case
    import importlib

    for name in ("scipy.linalg", "yaml", "stlc.cache", "stlc.io", "stlc.progress", "stlc.model.registry",
                 "stlc.model.schema", "stlc.model.controllers", "stlc.model.yaml_safe",
                 "stlc.numerics.evaluate", "stlc.report.terminal", "stlc.certify.linearised",
                 "stlc.certify.paving", "stlc.certify.methods.constant", "stlc.certify.methods.delta0_paper",
                 "stlc.certify.methods.delta0_region", "stlc.certify.methods.delta1_paper",
                 "stlc.certify.methods.linearised", "stlc.certify.methods.paved",
                 "stlc.certify.methods.polyline"):
        importlib.import_module(name)
    sys.stdout.write(json.dumps({"ready": True}) + "\n")
    sys.stdout.flush()
    for line in sys.stdin:
        if not line.strip():
            continue
        sys.stdout.write(json.dumps(_run(json.loads(line))) + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
