#pragma once
// Quantiles of samples, one definition for every layer: eval's bootstrap intervals, coverage
// levels and ego-motion percentiles, and data's box-noise statistics.

#include <vector>

namespace fvl {

/// The q-quantile (q in [0, 1]) of values sorted ascending, interpolated linearly between order
/// statistics (numpy's default); NaN when there are none.
double quantile_sorted(const std::vector<double>& sorted, double q);
/// The same of values in any order.
double quantile(std::vector<double> values, double q);

}  // namespace fvl
