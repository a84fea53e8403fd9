#pragma once
// Internal: the paper's published Table III (Le, Mills, Benhabib, Robotica, Sec. 4.2), as
// printed: the reference data of the report's comparison section. Columns in the paper's order.

#include <array>

namespace ccs::reports_detail {

enum class PaperColumn { kEffort, kRobust, kContour, kContourVelocity, kLag, kLagVelocity };
inline constexpr int kPaperColumns = 6;
inline constexpr int kPaperSamples = 5;  // K1..K5 of Table II

inline constexpr std::array<const char*, kPaperColumns> kPaperColumnNames = {
    "phi_u (N)",         "phi_ROBUST (-)",  "phi_eps_con (m)",
    "phi_eps_c_d (m/s)", "phi_eps_lag (m)", "phi_eps_l_d (m/s)"};
// The spec names of examples/mmt_3pprs.toml for these columns.
inline constexpr std::array<const char*, kPaperColumns> kPaperSpecNames = {
    "effort", "robust", "contour_position", "contour_velocity", "lag_position", "lag_velocity"};

// Threshold row Psi of Table III (Table I's desired values).
inline constexpr std::array<double, kPaperColumns> kPaperThresholds = {3.46, 1.00, 1e-7,
                                                                       2e-5, 8e-7, 1e-4};

// Rows K1..K5 of Table III.
inline constexpr std::array<std::array<double, kPaperColumns>, kPaperSamples> kPaperSampleValues = {
    {
        {3.461, 0.9489, 1.00e-7, 2.00e-5, 5.00e-7, 1.00e-4},
        {3.468, 0.9827, 0.907e-7, 1.82e-5, 6.68e-7, 1.26e-4},
        {3.456, 0.8391, 1.11e-7, 2.51e-5, 8.31e-7, 1.99e-4},
        {3.522, 0.9654, 0.70e-7, 1.82e-5, 0.997e-7, 5.01e-4},
        {3.408, 0.9575, 1.25e-7, 2.00e-5, 2.00e-7, 0.83e-4},
    }};

// Row K* of Table III.
inline constexpr std::array<double, kPaperColumns> kPaperKStarValues = {3.4521,  0.9750,  0.964e-7,
                                                                        1.91e-5, 5.49e-7, 0.88e-4};

}  // namespace ccs::reports_detail
