// synthesize SPEC: from a design spec file to a verified convex-combination controller.
//
// Exit codes (documented in the README and --help):
//   0  a design (K*) meets every spec, by exact evaluation, its sampled loop at the servo rate
//      is stable, and it passes the [verification] (if the spec has one)
//   1  otherwise (no design meets the specs, K* too fast for the servo, verification failed or
//      refused, a [campaign] whose pass rate's lower confidence bound is below min_pass_rate);
//      the report is still written and says why
//   2  bad input (spec file, arguments); nothing is written
//   3  numerical failure (a solver result failed its own check) or an internal error; nothing is
//      written

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include <cstdio>
#include <exception>
#include <filesystem>
#include <future>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "apps/mpi_runtime.h"
#include "plant_models/errors.h"
#include "reports/reports.h"
#include "specs/spec_file.h"
#include "support/heap_pages.h"
#include "support/program_pages.h"
#include "synthesis/campaign.h"
#include "synthesis/design.h"
#include "synthesis/verify.h"

#include <dlfcn.h>
#include <unistd.h>
#include <chrono>
#include <cstring>
#include <optional>
#include <system_error>
#include <thread>

extern const char* const
    kEmbeddedDefaultSpec;  // examples/mmt_3pprs_generated.toml, embedded at build time

namespace {

constexpr int kExitMeets = 0;
constexpr int kExitUnmet = 1;
constexpr int kExitBadInput = 2;
constexpr int kExitNumerical = 3;

namespace fs = std::filesystem;

// SPEC must be a file: a folder would otherwise be read as an empty spec and reported as a
// missing [design] table, and a FIFO or device could block or never end. A path that does not
// exist is left to the loader, which names it ("cannot open").
void check_spec_path(const std::string& path) {
  std::error_code ec;
  const fs::file_status st = fs::status(path, ec);
  if (ec || !fs::exists(st)) return;
  if (fs::is_directory(st))
    throw ccs::InputError(fmt::format("{}: is a directory, not a spec file", path));
  if (!fs::is_regular_file(st))
    throw ccs::InputError(fmt::format("{}: is not a regular file (a spec file is expected)", path));
}

// The output folder: -o, else [outputs].directory, else out/<design name>. Only the last comes
// from a name rather than a path the user typed, so only it must stay a folder inside out/: a
// name like ".." or "a/../.." would otherwise write (and replace an earlier design's files)
// in the working directory or above it. The file system root is refused for every source.
std::string output_directory(const ccs::SpecFile& spec, const std::string& out_dir) {
  if (!out_dir.empty()) return out_dir;
  if (!spec.output_directory.empty()) return spec.output_directory;
  const std::string dir = "out/" + spec.design_name;
  const fs::path normal = fs::path(dir).lexically_normal();  // "out/.." -> "."
  const fs::path rel = normal.lexically_relative("out");
  const bool inside =
      !normal.is_absolute() && !rel.empty() && *rel.begin() != "." && *rel.begin() != "..";
  if (!inside)
    throw ccs::InputError(fmt::format(
        "{}: the design name '{}' gives the output folder '{}', which resolves to '{}', not a "
        "folder inside out/; rename the design or choose the folder with -o DIR",
        spec.path, spec.design_name, dir, normal.string()));
  return dir;
}

}  // namespace

