"""Post-processing of the pythonfmu 0.7.0 FMU binary (Linux) so that hosts that are not Python run it.

pythonfmu 0.7.0 ships one prebuilt export library (``libpythonfmu-export.so``, copied as
``binaries/linux64/<model>.so``) with two defects for such hosts (issue 8):

1. It has no ``DT_NEEDED`` on libpython: a C host's ``dlopen`` fails on the first undefined ``Py*``
   symbol (``_Py_NoneStruct``). :func:`patch_linux_binary` adds ``DT_NEEDED`` on the building Python's
   shared library (``INSTSONAME``, e.g. ``libpython3.11.so.1.0``) with ``patchelf`` (from PyPI) and a
   ``RUNPATH`` to that Python's library folder; ``LD_LIBRARY_PATH`` still takes precedence, so another
   installation of the same Python version can be chosen by the host.
2. It releases its static Python state twice at process exit. The state is a namespace-scope
   ``std::shared_ptr<PyState> pyState`` whose static destructor runs first (``__cxa_atexit``) and stops
   the interpreter; then the library's ``__attribute__((destructor)) finalizePythonInterpreter()``
   assigns ``nullptr`` to the destroyed pointer, which releases its freed control block a second time
   (valgrind: invalid read in ``finalizePythonInterpreter`` of a block allocated in
   ``pythonfmu::createInstance``; glibc then aborts the host: ``free(): corrupted unsorted chunks``).
   The static destructor alone releases the state exactly once, on ``dlclose`` and at exit alike, so
   :func:`patch_linux_binary` makes ``finalizePythonInterpreter`` return at once: its first instruction
   after ``endbr64`` becomes ``ret``. The patch checks the exact bytes of pythonfmu 0.7.0's function and
   refuses any other binary.

3. Even with ``DT_NEEDED``, a host that loads the library with ``RTLD_LOCAL`` (FMI Library, most tools)
   keeps libpython out of the global symbol scope, and the interpreter's own extension modules (``math``,
   numpy's), which are not linked to libpython, fail to load (``undefined symbol: PyFloat_Type``).
   :func:`patch_linux_binary` therefore also adds ``DT_NEEDED`` on a three-line library of ours,
   :data:`GLOBAL_PYTHON_LIBRARY`, compiled at build time with the system C compiler from
   :func:`global_python_source`: its constructor re-opens the already mapped libpython with
   ``RTLD_GLOBAL | RTLD_NOLOAD`` (promoting it to the global scope, loading nothing new). It sits beside
   the FMU library (``RUNPATH`` ``$ORIGIN``).

4. The interpreter's finalisation runs too late in a host that is not Python. The library that starts the
   interpreter (the first instantiated) does it on a thread of its own (``pythonfmu::PyState::Worker``),
   which waits there and runs ``Py_Finalize`` when that library's static ``pyState`` is destroyed. Such a
   library is never unloaded (it defines ``STB_GNU_UNIQUE`` symbols, so ``dlclose`` keeps it mapped), so
   this happens only in ``exit()``, and last: ``exit()`` runs the C++ static destructors in the reverse
   order of their registration, and every extension module that Python loaded registered its own after
   this library. Python's ``Py_Finalize`` then meets extension modules whose C++ statics are already
   destroyed. scipy's ``_uarray`` (imported with ``scipy.fft``, which the track FMU uses) is one: its static
   ``py_ref BackendNotImplementedError`` releases its reference to that exception type in its destructor
   (without the GIL, and without clearing the pointer), and the module's ``m_free`` (``globals_free``),
   called by ``Py_Finalize``'s garbage collection, releases it a second time. The type is freed while the
   module still refers to it, and the collection goes on through freed memory (valgrind: invalid read in
   ``free_keys_object`` of a block freed by ``globals_free``; gdb: the type's reference count falls from
   8 to 7 between ``exit()`` and ``Py_FinalizeEx`` with no Python code run); the host segfaults at exit,
   in ``unlink_chunk``, in about one run of ten (15 of 150). No finalisation ordering inside ``exit()`` can be right
   for every extension module, and a process that exits needs none: :func:`patch_linux_binary` removes the
   two calls ``PyEval_RestoreThread(mainPyThread); Py_Finalize();`` from the worker (ten bytes become one
   ten-byte ``nop``), so the interpreter stays initialised, idle and without the GIL taken, until the
   process ends, as after ``os._exit``: Python-level ``atexit`` functions do not run and unflushed
   ``sys.stdout`` text is lost (our slaves report through the FMI logger). Python hosts are untouched: there
   the worker finds the host's interpreter running and never finalises it. The patch checks the exact
   bytes of pythonfmu 0.7.0's worker (SHA-256) and refuses any other binary.

Everything needed comes from PyPI (``patchelf``), Debian (a C compiler) and the standard library (the
ELF symbol lookup below).
"""
from __future__ import annotations

import hashlib
import os
import shutil
import struct
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

from bogie_core.errors import DependencyError

