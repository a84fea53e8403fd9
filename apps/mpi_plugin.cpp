// The MPI transport of `synthesize --campaign` under mpirun, as a plugin that synthesize loads
// (dlopen) only when a launcher started it with more than one rank: a plain run links no MPI
// and pays none of its start-up. The ABI is C, bytes only; apps/mpi_runtime.cpp is the caller.
// Every function returns 0 on success or the MPI error code (MPI's default handler aborts the
// job on most errors before that).

#include <mpi.h>

#include <time.h>

#include <cstddef>
#include <cstdlib>

namespace {

// Waits for a request without spinning: Open MPI's blocking calls poll at full speed, and a
// rank waiting in the broadcast while rank 0 designs and verifies K* (seconds to minutes) would
// take a core from it. 0.2 ms sleeps cost nothing next to a draw (~0.1-1 s).
int wait_idle(MPI_Request* r) {
  int done = 0;
  for (;;) {
    if (const int rc = MPI_Test(r, &done, MPI_STATUS_IGNORE); rc != MPI_SUCCESS) return rc;
    if (done) return MPI_SUCCESS;
    const timespec ts{0, 200000};
    nanosleep(&ts, nullptr);
  }
}

}  // namespace

extern "C" {

// Also the number of ranks on this node (`local_size`), to share its cores among them. The
// draws run on threads of their own while only the main thread calls MPI: FUNNELED.
int ccs_mpi_init(int* rank, int* size, int* local_size) {
  int initialized = 0;
  MPI_Initialized(&initialized);
  if (!initialized) {
    int provided = MPI_THREAD_SINGLE;
    if (const int rc = MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
        rc != MPI_SUCCESS)
      return rc;
    if (provided < MPI_THREAD_FUNNELED) return MPI_ERR_OTHER;
  }
  MPI_Comm_rank(MPI_COMM_WORLD, rank);
  MPI_Comm_size(MPI_COMM_WORLD, size);
  MPI_Comm node;
  if (const int rc =
          MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, *rank, MPI_INFO_NULL, &node);
      rc != MPI_SUCCESS)
    return rc;
  MPI_Comm_size(node, local_size);
  return MPI_Comm_free(&node);
}

// Rank 0's n bytes at `data` to every rank: first the size (call with data == nullptr on the
// other ranks to learn n), then the bytes.
int ccs_mpi_bcast_size(long long* n) {
  MPI_Request r;
  if (const int rc = MPI_Ibcast(n, 1, MPI_LONG_LONG, 0, MPI_COMM_WORLD, &r); rc != MPI_SUCCESS)
    return rc;
  return wait_idle(&r);
}

int ccs_mpi_bcast_bytes(char* data, long long n) {
  // In chunks below INT_MAX, MPI's count type.
  constexpr long long kChunk = 1LL << 30;
  for (long long off = 0; off < n; off += kChunk) {
    const int c = static_cast<int>(n - off < kChunk ? n - off : kChunk);
    if (const int rc = MPI_Bcast(data + off, c, MPI_BYTE, 0, MPI_COMM_WORLD); rc != MPI_SUCCESS)
      return rc;
  }
  return MPI_SUCCESS;
}

// Every rank's byte count to rank 0 (`counts` has `size` entries there; ignored elsewhere).
int ccs_mpi_gather_sizes(long long n, long long* counts) {
  MPI_Request r;
  if (const int rc =
          MPI_Igather(&n, 1, MPI_LONG_LONG, counts, 1, MPI_LONG_LONG, 0, MPI_COMM_WORLD, &r);
      rc != MPI_SUCCESS)
    return rc;
  return wait_idle(&r);
}

// Every rank's bytes to rank 0, concatenated in rank order into `out` (rank 0: the sum of
// `counts`, from ccs_mpi_gather_sizes). The total must stay below 2 GiB (MPI's int counts and
// displacements): the caller checks it on every rank before calling.
int ccs_mpi_gather_bytes(const char* data, long long n, char* out, const long long* counts) {
  int rank = 0, size = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  // malloc, not std::vector: the plugin needs no C++ runtime (synthesize links its own
  // statically, and no exception may cross this C interface).
  int* c = nullptr;
  int* displ = nullptr;
  if (rank == 0) {
    c = static_cast<int*>(std::malloc(sizeof(int) * static_cast<std::size_t>(size)));
    displ = static_cast<int*>(std::malloc(sizeof(int) * static_cast<std::size_t>(size)));
    if (!c || !displ) {
      std::free(c);
      std::free(displ);
      return MPI_ERR_NO_MEM;
    }
    long long off = 0;
    for (int r = 0; r < size; ++r) {
      c[r] = static_cast<int>(counts[r]);
      displ[r] = static_cast<int>(off);
      off += counts[r];
    }
  }
  const int rc =
      MPI_Gatherv(data, static_cast<int>(n), MPI_BYTE, out, c, displ, MPI_BYTE, 0, MPI_COMM_WORLD);
  std::free(c);
  std::free(displ);
  return rc;
}

int ccs_mpi_finalize() {
  int finalized = 0;
  MPI_Finalized(&finalized);
  return finalized ? MPI_SUCCESS : MPI_Finalize();
}

}  // extern "C"
