#pragma once
// Fixed-capacity ring buffer of time-ordered samples: storage is allocated once at construction,
// a push over capacity drops the oldest sample.
#include <cstddef>
#include <vector>

namespace egoflow {

template <class T>
class RingBuffer {
 public:
  explicit RingBuffer(std::size_t capacity = 0) : data_(capacity) {}
  std::size_t capacity() const noexcept { return data_.size(); }
  std::size_t size() const noexcept { return size_; }
  bool empty() const noexcept { return size_ == 0; }
  void clear() noexcept { head_ = size_ = 0; }
  /// Returns false (and drops the oldest) when full.
  bool push(const T& v) noexcept {
    if (data_.empty()) return false;
    const std::size_t cap = data_.size();
    data_[(head_ + size_) % cap] = v;
    if (size_ < cap) {
      ++size_;
      return true;
    }
    head_ = (head_ + 1) % cap;
    return false;
  }
  /// i = 0 is the oldest.
  const T& operator[](std::size_t i) const noexcept { return data_[(head_ + i) % data_.size()]; }
  const T& back() const noexcept { return (*this)[size_ - 1]; }
  const T& front() const noexcept { return (*this)[0]; }
  void pop_front() noexcept {
    if (size_ == 0) return;
    head_ = (head_ + 1) % data_.size();
    --size_;
  }

 private:
  std::vector<T> data_;
  std::size_t head_ = 0, size_ = 0;
};

}  // namespace egoflow
