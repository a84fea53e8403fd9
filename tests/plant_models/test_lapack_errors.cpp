// An illegal argument to a BLAS, LAPACK or SLICOT routine throws InternalError naming the
// routine and the argument (plant_models/lapack_errors.cpp), from inside the Fortran frames. The
// reference XERBLA prints and executes Fortran STOP, which ends the process with status 0, so
// each call is made in a child that must come back with the exception and exit with a status of
// its own.

#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstddef>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "plant_models/errors.h"

extern "C" {
void dgesv_(const int* n, const int* nrhs, double* a, const int* lda, int* ipiv, double* b,
            const int* ldb, int* info);
void dgemm_(const char* transa, const char* transb, const int* m, const int* n, const int* k,
            const double* alpha, const double* a, const int* lda, const double* b, const int* ldb,
            const double* beta, double* c, const int* ldc, std::size_t, std::size_t);
void tb01id_(const char* job, const int* n, const int* m, const int* p, double* maxred, double* a,
             const int* lda, double* b, const int* ldb, double* c, const int* ldc, double* scale,
             int* info, std::size_t job_len);
}

// No fallback that catches NumericalError or std::runtime_error (another strategy, a note in the
// report) can take an illegal argument for a numerical outcome.
static_assert(!std::is_base_of_v<std::runtime_error, ccs::InternalError>);
static_assert(std::is_base_of_v<std::exception, ccs::InternalError>);  // the CLI's exit 3

namespace {

// In a child: f() must throw InternalError whose message holds `expected`; then a valid LAPACK
// call must still work. The child's exit status: 42 if so, another value otherwise.
template <class F>
int in_child(F f, const std::string& expected) {
  const pid_t child = ::fork();
  if (child < 0) return -1;
  if (child == 0) {
    int status = 1;  // came back without an exception
    try {
      f();
    } catch (const ccs::InternalError& e) {
      status = std::string(e.what()).find(expected) != std::string::npos ? 0 : 2;
    } catch (...) {
      status = 3;
    }
    if (status == 0) {
      const int one = 1, ld = 1;
      double a = 2.0, b = 4.0;
      int ipiv = 0, info = -7;
      dgesv_(&one, &one, &a, &ld, &ipiv, &b, &ld, &info);
      status = info == 0 && b == 2.0 ? 42 : 4;
    }
    ::_exit(status);
  }
  int status = 0;
  if (::waitpid(child, &status, 0) != child || !WIFEXITED(status)) return -1;
  return WEXITSTATUS(status);
}

}  // namespace

TEST_CASE(
    "an illegal argument to LAPACK throws InternalError naming the routine instead of "
    "stopping the process") {
  CHECK(in_child(
            [] {
              const int n = -1, nrhs = 1, ld = 1;  // N < 0: argument 1
              double a = 1.0, b = 1.0;
              int ipiv = 0, info = 0;
              dgesv_(&n, &nrhs, &a, &ld, &ipiv, &b, &ld, &info);
            },
            "routine DGESV: argument 1 has an illegal value") == 42);
}

TEST_CASE("an illegal argument to BLAS, which has no INFO to return, throws InternalError") {
  CHECK(in_child(
            [] {
              const int m = 1, n = 1, k = 1, ld = 1;
              const double alpha = 1.0, beta = 0.0, a = 1.0, b = 1.0;
              double c = 0.0;
              dgemm_("X", "N", &m, &n, &k, &alpha, &a, &ld, &b, &ld, &beta, &c, &ld, 1, 1);
            },
            "routine DGEMM: argument 1 has an illegal value") == 42);
}

TEST_CASE("an illegal argument to SLICOT throws InternalError naming the routine") {
  CHECK(in_child(
            [] {
              const int n = 1, m = 1, p = 1, ld = 1;
              double maxred = 0.0, a = 1.0, b = 1.0, c = 1.0, scale = 0.0;
              int info = 0;
              tb01id_("X", &n, &m, &p, &maxred, &a, &ld, &b, &ld, &c, &ld, &scale, &info, 1);
            },
            "routine TB01ID: argument 1 has an illegal value") == 42);
}
