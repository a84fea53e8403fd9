#include "apps/mpi_runtime.h"

#include <dlfcn.h>
#include <fmt/format.h>
#include <unistd.h>

#include <climits>
#include <cstdlib>
#include <filesystem>

#include "plant_models/errors.h"

namespace ccs_app {

namespace {

int env_int(const char* name) {
  const char* v = std::getenv(name);
  if (!v || !*v) return 0;
  char* end = nullptr;
  const long x = std::strtol(v, &end, 10);
  return *end == '\0' && x > 0 && x < INT_MAX ? static_cast<int>(x) : 0;
}

template <class F>
F sym(void* h, const char* name) {
  void* f = dlsym(h, name);
  if (!f) throw ccs::InputError(fmt::format("the MPI plugin has no symbol {}", name));
  return reinterpret_cast<F>(f);
}

void check(int rc, const char* what) {
  if (rc != 0) throw ccs::NumericalError(fmt::format("MPI: {} failed (error {})", what, rc));
}

}  // namespace

MpiRuntime MpiRuntime::from_environment() {
  MpiRuntime m;
  int size = env_int("OMPI_COMM_WORLD_SIZE");
  if (size == 0) size = env_int("PMIX_SIZE");
  if (size == 0) size = env_int("PMI_SIZE");
  if (size <= 1) return m;
  std::string path;
  if (const char* p = std::getenv("CCS_MPI_PLUGIN"); p && *p) {
    path = p;
  } else {
    std::error_code ec;
    const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
    path = (ec ? std::filesystem::path(".") : exe.parent_path()) / "libccs_mpi.so";
  }
  // RTLD_GLOBAL: Open MPI's own components, which it dlopens, resolve libmpi's symbols there.
  m.handle_ = dlopen(path.c_str(), RTLD_NOW | RTLD_GLOBAL);
  if (!m.handle_)
    throw ccs::InputError(fmt::format(
        "launched as one of {} MPI ranks, but the MPI plugin {} cannot be loaded ({}); build it "
        "(it needs libopenmpi-dev) or run without mpirun",
        size, path, dlerror()));
  check(
      sym<int (*)(int*, int*, int*)>(m.handle_, "ccs_mpi_init")(&m.rank_, &m.size_, &m.local_size_),
      "MPI_Init_thread (FUNNELED)");
  m.local_size_ = std::max(1, m.local_size_);
  return m;
}

MpiRuntime::MpiRuntime(MpiRuntime&& o) noexcept
    : handle_(o.handle_), rank_(o.rank_), size_(o.size_), local_size_(o.local_size_) {
  o.handle_ = nullptr;
}

MpiRuntime::~MpiRuntime() {
  if (!handle_) return;
  if (void* f = dlsym(handle_, "ccs_mpi_finalize")) reinterpret_cast<int (*)()>(f)();
  // The library stays loaded: Open MPI's atexit handlers may still refer to it.
}

void MpiRuntime::broadcast(std::string& bytes) const {
  if (!handle_) return;
  long long n = static_cast<long long>(bytes.size());
  check(sym<int (*)(long long*)>(handle_, "ccs_mpi_bcast_size")(&n), "MPI_Bcast");
  bytes.resize(static_cast<std::size_t>(n));
  check(sym<int (*)(char*, long long)>(handle_, "ccs_mpi_bcast_bytes")(bytes.data(), n),
        "MPI_Bcast");
}

std::vector<std::string> MpiRuntime::gather(const std::string& bytes) const {
  if (!handle_) return {bytes};
  std::vector<long long> counts(static_cast<std::size_t>(size_), 0);
  const auto n = static_cast<long long>(bytes.size());
  check(sym<int (*)(long long, long long*)>(handle_, "ccs_mpi_gather_sizes")(n, counts.data()),
        "MPI_Gather");
  long long total = 0;
  for (long long c : counts) total += c;
  // The total stays below MPI's 2 GiB by construction (apps/synthesize.cpp static_asserts
  // it for the campaign's draws); a check here could only fail on rank 0, which knows the
  // sizes, and leave the other ranks waiting in the collective.
  std::string all(rank_ == 0 ? static_cast<std::size_t>(total) : 0, '\0');
  check(sym<int (*)(const char*, long long, char*, const long long*)>(
            handle_, "ccs_mpi_gather_bytes")(bytes.data(), n, all.data(), counts.data()),
        "MPI_Gatherv");
  std::vector<std::string> out;
  if (rank_ != 0) return out;
  std::size_t off = 0;
  for (long long c : counts) {
    out.push_back(all.substr(off, static_cast<std::size_t>(c)));
    off += static_cast<std::size_t>(c);
  }
  return out;
}

}  // namespace ccs_app
