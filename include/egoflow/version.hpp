#pragma once
#define EGOFLOW_VERSION_MAJOR 0
#define EGOFLOW_VERSION_MINOR 1
#define EGOFLOW_VERSION_PATCH 0
namespace egoflow {
constexpr const char* version_string() noexcept { return "0.1.0"; }
}  // namespace egoflow
