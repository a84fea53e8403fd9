// XERBLA, the handler LAPACK and SLICOT routines call on an illegal argument, replaced by one
// that returns: the routine then returns INFO = -k to its caller, and every call of this project
// checks INFO and throws NumericalError naming the routine. The reference XERBLA prints a line and
// executes Fortran STOP, which would end synthesize with exit status 0 (the code for "meets every
// spec") and nothing written. LAPACK documents XERBLA as the routine an installation replaces
// ("Installers may consider modifying the STOP statement in order to call system-specific
// exception-handling facilities").
//
// Nothing refers to this file: LINKER:--undefined=xerbla_ on ccs_plant_models (CMakeLists.txt)
// makes the linker take it from this archive before LAPACK's archive is searched; in a program
// that links the shared LAPACK, the program's definition interposes the library's.

#include <cstddef>

// gfortran's calling convention: the routine name by reference, its length appended. noexcept:
// it runs inside Fortran frames, which no C++ exception may cross.
extern "C" void xerbla_(const char* /*srname*/, const int* /*info*/,
                        std::size_t /*srname_len*/) noexcept {}
