// XERBLA, the handler that BLAS, LAPACK and SLICOT routines call on an illegal argument, replaced
// by one that throws InternalError naming the routine and the argument: an illegal argument is
// a bug of the calling code (a dimension or workspace size computed wrongly), and it must end the
// computation loudly, wherever it happens (in a routine this project calls, or in one those call).
// The reference XERBLA prints a line and executes Fortran STOP, which would end synthesize with
// exit status 0, the code for "meets every spec", with nothing written. LAPACK documents XERBLA as
// the routine an installation replaces ("Installers may consider modifying the STOP statement in
// order to call system-specific exception-handling facilities"); R, for one, leaves the Fortran
// frames from its XERBLA with a long jump.
//
// The exception unwinds through the Fortran and C frames of the routines: Debian builds them
// with unwind tables (.eh_frame in every object of liblapack.a, libblas.a, libslicot.a), they hold
// no handler or cleanup, and BLAS, LAPACK and SLICOT keep no state between calls.
//
// Nothing refers to this file: LINKER:--undefined=xerbla_ on the executables that link
// ccs_plant_models (CMakeLists.txt) makes the linker take it from that archive before LAPACK's is
// searched. Not in the Python module: there the process's other LAPACK users (numpy) would meet
// it, and numpy has an XERBLA of its own.

#include <algorithm>
#include <cstddef>
#include <string>

#include "plant_models/errors.h"

// gfortran's calling convention: the routine name by reference (blank-padded), its length
// appended.
extern "C" void xerbla_(const char* srname, const int* info, std::size_t srname_len) {
  std::size_t n = std::min<std::size_t>(srname_len, 32);
  while (n > 0 && srname[n - 1] == ' ') --n;
  throw ccs::InternalError(
      "BLAS/LAPACK/SLICOT routine " + std::string(srname, n) + ": argument " +
      std::to_string(info ? *info : 0) +
      " has an illegal value (a bug in the calling code, not in the input; please report it)");
}
