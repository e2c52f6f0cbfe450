#include "fvl/perception/assignment.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace fvl::perception {

namespace {

// Rows n <= columns m. Shortest augmenting paths with row potentials u and column potentials v,
// 1-based with a virtual column 0 that holds the row being inserted. Each of the n insertions is
// a Dijkstra over the columns on reduced costs c(i, j) - u(i) - v(j) >= 0, O(n m) per insertion.
std::vector<int> solve_wide(const double* a, int n, int m, bool transposed) {
  const double inf = std::numeric_limits<double>::infinity();
  auto c = [&](int i, int j) {  // 1-based row i, column j
    return transposed ? a[static_cast<std::size_t>(j - 1) * n + (i - 1)]
                      : a[static_cast<std::size_t>(i - 1) * m + (j - 1)];
  };
  std::vector<double> u(n + 1, 0.0), v(m + 1, 0.0), minv(m + 1);
  std::vector<int> p(m + 1, 0), way(m + 1, 0);  // p[j]: row matched to column j (0 = none)
  std::vector<char> used(m + 1);
  for (int i = 1; i <= n; ++i) {
    p[0] = i;
    int j0 = 0;
    std::fill(minv.begin(), minv.end(), inf);
    std::fill(used.begin(), used.end(), 0);
    do {
      used[j0] = 1;
      const int i0 = p[j0];
      double delta = inf;
      int j1 = 0;
      for (int j = 1; j <= m; ++j) {
        if (used[j]) continue;
        const double cur = c(i0, j) - u[i0] - v[j];
        if (cur < minv[j]) {
          minv[j] = cur;
          way[j] = j0;
        }
        if (minv[j] < delta) {
          delta = minv[j];
          j1 = j;
        }
      }
      for (int j = 0; j <= m; ++j) {
        if (used[j]) {
          u[p[j]] += delta;
          v[j] -= delta;
        } else {
          minv[j] -= delta;
        }
      }
      j0 = j1;
    } while (p[j0] != 0);
    do {  // flip the augmenting path back to the virtual column
      const int j1 = way[j0];
      p[j0] = p[j1];
      j0 = j1;
    } while (j0 != 0);
  }
  std::vector<int> row_of_col(m, -1);
  for (int j = 1; j <= m; ++j)
    if (p[j] != 0) row_of_col[j - 1] = p[j] - 1;
  return row_of_col;
}

}  // namespace

std::vector<int> solve_assignment(std::span<const double> cost, int rows, int cols) {
  if (rows < 0 || cols < 0 || cost.size() != static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols))
    throw std::invalid_argument("solve_assignment: cost has " + std::to_string(cost.size()) +
                                " entries, expected " + std::to_string(rows) + " x " + std::to_string(cols));
  for (double x : cost)
    if (!std::isfinite(x)) throw std::invalid_argument("solve_assignment: cost is not finite");
  std::vector<int> row_to_col(rows, -1);
  if (rows == 0 || cols == 0) return row_to_col;
  if (rows <= cols) {
    // Rows are inserted one by one; the answer maps columns to rows.
    const std::vector<int> row_of_col = solve_wide(cost.data(), rows, cols, false);
    for (int j = 0; j < cols; ++j)
      if (row_of_col[j] >= 0) row_to_col[row_of_col[j]] = j;
  } else {
    // Transposed problem: columns play the rows; its column->row answer is our row->column.
    const std::vector<int> col_of_row = solve_wide(cost.data(), cols, rows, true);
    for (int i = 0; i < rows; ++i) row_to_col[i] = col_of_row[i];
  }
  return row_to_col;
}

double assignment_cost(std::span<const double> cost, int rows, int cols, const std::vector<int>& row_to_col) {
  double total = 0;
  for (int i = 0; i < rows && i < static_cast<int>(row_to_col.size()); ++i)
    if (row_to_col[i] >= 0 && row_to_col[i] < cols) total += cost[static_cast<std::size_t>(i) * cols + row_to_col[i]];
  return total;
}

}  // namespace fvl::perception
