#pragma once
// One-to-one assignment of minimum total cost (Hungarian algorithm, O(n^3)).
#include <vector>

namespace frontier_seg {

/// cost: n x n, row-major. Returns, per row, its column.
std::vector<int> min_cost_assignment(int n, const double* cost);

}  // namespace frontier_seg
