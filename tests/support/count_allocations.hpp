#pragma once
// Include in exactly one translation unit of a test program: replaces every global operator new
// and delete (plain, array, nothrow, aligned) with malloc/free and counts the allocations.
// Replacing all variants keeps new/delete pairs consistent for AddressSanitizer too.
#include <atomic>
#include <cstddef>
#include <cstdlib>
#include <new>

namespace egoflow::testing {
inline std::atomic<long> g_allocations{0};
}

inline void* egoflow_counted_alloc(std::size_t n, std::size_t align = 0) noexcept {
  ++egoflow::testing::g_allocations;
  if (n == 0) n = 1;
  if (align > alignof(std::max_align_t)) return std::aligned_alloc(align, (n + align - 1) / align * align);
  return std::malloc(n);
}

void* operator new(std::size_t n) {
  if (void* p = egoflow_counted_alloc(n)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept { return egoflow_counted_alloc(n); }
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept { return egoflow_counted_alloc(n); }
void* operator new(std::size_t n, std::align_val_t a) {
  if (void* p = egoflow_counted_alloc(n, std::size_t(a))) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n, std::align_val_t a) { return operator new(n, a); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