__all__ = ["patch_linux_binary", "patch_fmu", "repack_fmu", "libpython_soname", "dynamic_symbol_offset", "global_python_source",
           "FINALIZE_SYMBOL", "WORKER_SYMBOL", "WORKER_FINALIZE_CALLS", "GLOBAL_PYTHON_LIBRARY"]

FINALIZE_SYMBOL = "finalizePythonInterpreter"
GLOBAL_PYTHON_LIBRARY = "libbogie_global_python.so"
#: the start of pythonfmu 0.7.0's finalizePythonInterpreter: endbr64; push %rbp; pxor %xmm0,%xmm0; push %rbx
_FINALIZE_PROLOGUE = bytes.fromhex("f30f1efa55660fefc053")
_ENDBR64 = bytes.fromhex("f30f1efa")
_RET = b"\xc3"
#: ``pythonfmu::PyState::Worker()``, the thread function that starts and finalises the interpreter (4.)
WORKER_SYMBOL = "_ZN9pythonfmu7PyState6WorkerEv"
_WORKER_SIZE = 0x160  # bytes of pythonfmu 0.7.0's Worker (its .dynsym st_size)
#: offset in the Worker of its ``call PyEval_RestoreThread@plt; call Py_Finalize@plt`` (5 bytes each)
WORKER_FINALIZE_CALLS = 0xAC
_NOP10 = bytes.fromhex("662e0f1f840000000000")  # nopw %cs:0x0(%rax,%rax,1)
#: SHA-256 of the 0.7.0 Worker's bytes, as shipped and with the two calls replaced by _NOP10
_WORKER_SHA256 = "b617e7fe9a01a015754830e96d900fbb18d190add9efcdffc9f063165c80c741"
_WORKER_PATCHED_SHA256 = "e8c3d49c5408e53d83cc0e124b9d2f78c1198220aecca8a161f26aa8cc8fbc97"


def libpython_soname() -> str:
    """The shared-library name of the running Python (``INSTSONAME``, e.g. ``libpython3.11.so.1.0``)."""
    name = sysconfig.get_config_var("INSTSONAME") or ""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED") or ".so" not in name:
        # a statically linked Python (its INSTSONAME is the .a): name the shared library hosts install
        name = f"libpython{sys.version_info[0]}.{sys.version_info[1]}.so.1.0"
    return name


def _patchelf() -> str:
    exe = Path(sys.executable).with_name("patchelf")
    if exe.is_file():
        return str(exe)
    found = shutil.which("patchelf")
    if found is None:
        raise DependencyError("building FMUs for hosts that are not Python needs patchelf "
                              "(pip install patchelf: it is a dependency of this package)")
    return found


