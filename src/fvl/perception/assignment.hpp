#pragma once
// Minimum-cost assignment (the linear assignment problem) for rectangular cost matrices: the
// Hungarian method in its shortest-augmenting-path form (Jonker-Volgenant style potentials),
// O(n^2 m) for n = min(rows, cols), m = max(rows, cols). Used by SORT (detections to tracks) and
// by the MOT metrics (ground truth to hypotheses, identities for IDF1).

#include <span>
#include <vector>

namespace fvl::perception {

/// Assigns rows to columns of the row-major `rows` x `cols` matrix `cost` so that min(rows, cols)
/// pairs are formed, each row and column at most once, with the least total cost. Returns, for
/// each row, its column, or -1 for the rows left over when rows > cols. Costs must be finite
/// (std::invalid_argument otherwise); an empty matrix gives an empty or all -1 answer.
std::vector<int> solve_assignment(std::span<const double> cost, int rows, int cols);

/// Total cost of an assignment as returned by solve_assignment.
double assignment_cost(std::span<const double> cost, int rows, int cols, const std::vector<int>& row_to_col);

}  // namespace fvl::perception
