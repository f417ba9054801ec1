"""C code generation of the fault-tolerant loop (``ftavc export``) and its ctypes wrapper.

* :func:`generate` -- dependency-free C99 library of a
  :class:`ftavc.runtime.FaultTolerantRuntime` (:mod:`ftavc.export.codegen`);
* :class:`CRuntime` -- the compiled library behind the runtime's step API;
* :func:`closed_loop_record`, :func:`replay` -- input records and their replay
  (:mod:`ftavc.export.record`), used by the self-test vectors and the verification.
"""

from .codegen import PRECISIONS, CompileError, ExportInfo, compile_shared, footprint, generate
from .cruntime import CRuntime
from .record import closed_loop_record, glitch, replay

__all__ = ["PRECISIONS", "CRuntime", "CompileError", "ExportInfo", "closed_loop_record",
           "compile_shared", "footprint", "generate", "glitch", "replay"]