def dynamic_symbol_offset(data: bytes, symbol: str) -> int:
    """File offset of a defined dynamic symbol of a 64-bit little-endian ELF shared library.

    Parameters
    ----------
    data : bytes
        The library.
    symbol : str
        Name in ``.dynsym``.

    Returns
    -------
    int
        Offset in ``data`` of the symbol's first byte.

    Raises
    ------
    DependencyError
        If ``data`` is not such a library or the symbol is not defined in it.
    """
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        raise DependencyError("not a 64-bit little-endian ELF file")
    e_phoff, e_shoff = struct.unpack_from("<QQ", data, 0x20)
    e_phentsize, e_phnum, e_shentsize, e_shnum = struct.unpack_from("<HHHH", data, 0x36)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, e_shoff + i * e_shentsize) for i in range(e_shnum)]
    dynsym = [s for s in sections if s[1] == 11]  # SHT_DYNSYM
    if not dynsym:
        raise DependencyError("ELF file without a dynamic symbol table")
    _, _, _, _, sym_off, sym_size, link, _, _, entsize = dynsym[0]
    str_off = sections[link][4]
    wanted = symbol.encode()
    for i in range(sym_size // entsize):
        st_name, st_info, _, st_shndx, st_value, _ = struct.unpack_from("<IBBHQQ", data, sym_off + i * entsize)
        end = data.index(b"\0", str_off + st_name)
        if data[str_off + st_name:end] == wanted and st_shndx != 0 and st_value:
            for j in range(e_phnum):
                p_type, _, p_offset, p_vaddr, _, p_filesz = struct.unpack_from("<IIQQQQ", data,
                                                                                e_phoff + j * e_phentsize)
                if p_type == 1 and p_vaddr <= st_value < p_vaddr + p_filesz:  # PT_LOAD
                    return st_value - p_vaddr + p_offset
            raise DependencyError(f"symbol {symbol} lies outside every loaded segment")
    raise DependencyError(f"symbol {symbol} is not defined in the library")


def _release_once(path: Path) -> None:
    data = bytearray(path.read_bytes())
    at = dynamic_symbol_offset(bytes(data), FINALIZE_SYMBOL)
    head = bytes(data[at:at + len(_FINALIZE_PROLOGUE)])
    if head[:len(_ENDBR64) + 1] == _ENDBR64 + _RET:
        return  # already patched
    if head != _FINALIZE_PROLOGUE:
        raise DependencyError(f"{path.name}: {FINALIZE_SYMBOL} is not pythonfmu 0.7.0's (bytes {head.hex()}); "
                         "refusing to patch an unknown binary")
    data[at + len(_ENDBR64)] = _RET[0]
    path.write_bytes(bytes(data))


def _keep_interpreter_at_exit(path: Path) -> None:
    data = bytearray(path.read_bytes())
    at = dynamic_symbol_offset(bytes(data), WORKER_SYMBOL)
    digest = hashlib.sha256(bytes(data[at:at + _WORKER_SIZE])).hexdigest()
    if digest == _WORKER_PATCHED_SHA256:
        return  # already patched
    if digest != _WORKER_SHA256:
        raise DependencyError(f"{path.name}: pythonfmu::PyState::Worker is not pythonfmu 0.7.0's (SHA-256 {digest}); "
                              "refusing to patch an unknown binary")
    calls = at + WORKER_FINALIZE_CALLS
    data[calls:calls + len(_NOP10)] = _NOP10
    path.write_bytes(bytes(data))


def global_python_source(soname: str) -> str:
    """C source of :data:`GLOBAL_PYTHON_LIBRARY` for the libpython named ``soname`` (module docstring, 3)."""
    return ("/* generated by bogie.cosim.fmu_binary: put the libpython that this FMU's library needs into the\n"
            "   global symbol scope, so that Python's extension modules resolve against it */\n"
            "#include <dlfcn.h>\n"
            "__attribute__((constructor)) static void bogie_global_python(void)\n"
            f"{{ dlopen(\"{soname}\", RTLD_NOW | RTLD_GLOBAL | RTLD_NOLOAD); }}\n")


def _compile_global_python(dest: Path, soname: str) -> None:
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise DependencyError("building FMUs for hosts that are not Python needs a C compiler (cc) for the "
                              f"{GLOBAL_PYTHON_LIBRARY} helper (apt-get install gcc)")
    source = dest.with_suffix(".c")
    source.write_text(global_python_source(soname))
    try:
        done = subprocess.run([compiler, "-shared", "-fPIC", "-O2", "-o", str(dest), str(source), "-ldl"],
                              capture_output=True, text=True)
    finally:
        source.unlink()
    if done.returncode:
        raise DependencyError(f"compiling {GLOBAL_PYTHON_LIBRARY} failed: {done.stderr.strip()}")


def patch_linux_binary(path) -> None:
    """Make a pythonfmu 0.7.0 ``linux64`` FMU library loadable and exit-safe in any host (module docstring, 1-4).

    Parameters
    ----------
    path : path-like
        ``binaries/linux64/<model>.so`` of an unpacked FMU; patched in place (idempotent).
    """
    path = Path(path)
    _release_once(path)
    _keep_interpreter_at_exit(path)
    soname = libpython_soname()
    patchelf = _patchelf()
    _compile_global_python(path.with_name(GLOBAL_PYTHON_LIBRARY), soname)
    needed = subprocess.run([patchelf, "--print-needed", str(path)], check=True, capture_output=True,
                            text=True).stdout.split()
    for library in (soname, GLOBAL_PYTHON_LIBRARY):  # every DT_NEEDED is mapped before any constructor runs
        if library not in needed:
            subprocess.run([patchelf, "--add-needed", library, str(path)], check=True, capture_output=True)
    runpath = ["$ORIGIN"]
    libdir = sysconfig.get_config_var("LIBDIR")
    if libdir and (Path(libdir) / soname).exists():
        runpath.append(libdir)
    subprocess.run([patchelf, "--set-rpath", ":".join(runpath), str(path)], check=True, capture_output=True)


def repack_fmu(folder, fmu_path) -> Path:
    """Zip the unpacked FMU in ``folder`` as ``fmu_path`` (replaced atomically); returns ``fmu_path``."""
    folder, fmu_path = Path(folder), Path(fmu_path)
    tmp = fmu_path.with_name(fmu_path.name + ".part")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                z.write(path, path.relative_to(folder).as_posix())
    os.replace(tmp, fmu_path)
    return fmu_path


def patch_fmu(fmu_path) -> Path:
    """:func:`patch_linux_binary` on the ``linux64`` library of a pythonfmu-built ``.fmu``, in place.

    For FMUs built with pythonfmu directly (the no-op benchmark baselines); ``bogie build-fmus`` patches its
    FMUs through :func:`bogie.cosim.model_description.finish_fmu`.
    """
    fmu_path = Path(fmu_path)
    work = Path(tempfile.mkdtemp(prefix=f"patch_{fmu_path.stem}_"))
    try:
        with zipfile.ZipFile(fmu_path) as z:
            z.extractall(work)
        linux = work / "binaries" / "linux64" / f"{fmu_path.stem}.so"
        if linux.is_file():
            patch_linux_binary(linux)
        return repack_fmu(work, fmu_path)
    finally:
        shutil.rmtree(work, ignore_errors=True)