namespace {

// When the system BLAS (a Debian alternative) is OpenBLAS, its thread pool's idle threads spin
// in sched_yield and doubled the CPU time of a design (measured in review: 118 ms CPU on a 70 ms
// wall, 64 ms with OPENBLAS_NUM_THREADS=1); the matrices here are far too small for threads.
// Looked up at run time, so no BLAS is linked for it; the reference BLAS has no such symbol.
// --json: an error as the summary a script reads (the message also went to stderr).
void print_json_error(int code, const char* what) {
  std::printf("%s\n", nlohmann::json{{"exit_code", code}, {"error", what}}.dump(2).c_str());
}

void use_one_blas_thread() {
  using SetThreads = void (*)(int);
  if (void* f = dlsym(RTLD_DEFAULT, "openblas_set_num_threads")) reinterpret_cast<SetThreads>(f)(1);
}

// --campaign N (ccs::set_campaign_draws), its errors named after the option.
void apply_campaign_option(ccs::SpecFile& spec, int draws) {
  try {
    ccs::set_campaign_draws(spec, draws);
  } catch (const ccs::InputError& e) {
    throw ccs::InputError(fmt::format("--campaign: {}", e.what()));
  }
}

// What rank 0 sends every rank of an MPI campaign: the spec's path and text as length-prefixed
// raw bytes (a spec is any bytes the loader took, not necessarily JSON-safe text), then a JSON
// object with the number of draws and K* as it runs (row-major arrays; nlohmann's numbers
// round-trip exactly). "none": no campaign, the other ranks end at once.
std::string campaign_message(const ccs::SpecFile& spec,
                             const std::vector<ccs::CampaignController>& controllers) {
  const auto rows = [](const Eigen::MatrixXd& M) {
    std::vector<double> v;
    for (Eigen::Index i = 0; i < M.rows(); ++i)
      for (Eigen::Index j = 0; j < M.cols(); ++j) v.push_back(M(i, j));
    return v;
  };
  nlohmann::json j;
  j["draws"] = spec.campaign->draws;
  nlohmann::json laws = nlohmann::json::array();
  for (const ccs::CampaignController& c : controllers) {
    const ccs::DiscreteController& k = c.law;
    laws.push_back({{"nx", k.n_states()},
                    {"Ad", rows(k.Ad)},
                    {"Bd", rows(k.Bd)},
                    {"Cd", rows(k.Cd)},
                    {"Dd", rows(k.Dd)},
                    {"sample_time", k.sample_time}});
  }
  j["laws"] = std::move(laws);
  std::string msg = "CCS1";
  std::vector<std::string> parts = {spec.path, spec.text};
  for (const ccs::CampaignController& c : controllers) parts.push_back(c.name);
  j["names"] = controllers.size();
  for (const std::string& part : parts) {
    msg += fmt::format("{}:", part.size());
    msg += part;
  }
  return msg + j.dump();
}

struct CampaignJob {
  ccs::SpecFile spec;
  std::vector<ccs::DiscreteController> laws;  // K* first
  std::vector<std::string> compared_names;    // the others' names
};

CampaignJob decode_campaign(const std::string& msg) {
  std::size_t pos = 4;
  if (msg.compare(0, 4, "CCS1") != 0) throw ccs::NumericalError("MPI campaign: a garbled message");
  const auto part = [&] {
    const std::size_t colon = msg.find(':', pos);
    if (colon == std::string::npos) throw ccs::NumericalError("MPI campaign: a garbled message");
    const std::size_t n = std::stoull(msg.substr(pos, colon - pos));
    std::string out = msg.substr(colon + 1, n);
    pos = colon + 1 + n;
    return out;
  };
  const std::string path = part(), text = part();
  // The controllers' names come before the JSON; their count is in it, so read names lazily:
  // every name is "<len>:<bytes>", and the JSON starts with '{'.
  std::vector<std::string> names;
  while (pos < msg.size() && msg[pos] != '{') names.push_back(part());
  const nlohmann::json j = nlohmann::json::parse(msg.substr(pos));
  if (j.at("names").get<std::size_t>() != names.size() || names.empty())
    throw ccs::NumericalError("MPI campaign: a garbled message (controller names)");
  CampaignJob job{ccs::parse_spec(text, path), {}, {}};
  apply_campaign_option(job.spec, j.at("draws").get<int>());
  for (const auto& l : j.at("laws")) {
    const auto v = [&](const char* key) { return l.at(key).get<std::vector<double>>(); };
    const std::vector<double> A = v("Ad"), B = v("Bd"), C = v("Cd"), D = v("Dd");
    job.laws.push_back(ccs::DiscreteController::from_arrays(l.at("nx").get<int>(), 3, 6, A.data(),
                                                            B.data(), C.data(), D.data(),
                                                            l.at("sample_time").get<double>()));
  }
  if (job.laws.size() != names.size())
    throw ccs::NumericalError("MPI campaign: a garbled message (controllers)");
  job.compared_names.assign(names.begin() + 1, names.end());
  return job;
}

// This rank's share of the draws: i = rank, rank + size, ... (every rank knows the split).
std::vector<std::int64_t> rank_indices(const ccs_app::MpiRuntime& mpi, int draws) {
  std::vector<std::int64_t> idx;
  for (std::int64_t i = mpi.rank(); i < draws; i += mpi.size()) idx.push_back(i);
  return idx;
}

// Threads per rank: the spec's, else this node's cores shared by its ranks.
int rank_threads(const ccs_app::MpiRuntime& mpi, const ccs::CampaignSpec& c) {
  if (c.threads > 0) return c.threads;
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  return std::max(1, cores / mpi.local_size());
}

// The gathered replies stay below MPI's 2 GiB of int counts: 8 bytes x (10 fields + 20 drawn
// values) per draw (synthesis/campaign.cpp pack) at most kMaxCampaignDraws times, plus a byte
// per rank.
static_assert(8LL * 30 * ccs::kMaxCampaignDraws < (1LL << 30),
              "the campaign's MPI gather could exceed 2 GiB");

// A rank's reply: "D" + its draws packed as doubles, or "E" + the kind of error ('I' bad input,
// 'N' numerical, 'X' other) + its message, so that rank 0 exits as a one-process run would.
std::string error_reply(int rank, std::exception_ptr e) {
  try {
    std::rethrow_exception(e);
  } catch (const ccs::InputError& x) {
    return fmt::format("EIrank {}: {}", rank, x.what());
  } catch (const ccs::NumericalError& x) {
    return fmt::format("ENrank {}: {}", rank, x.what());
  } catch (const std::exception& x) {
    return fmt::format("EXrank {}: {}", rank, x.what());
  } catch (...) {
    return fmt::format("EXrank {}: an unknown exception", rank);
  }
}

[[noreturn]] void rethrow_reply(const std::string& r) {
  const std::string what = r.size() > 2 ? r.substr(2) : "a rank sent nothing";
  if (r.size() > 1 && r[1] == 'I') throw ccs::InputError(what);
  if (r.size() > 1 && r[1] == 'N') throw ccs::NumericalError(what);
  throw std::runtime_error(what);
}

std::string draws_reply(const std::vector<ccs::CampaignDraw>& draws) {
  const std::vector<double> b = ccs::pack(draws);
  std::string s = "D";
  s.append(reinterpret_cast<const char*>(b.data()), b.size() * sizeof(double));
  return s;
}

// Ranks > 0: wait for rank 0's message, run this rank's draws, send them back. Errors go to
// rank 0, which reports them; the exit code of the job is rank 0's.
int campaign_worker(const ccs_app::MpiRuntime& mpi) {
  std::string msg;
  mpi.broadcast(msg);
  if (msg == "none") return 0;
  std::string reply;
  try {
    const CampaignJob job = decode_campaign(msg);
    reply = draws_reply(ccs::run_campaign_draws(job.spec, job.laws,
                                                rank_indices(mpi, job.spec.campaign->draws),
                                                rank_threads(mpi, *job.spec.campaign)));
  } catch (...) {
    reply = error_reply(mpi.rank(), std::current_exception());
  }
  (void)mpi.gather(reply);
  return 0;
}

// Rank 0: the campaign over every rank (one rank: this process alone), summarized.
ccs::CampaignResult run_campaign_ranks(
    const ccs_app::MpiRuntime& mpi, const std::string& msg,
    const std::function<void(std::size_t, std::size_t)>& progress) {
  // Rank 0 runs the decoded job too, so that every rank simulates the same numbers.
  std::string reply;
  std::exception_ptr local_error;
  std::optional<CampaignJob> job;
  try {
    job = decode_campaign(msg);
    reply = draws_reply(ccs::run_campaign_draws(job->spec, job->laws,
                                                rank_indices(mpi, job->spec.campaign->draws),
                                                rank_threads(mpi, *job->spec.campaign), progress));
  } catch (...) {
    local_error = std::current_exception();
  }
  const std::vector<std::string> replies = mpi.gather(local_error ? std::string("EX") : reply);
  // Rank 0's own error first, else the first failing rank's, as its own kind.
  if (local_error) std::rethrow_exception(local_error);
  for (const std::string& r : replies)
    if (r.empty() || r[0] != 'D') rethrow_reply(r);
  std::vector<ccs::CampaignDraw> all;
  const std::size_t n_values = ccs::campaign_parameters(job->spec).size();
  for (const std::string& r : replies) {
    std::vector<double> b((r.size() - 1) / sizeof(double));
    // A rank with no draws (more ranks than draws) replies with none: b is empty and its data()
    // may be null, which memcpy must not get even for 0 bytes (UBSan, mpirun -n 3, 2 draws).
    if (!b.empty()) std::memcpy(b.data(), r.data() + 1, b.size() * sizeof(double));
    const auto d = ccs::unpack(b, n_values, job->compared_names.size());
    all.insert(all.end(), d.begin(), d.end());
  }
  return ccs::summarize_campaign(job->spec, std::move(all), job->compared_names);
}

// Rank 0 sends the campaign message exactly once, also when it stops early (then "none"), so
// that no rank waits for ever.
struct CampaignBroadcast {
  const ccs_app::MpiRuntime& mpi;
  bool sent = false;
  void send(std::string& msg) {
    sent = true;
    mpi.broadcast(msg);
  }
  ~CampaignBroadcast() {
    if (sent || mpi.size() == 1) return;
    std::string none = "none";
    try {
      mpi.broadcast(none);
    } catch (...) {
    }
  }
};

}  // namespace

