"""CasADi functions compiled to machine code once per machine and kept on disk.

CasADi evaluates an expanded (SX) function in its virtual machine; its ``jit`` option writes
the function as C, compiles it with the system C compiler and loads the library, and with
``jit_serialize="link"`` a saved function refers to that library, so ``Function.load`` opens
it again instead of compiling. CasADi keeps no cache of its own
(its FAQ points to ccache), so this module adds one, which is why it exists:

* the key is the SHA-256 of the caller's description of its problem (the source that builds
  it and every input of the build), CasADi's version, the machine and the compiler
  settings, so a changed problem or another toolchain compiles anew (a function's own
  serialisation would not do: it holds ``Opti``'s per-process counters in its symbol names,
  so the same problem built twice in one process serialises differently);
* a builder named as ``"module:function"`` makes the compiled functions in a child process
  whose working directory is the key's ``.build`` folder in the cache: CasADi's compiler
  writes its C, object and library files into the working directory
  (``jit_options["directory"]`` covers only some of them); the libraries stay there, read
  only once written (so processes can load them at the same time), the C and object files
  are removed, and nothing lands in the user's working directory;
* a lock file serialises processes that miss the same key (two harness workers), and each
  file is written under a temporary name and renamed, so a reader sees a whole file or none.

No fast-math flag is passed, and the generated C performs the virtual machine's operations in
its order, so the compiled functions give the same floats (tested on TEB's episodes).
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import os
import pickle
import platform
import shutil
import subprocess
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from navkit.config import ConfigError
from navkit.io import cache_dir

JIT_FLAGS = ("-O1",)
"""C compiler flags (TEB's two functions take about a minute at -O1 on a 2-core machine; an
-O2 build took about twice as long)."""


def jit_solver_options() -> dict[str, Any]:
    """The ``nlpsol`` options that compile a solver's functions into the working directory
    (the child's build folder) and keep the libraries there (``$CC`` is the compiler, default
    CasADi's ``gcc``)."""
    jopts: dict[str, Any] = {
        "flags": list(JIT_FLAGS),
        "verbose": False,
        "directory": os.getcwd() + os.sep,
        "cleanup": False,
    }
    if os.environ.get("CC"):
        jopts["compiler"] = os.environ["CC"]
    return {
        "jit": True,
        "compiler": "shell",
        "jit_name": "navkit_jit",
        "jit_temp_suffix": False,
        "jit_cleanup": False,
        "jit_options": jopts,
        "jit_serialize": "link",
    }


def function_key(problem: str) -> str:
    """The cache key of a problem described by ``problem`` (the caller's description: its
    source and every input of its build) with this CasADi, machine and compiler."""
    import casadi as ca

    head = [ca.CasadiMeta.version(), platform.machine(), *JIT_FLAGS, os.environ.get("CC", "")]
    return hashlib.sha256(f"{head!r}\n{problem}".encode()).hexdigest()[:24]


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    import fcntl

    with open(path, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def compiled_functions(
    name: str, names: tuple[str, ...], problem: str, builder: str, args: tuple[Any, ...]
) -> dict[str, Any]:
    """The compiled functions ``names`` of the problem ``problem`` describes
    (:func:`function_key`): loaded from the cache, or made first by ``builder(*args)``
    (``"module:function"``, returning those names, built with :func:`jit_solver_options`)
    in a child process. A failed compile is a :class:`ConfigError` with the compiler's last
    words."""
    import casadi as ca

    folder = cache_dir("casadi")
    key = function_key(problem)
    paths = {k: folder / f"{name}-{key}-{k}.casadi" for k in names}
    for attempt in range(2):
        with _locked(folder / f"{name}-{key}.lock"):
            if attempt or not all(p.is_file() for p in paths.values()):
                print(
                    f"navkit: compiling {name}'s functions to machine code (once per problem "
                    f"and machine, about a minute) into {folder}",
                    file=sys.stderr,
                )
                _compile_in_child(name, builder, args, paths)
            try:
                return {k: ca.Function.load(str(p)) for k, p in paths.items()}
            except RuntimeError as e:  # a cache entry left incomplete: compile it again
                problem = str(e).strip().splitlines()[-1].strip()
    raise ConfigError(
        f"{name}: the compiled functions in {folder} cannot be loaded ({problem}); "
        f"delete {name}-{key}* there"
    )


def _compile_in_child(
    name: str, builder: str, args: tuple[Any, ...], paths: Mapping[str, Path]
) -> None:
    first = next(iter(paths.values()))
    work = first.with_name(first.name.rsplit("-", 1)[0] + ".build")
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    job = work / "job.pickle"
    job.write_bytes(pickle.dumps((builder, args, {k: str(p) for k, p in paths.items()})))
    proc = subprocess.run(
        [sys.executable, "-m", "navkit.planners.casadi_jit", str(job)],
        cwd=work,
        capture_output=True,
        text=True,
        check=False,
    )
    for f in work.iterdir():  # the saved functions link the libraries (.so) of this folder
        if f.suffix != ".so":
            f.unlink()
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise ConfigError(
            f"{name}: compiling its functions failed ({last}); jit needs a C compiler (gcc, "
            "or the one $CC names) on PATH"
        )


def _child(job_file: str) -> None:
    builder, args, paths = pickle.loads(Path(job_file).read_bytes())
    module, _, func = builder.partition(":")
    functions = getattr(importlib.import_module(module), func)(*args)
    if set(functions) != set(paths):
        raise RuntimeError(f"{builder} built {sorted(functions)}, expected {sorted(paths)}")
    for k, fn in functions.items():
        tmp = f"{paths[k]}.{os.getpid()}.tmp"
        fn.save(tmp)
        os.replace(tmp, paths[k])


if __name__ == "__main__":
    _child(sys.argv[1])
