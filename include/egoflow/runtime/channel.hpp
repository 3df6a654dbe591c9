#pragma once
// A sensor thread's samples on their way to the pipeline: a bounded queue of typed samples
// (allocated once; nothing per sample) with the sensor's health beside it, and the stream that
// owns the producing thread. Files wait for the pipeline (the run is then deterministic);
// devices never wait: the oldest sample goes when the queue is full (counted) and the pipeline
// waits at most `wait_s` for a sample that has not come.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "egoflow/runtime/source.hpp"

namespace egoflow::runtime {

template <class Sample>
class SampleChannel {
 public:
  static constexpr std::size_t kCapacity = 4096;
  /// device: drop the oldest when full and wait at most wait_s for the next (else: block both ways).
  SampleChannel(bool device, double wait_s) : device_(device), wait_s_(wait_s), ring_(kCapacity) {}

  // Producer side.
  /// Called for each sample as it is pushed, in the producer's thread (e.g. to record it).
  void on_push(std::function<void(const Sample&)> f) { on_push_ = std::move(f); }
  void push(const Sample& s) {
    if (on_push_) on_push_(s);
    std::unique_lock<std::mutex> l(m_);
    if (!device_)
      full_.wait(l, [&] { return size_ < kCapacity || closed_; });
    else if (size_ == kCapacity) {
      head_ = (head_ + 1) % kCapacity;
      --size_;
      ++health_.dropped;
    }
    ring_[(head_ + size_) % kCapacity] = s;
    ++size_;
    ++health_.samples;
    health_.last_value = first_value(s);
    ready_.notify_one();
  }
  void set_status(const std::string& s) {
    std::lock_guard<std::mutex> l(m_);
    health_.status = s;
  }
  void set_message(const std::string& s) {
    std::lock_guard<std::mutex> l(m_);
    health_.message = s;
  }
  void reject() {
    std::lock_guard<std::mutex> l(m_);
    ++health_.rejected;
  }
  void set_rate(double hz) {
    std::lock_guard<std::mutex> l(m_);
    health_.rate_hz = hz;
  }
  /// The producer has no more samples.
  void finish() {
    std::lock_guard<std::mutex> l(m_);
    ended_ = true;
    ready_.notify_all();
  }
  /// The consumer is gone: never block the producer again.
  void close() {
    std::lock_guard<std::mutex> l(m_);
    closed_ = true;
    full_.notify_all();
  }

  // Consumer side.
  Pull next(Sample& out) {
    std::unique_lock<std::mutex> l(m_);
    auto have = [&] { return size_ > 0 || ended_; };
    if (!device_)
      ready_.wait(l, have);
    else
      ready_.wait_for(l, std::chrono::duration<double>(wait_s_), have);
    if (size_ == 0) return ended_ ? Pull::end : Pull::later;
    out = ring_[head_];
    head_ = (head_ + 1) % kCapacity;
    --size_;
    full_.notify_one();
    return Pull::sample;
  }
  StreamHealth health() const {
    std::lock_guard<std::mutex> l(m_);
    return health_;
  }

 private:
  static double first_value(const GyroSample& s) { return s.rate_rps.x(); }
  static double first_value(const RangeSample& s) { return s.range_m; }
  static double first_value(const AttitudeSample& s) { return s.roll_rad; }
  bool device_;
  double wait_s_;
  std::vector<Sample> ring_;
  std::size_t head_ = 0, size_ = 0;
  std::function<void(const Sample&)> on_push_;
  mutable std::mutex m_;
  std::condition_variable ready_, full_;
  bool ended_ = false, closed_ = false;
  StreamHealth health_;
};

/// A sample stream fed by its own thread: `produce(channel, stop)` runs until `stop` (or its
/// source ends) and must call channel.finish() when it returns. Destruction stops and joins it.
template <class Sample>
class ThreadedStream final : public SampleStream<Sample> {
 public:
  using Producer = std::function<void(SampleChannel<Sample>&, const std::atomic<bool>& stop)>;
  ThreadedStream(bool device, double wait_s, std::function<void(const Sample&)> on_push, Producer produce)
      : channel_(device, wait_s) {
    channel_.on_push(std::move(on_push));
    thread_ = std::thread([this, p = std::move(produce)] {
      try {
        p(channel_, stop_);
      } catch (const std::exception& e) {
        channel_.set_status(std::string("error: ") + e.what());
      }
      channel_.finish();
    });
  }
  ~ThreadedStream() override {
    stop_ = true;
    channel_.close();
    if (thread_.joinable()) thread_.join();
  }
  ThreadedStream(const ThreadedStream&) = delete;
  ThreadedStream& operator=(const ThreadedStream&) = delete;
  Pull next(Sample& out) override { return channel_.next(out); }
  StreamHealth health() const override { return channel_.health(); }

 private:
  SampleChannel<Sample> channel_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

/// A stream someone else owns (the live program keeps its streams for their health after a run).
template <class Sample>
class BorrowedStream final : public SampleStream<Sample> {
 public:
  explicit BorrowedStream(SampleStream<Sample>& s) : s_(s) {}
  Pull next(Sample& out) override { return s_.next(out); }
  StreamHealth health() const override { return s_.health(); }

 private:
  SampleStream<Sample>& s_;
};

}  // namespace egoflow::runtime
