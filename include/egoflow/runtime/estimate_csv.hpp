#pragma once
// The estimate CSV (`egoflow replay --output`, `egoflow live`'s stdout): one header, one row per
// frame pair. Written here once; the tool's scoring and the Python module read the same columns.
#include <cstddef>
#include <cstdio>

#include "egoflow/core/pipeline/estimate.hpp"

namespace egoflow::runtime {

void write_estimate_header(std::FILE* f);
void write_estimate_row(std::FILE* f, const EgoMotionEstimate& e);
/// The header line (with its newline).
const char* estimate_header() noexcept;
/// The row into `buf` (with its newline); returns its length (truncated to size − 1).
std::size_t format_estimate_row(char* buf, std::size_t size, const EgoMotionEstimate& e) noexcept;

}  // namespace egoflow::runtime
