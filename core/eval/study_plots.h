#pragma once
// The figures of the paper's weighting studies (`trocar study residuals | gamma`), drawn with
// OpenCV like plots.h:
//   residuals.png  per residual type, the histogram of its components at the windows' inputs
//                  (the odometry's keyframes) and at their solutions (Table II as pictures)
//   gamma-cost.png the mean cost difference Δf of one window per residual type against γ
//                  (the paper's Fig. 6c); the errors over time per γ are writeVariantsPlot's.
#include <string>
#include <vector>

namespace trocar {

struct HistogramPanel {
  std::string name, unit;
  std::vector<float> before, after;  ///< residual components r_j
  double table2_variance = 0;        ///< the paper's Var, drawn as a Gaussian (0: none)
};

/// One panel per type; the range of each is its central 99 % of `before` and `after`.
/// Throws InputError if the file cannot be written.
void writeHistogramPlot(const std::string& png, const std::vector<HistogramPanel>& panels,
                        const std::string& title);

struct Curve {
  std::string name;
  std::vector<double> y;  ///< one per x; NaN: no value (the type was absent)
};

/// Lines with markers over shared x values, a zero line where the range crosses it.
void writeCurvesPlot(const std::string& png, const std::vector<double>& x,
                     const std::vector<Curve>& curves, const std::string& xlabel,
                     const std::string& ylabel, const std::string& title,
                     const std::string& subtitle);

}  // namespace trocar
