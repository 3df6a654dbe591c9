#pragma once
// Scratch buffers sized once at construction and then only overwritten (no allocation per frame).
#include <memory>
#include <new>
#include <utility>
#include <vector>

namespace egoflow {
namespace detail {
// An allocator whose value-less construct leaves the memory alone: resize() of a scratch buffer
// then does not write (and so does not make resident) pages a small field never uses.
template <class T>
struct UninitialisedAllocator : std::allocator<T> {
  template <class U>
  struct rebind {
    using other = UninitialisedAllocator<U>;
  };
  UninitialisedAllocator() = default;
  template <class U>
  UninitialisedAllocator(const UninitialisedAllocator<U>&) noexcept {}
  template <class U>
  void construct(U* p) noexcept {
    ::new (static_cast<void*>(p)) U;
  }
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};
template <class T>
using ScratchVector = std::vector<T, UninitialisedAllocator<T>>;
}  // namespace detail
}  // namespace egoflow
