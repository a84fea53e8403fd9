// LAPACK's and SLICOT's illegal-argument handler is the project's (plant_models/lapack_errors.cpp):
// the routine returns INFO < 0 to its caller and the process goes on. The reference XERBLA
// prints and executes Fortran STOP, which ends the process with status 0, so each call is made
// in a child that must come back from it and exit with a status of its own.

#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstddef>

extern "C" {
void dgesv_(const int* n, const int* nrhs, double* a, const int* lda, int* ipiv, double* b,
            const int* ldb, int* info);
void tb01id_(const char* job, const int* n, const int* m, const int* p, double* maxred, double* a,
             const int* lda, double* b, const int* ldb, double* c, const int* ldc, double* scale,
             int* info, std::size_t job_len);
}

namespace {

// The exit status of a child that runs f() and exits with its result.
template <class F>
int in_child(F f) {
  const pid_t child = ::fork();
  if (child < 0) return -1;
  if (child == 0) ::_exit(f());
  int status = 0;
  if (::waitpid(child, &status, 0) != child || !WIFEXITED(status)) return -1;
  return WEXITSTATUS(status);
}

}  // namespace

TEST_CASE(
    "an illegal argument to LAPACK returns INFO = -k to the caller instead of stopping the "
    "process") {
  CHECK(in_child([] {
          const int n = -1, nrhs = 1, ld = 1;  // N < 0: argument 1
          double a = 1.0, b = 1.0;
          int ipiv = 0, info = 0;
          dgesv_(&n, &nrhs, &a, &ld, &ipiv, &b, &ld, &info);
          if (info != -1) return 1;
          // A valid call afterwards works.
          const int one = 1;
          a = 2.0, b = 4.0;
          dgesv_(&one, &nrhs, &a, &ld, &ipiv, &b, &ld, &info);
          return info == 0 && b == 2.0 ? 42 : 2;
        }) == 42);
}

TEST_CASE(
    "an illegal argument to SLICOT returns INFO = -k to the caller instead of stopping the "
    "process") {
  CHECK(in_child([] {
          const int n = 1, m = 1, p = 1, ld = 1;
          double maxred = 0.0, a = 1.0, b = 1.0, c = 1.0, scale = 0.0;
          int info = 0;
          tb01id_("X", &n, &m, &p, &maxred, &a, &ld, &b, &ld, &c, &ld, &scale, &info, 1);  // JOB
          return info == -1 ? 42 : 1;
        }) == 42);
}
