#pragma once
// Constants the core uses. M_PI is POSIX, not C++: a strict -std=c++17 build (or MSVC) lacks it.
namespace egoflow {
inline constexpr double kPi = 3.14159265358979323846;
}  // namespace egoflow