int main(int argc, char** argv) {
  use_one_blas_thread();
  CLI::App app{
      "synthesize: convex-combination controller synthesis (Le, Mills, Benhabib, Robotica).\n"
      "Reads a TOML design spec, builds the generalized plant, the sample controllers, the six\n"
      "(or any) convex closed-loop specs, solves the LP for the convex weights lambda, recovers\n"
      "K* through the R parameterization, checks it exactly and writes report.md, design.json,\n"
      "gains.json and gains.h.\n\n"
      "Exit codes: 0 K* meets every spec (and passes the [verification], if any); 1 no design\n"
      "meets them or the nonlinear verification fails (report still written);\n"
      "2 bad input (nothing written); 3 numerical failure (nothing written).",
      "synthesize"};
  std::string spec_path;
  std::string out_dir;
  bool check_only = false, quiet = false, version = false, no_verify = false;
  bool progress = false, json_summary = false;
  int campaign_draws = 0;
  app.add_option(
      "SPEC", spec_path,
      "design spec file (TOML); without it the embedded default examples/mmt_3pprs_generated.toml");
  app.add_option("-o,--output", out_dir,
                 "output folder (default: [outputs].directory, else out/<design name>)");
  app.add_flag("--check", check_only, "validate the spec file and exit (0 valid, 2 invalid)");
  app.add_flag("--quiet", quiet, "print nothing but errors");
  app.add_flag("--progress", progress,
               "report progress on stderr even when it is not a terminal (plain lines, every 5 "
               "%, for logs); on a terminal it is shown anyway; nothing with --quiet");
  app.add_flag("--json", json_summary,
               "print a JSON summary (verdict, exit code, lambda, verification, output paths) on "
               "stdout instead of the text lines; errors too, as {\"exit_code\", \"error\"}");
  app.add_flag("--no-verify", no_verify,
               "skip the nonlinear verification even if the spec has [verification]");
  app.add_option("--campaign", campaign_draws,
                 "run a Monte-Carlo campaign of N drawn machines after the verification (the "
                 "spec's [campaign], or its defaults); under mpirun -n K the draws are split over "
                 "the K ranks and rank 0 writes the one report")
      ->check(CLI::Range(1, ccs::kMaxCampaignDraws));
  app.add_flag("--version", version, "print the version and exit");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : kExitBadInput;
  }
  if (version) {
    std::printf("synthesize %s\n", CCS_VERSION);
    return 0;
  }
  // Before any thread (MPI's included: support/heap_pages.h), and only for a run that designs:
  // --help, --version and --check would pay the program's pages (~0.2 ms) and the heap's huge
  // page (its collapse, ~0.4 ms, and 2 MB) for nothing.
  if (!check_only) {
    (void)ccs::populate_program_image();
    (void)ccs::use_huge_page_heaps();
  }
  std::optional<ccs_app::MpiRuntime> mpi;
  try {
    mpi.emplace(ccs_app::MpiRuntime::from_environment());
  } catch (const ccs::InputError& e) {
    std::fprintf(stderr, "synthesize: error: %s\n", e.what());
    return kExitBadInput;
  }
  if (mpi->rank() > 0) {
    try {
      return campaign_worker(*mpi);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "synthesize (rank %d): %s\n", mpi->rank(), e.what());
      return kExitNumerical;
    }
  }
  // PLplot's start-up on the other core, which is idle while the spec is read and checked (about
  // 2 ms: BENCHMARKS.md), then while the design runs: the figures' thread loads the library at
  // once, and once the spec is checked and asks for figures it warms up the driver and its
  // tables; it then draws the figures. The worker pool starts first, since a thread created
  // during the library's dlopen() waits for it (synthesis/worker_pool.cpp). The thread is idle
  // on every way out of main, so that nothing runs on it while static objects are destroyed.
  struct FiguresIdleAtExit {
    ~FiguresIdleAtExit() { ccs::wait_for_figure_thread(); }
  } figures_idle_at_exit;
  if (!check_only) {
    ccs::start_worker_threads();
    ccs::start_figure_thread();
  }
  CampaignBroadcast campaign_broadcast{*mpi};
  try {
    if (!spec_path.empty()) check_spec_path(spec_path);
    ccs::SpecFile spec =
        spec_path.empty()
            ? ccs::parse_spec(kEmbeddedDefaultSpec, "examples/mmt_3pprs_generated.toml (embedded)")
            : ccs::load_spec_file(spec_path);
    if (campaign_draws > 0 && no_verify)
      throw ccs::InputError(
          "--campaign runs K* on the nonlinear machine after the verification; it cannot run "
          "with --no-verify (drop one of them)");
    if (campaign_draws > 0) apply_campaign_option(spec, campaign_draws);
    // Checked before the design runs, so that a bad folder fails at once and writes nothing.
    const std::string directory = output_directory(spec, out_dir);
    ccs::check_output_directory(directory);
    // Every error that depends only on the spec (LQR weights, ill-posed or non-finite loops, H2
    // on a map with feedthrough, the verification budget) is found here, located, so that
    // --check refuses what the design would refuse.
    ccs::validate_design_inputs(spec);
    if (check_only) {
      if (!quiet) std::printf("%s: valid spec '%s'\n", spec.path.c_str(), spec.design_name.c_str());
      return 0;
    }
    // Progress on stderr, for the searches of the design and for the verification: on a
    // terminal one line redrawn at most every 0.1 s; with --progress elsewhere (a log), a
    // plain line at every 5 % and at the end; nothing with --quiet.
    const bool terminal = !quiet && ::isatty(2);
    const bool show = terminal || (progress && !quiet);
    const auto progress_line = [show, terminal](const char* stage) {
      const auto t0 = std::chrono::steady_clock::now();
      return [show, terminal, stage, t0, last = -1.0, last_step = -1, last_f = 0.0](
                 double f, const std::string& what) mutable {
        if (!show) return;
        if (f < last_f) last_step = -1;  // a new phase (the structured search after generation)
        last_f = f;
        const double s =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        if (terminal) {
          if (f < 1.0 && s - last < 0.1) return;
          last = s;
          std::fprintf(stderr, "\r%s: %3.0f %% %-44s (%.1f s)", stage, 100.0 * f, what.c_str(), s);
          if (f >= 1.0) std::fprintf(stderr, "\n");
          return;
        }
        const int step = f >= 1.0 ? 20 : static_cast<int>(20.0 * f);
        if (step <= last_step) return;
        last_step = step;
        std::fprintf(stderr, "%s: %3.0f %% %s (%.1f s)\n", stage, 100.0 * f, what.c_str(), s);
        std::fflush(stderr);
      };
    };
    // After every check of the spec, so that a bad one exits at once (and PLplot's own fatal
    // errors cannot come before the spec's).
    if (spec.figures) ccs::warm_up_figures();
    // The verification's reference, read on a thread of its own while the design runs: the
    // design leaves a core idle for about half its time, and the read takes 20-170 ms (most of
    // it the first touch of 100 MB), which the verification would otherwise wait for.
    std::future<std::shared_ptr<const ccs::ReferenceTicks>> reference;
    if (spec.verification && !no_verify)
      reference = std::async(std::launch::async, [&spec] {
        ccs::back_thread_heap_with_huge_page();  // as every thread the program starts
        return ccs::verification_reference(spec);
      });
    const bool searches = spec.generation.enabled || spec.structured.enabled;
    const ccs::DesignResult result = ccs::run_design(
        spec, searches && show ? ccs::ProgressFn(progress_line("design")) : ccs::ProgressFn());
    if (searches && terminal) std::fprintf(stderr, "\n");
    // PLplot missing from the installation is found before the long verification, not after.
    if (spec.figures && spec.verification && !no_verify) ccs::require_figures();
    std::optional<ccs::VerificationReport> verification;
    if (spec.verification && !no_verify)
      verification =
          ccs::verify_design(spec, result, progress_line("verification"), reference.get());
    // The campaign needs a simulated K*: not after a refused or impossible verification.
    if (verification && ccs::campaign_follows(spec, *verification)) {
      std::string msg = campaign_message(spec, ccs::campaign_controllers(spec, result));
      campaign_broadcast.send(msg);
      auto line = progress_line("campaign");
      verification->campaign =
          run_campaign_ranks(*mpi, msg, [&](std::size_t done, std::size_t total) {
            line(static_cast<double>(done) / static_cast<double>(total),
                 mpi->size() > 1
                     ? fmt::format("draw {} of rank 0's {} ({} ranks)", done, total, mpi->size())
                     : fmt::format("draw {} of {}", done, total));
          });
    }
    ccs::OutputOptions options;
    options.directory = directory;
    options.figures = spec.figures;
    options.tool_version = CCS_VERSION;
    std::string cmd = "synthesize";
    for (int i = 1; i < argc; ++i) cmd += std::string(" ") + argv[i];
    options.command_line = cmd;
    const ccs::WrittenOutputs written =
        ccs::write_design_outputs(spec, result, options, verification ? &*verification : nullptr);
    const bool verified =
        !verification || (verification->passed &&
                          (!verification->campaign || verification->campaign->meets_min_pass_rate));
    const int code = result.meets_all && verified ? kExitMeets : kExitUnmet;
    if (json_summary) {
      nlohmann::json j;
      j["exit_code"] = code;
      j["design"] = spec.design_name;
      j["spec_file"] = spec.path;
      j["domain"] = ccs::to_string(spec.domain);
      j["meets_all"] = result.meets_all;
      j["verdict"] = result.verdict;
      nlohmann::json lambda = nlohmann::json::object();
      for (std::size_t i = 0; i < result.samples.size(); ++i)
        if (static_cast<Eigen::Index>(i) < result.combined.lambda.size())
          lambda[result.samples[i].name] = result.combined.lambda(static_cast<Eigen::Index>(i));
      j["lambda"] = std::move(lambda);
      j["verification"] = verification ? nlohmann::json{{"passed", verification->passed},
                                                        {"message", verification->message}}
                                       : nlohmann::json(nullptr);
      j["campaign"] =
          verification && verification->campaign
              ? nlohmann::json{{"passed", verification->campaign->passed},
                               {"draws", verification->campaign->draws.size()},
                               {"pass_rate_interval",
                                {verification->campaign->pass_rate.lower,
                                 verification->campaign->pass_rate.upper}},
                               {"meets_min_pass_rate", verification->campaign->meets_min_pass_rate},
                               {"message", verification->campaign->message}}
              : nlohmann::json(nullptr);
      j["notes"] = result.notes;
      j["output_directory"] = written.directory;
      j["files"] = written.files;
      std::printf("%s\n", j.dump(2).c_str());
    } else if (!quiet) {
      std::printf("%s\n", result.verdict.c_str());
      if (verification) std::printf("verification: %s\n", verification->message.c_str());
      if (verification && verification->campaign)
        std::printf("campaign: %s\n", verification->campaign->message.c_str());
      std::printf("report: %s/report.md\n", written.directory.c_str());
    }
    return code;
  } catch (const ccs::InputError& e) {
    std::fprintf(stderr, "synthesize: error: %s\n", e.what());
    if (json_summary) print_json_error(kExitBadInput, e.what());
    return kExitBadInput;
  } catch (const ccs::NumericalError& e) {
    std::fprintf(stderr, "synthesize: numerical failure: %s\n", e.what());
    if (json_summary) print_json_error(kExitNumerical, e.what());
    return kExitNumerical;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "synthesize: internal error: %s\n", e.what());
    if (json_summary) print_json_error(kExitNumerical, e.what());
    return kExitNumerical;
  }
}
