// _gfortran_concat_string, the one routine of the Fortran runtime that the linked BLAS, LAPACK and
// SLICOT objects call (SLICOT's MB03XP, under AB13DD's Hamiltonian eigenvalues, joins the option
// strings it passes to ILAENV: `JOB // COMPQ // COMPZ`), so that the executables need none of
// libgfortran.a.
//
// Why: in libgfortran.a this routine shares an object with the allocating string intrinsics, whose
// error path pulls the whole Fortran I/O runtime in, and with it libquadmath's printf support. That
// object's constructor registers a printf modifier for __float128 (register_printf_modifier), and
// once any printf hook is registered glibc formats every printf of the process on its slow,
// positional path, PLplot's SVG output included: 4 M instructions of the paper's case, about
// 0.3 ms of its wall time (BENCHMARKS.md), spent for a Fortran WRITE no routine here executes.
// libgfortran's own constructor (its units, its environment variables) goes with it.
//
// The semantics are gfortran's (libgfortran/intrinsics/string_intrinsics_inc.c, concat_string): the
// destination is filled with s1, then s2, truncated to destlen and blank-padded. The lengths are
// gfc_charlen_type, size_t since GCC 8. tests/plant_models/test_fortran_strings.cpp compares this
// definition with libgfortran.so's on every length combination up to 12.
//
// Nothing refers to this file: LINKER:--undefined=_gfortran_concat_string on the executables that
// link ccs_plant_models (CMakeLists.txt) makes the linker take it from that archive before the
// Fortran runtime is searched. If another routine of the runtime is ever needed, the linker takes
// it from libgfortran.a, still on the link line; if that object holds concat_string too, the link
// fails with a duplicate definition instead of silently mixing the two.

#include <cstddef>
#include <cstring>

extern "C" void _gfortran_concat_string(std::size_t destlen, char* dest, std::size_t len1,
                                        const char* s1, std::size_t len2, const char* s2) {
  if (len1 >= destlen) {
    std::memcpy(dest, s1, destlen);
    return;
  }
  std::memcpy(dest, s1, len1);
  dest += len1;
  destlen -= len1;
  if (len2 >= destlen) {
    std::memcpy(dest, s2, destlen);
    return;
  }
  std::memcpy(dest, s2, len2);
  std::memset(dest + len2, ' ', destlen - len2);
}
