#pragma once
// MPI for `synthesize --campaign` under a launcher (mpirun -n K): loads the plugin
// libccs_mpi.so (apps/mpi_plugin.cpp) when the environment says this process is one of K > 1
// ranks, else is a single-process runtime with rank 0 of 1 and no MPI at all.

#include <string>
#include <vector>

namespace ccs_app {

class MpiRuntime {
 public:
  /// Rank 0 of 1 unless OMPI_COMM_WORLD_SIZE, PMIX_SIZE or PMI_SIZE says > 1; then the plugin
  /// is loaded (CCS_MPI_PLUGIN, else libccs_mpi.so beside the executable) and MPI initialized.
  /// @throws ccs::InputError if more ranks are launched but the plugin cannot be loaded.
  static MpiRuntime from_environment();
  MpiRuntime(MpiRuntime&&) noexcept;
  MpiRuntime& operator=(MpiRuntime&&) = delete;
  MpiRuntime(const MpiRuntime&) = delete;
  ~MpiRuntime();  // MPI_Finalize

  [[nodiscard]] int rank() const { return rank_; }
  [[nodiscard]] int size() const { return size_; }
  /// Ranks on this node (MPI_Comm_split_type, shared memory), 1 without MPI: to share its cores.
  [[nodiscard]] int local_size() const { return local_size_; }

  /// Rank 0's `bytes` to every rank (collective).
  void broadcast(std::string& bytes) const;
  /// Every rank's `bytes` to rank 0, in rank order (collective; empty on the other ranks).
  [[nodiscard]] std::vector<std::string> gather(const std::string& bytes) const;

 private:
  MpiRuntime() = default;
  void* handle_ = nullptr;
  int rank_ = 0, size_ = 1, local_size_ = 1;
};

}  // namespace ccs_app
