#include "egoflow/mavlink/signing.hpp"

#include <fcntl.h>
#include <nettle/sha2.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <ctime>

#include "egoflow/runtime/source.hpp"

namespace egoflow::mavlink {

using runtime::SourceError;

SigningKey key_from_passphrase(const std::string& passphrase) {
  SigningKey k;
  sha256_ctx ctx;
  sha256_init(&ctx);
  sha256_update(&ctx, passphrase.size(), reinterpret_cast<const std::uint8_t*>(passphrase.data()));
  sha256_digest(&ctx, k.bytes.size(), k.bytes.data());
  return k;
}

SigningKey read_signing_key(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw SourceError(path + ": cannot read the MAVLink signing key (" + std::strerror(errno) + ")");
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    throw SourceError(path + ": expected a file holding the MAVLink signing key");
  }
  if (st.st_mode & (S_IRWXG | S_IRWXO)) {
    ::close(fd);
    char mode[8];
    std::snprintf(mode, sizeof mode, "%03o", unsigned(st.st_mode & 0777));
    throw SourceError(path + ": the MAVLink signing key is open to others than its owner (mode " + mode +
                      "): expected mode 600 (chmod 600 " + path + ")");
  }
  std::string text;
  char buf[512];
  for (ssize_t n; (n = ::read(fd, buf, sizeof buf)) > 0 && text.size() < 65536;) text.append(buf, std::size_t(n));
  ::close(fd);
  if (!text.empty() && text.back() == '\n') text.pop_back();
  if (!text.empty() && text.back() == '\r') text.pop_back();
  if (text.empty()) throw SourceError(path + ": empty: expected a passphrase or hex: and 64 hex digits");
  if (text.rfind("hex:", 0) != 0) return key_from_passphrase(text);
  const std::string hex = text.substr(4);
  SigningKey k;
  const auto nibble = [](char c) {
    return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
  };
  for (std::size_t i = 0; i < hex.size(); ++i)
    if (nibble(hex[i]) < 0)
      throw SourceError(path + ": byte " + std::to_string(4 + i) + ": expected a hex digit after hex:, found '" +
                        std::string(1, hex[i]) + "'");
  if (hex.size() != 64)
    throw SourceError(path + ": expected hex: and 64 hex digits (32 bytes), found " + std::to_string(hex.size()) + " digits");
  for (std::size_t i = 0; i < 32; ++i) k.bytes[i] = std::uint8_t(nibble(hex[2 * i]) << 4 | nibble(hex[2 * i + 1]));
  return k;
}

std::uint64_t signing_clock_now() noexcept {
  timespec ts{};
  ::clock_gettime(CLOCK_REALTIME, &ts);
  constexpr std::int64_t k2015 = 1420070400;  // 2015-01-01 00:00:00 UTC in Unix time
  const std::int64_t s = std::int64_t(ts.tv_sec) - k2015;
  if (s < 0) return 0;  // a clock before 2015 (a Pi without its time yet)
  return std::uint64_t(s) * kSigningTicksPerS + std::uint64_t(ts.tv_nsec / 10000);
}

Signer::Signer(const SigningKey& key) : keyed_(std::make_unique<sha256_ctx>()) {
  sha256_init(keyed_.get());
  sha256_update(keyed_.get(), key.bytes.size(), key.bytes.data());
}

Signer::~Signer() = default;

void Signer::digest48(const std::uint8_t* frame, std::size_t n_signed, std::uint8_t out[6]) const noexcept {
  sha256_ctx ctx = *keyed_;
  sha256_update(&ctx, n_signed - 6, frame);  // the whole frame but the 6 signature bytes themselves
  sha256_digest(&ctx, 6, out);               // Nettle truncates: the first 48 bits
}

std::size_t Signer::sign(std::uint8_t* frame, std::size_t n, std::uint8_t link_id, std::uint64_t timestamp) noexcept {
  std::uint8_t* block = frame + n;
  block[0] = link_id;
  for (int i = 0; i < 6; ++i) block[1 + i] = std::uint8_t(timestamp >> (8 * i));  // 48 bits, little-endian
  digest48(frame, n + kSignatureBlock, block + 7);
  return n + kSignatureBlock;
}

bool Signer::verify(const std::uint8_t* frame, std::size_t n) noexcept {
  if (n < kSignatureBlock + 12) return false;
  std::uint8_t want[6];
  digest48(frame, n, want);
  unsigned diff = 0;  // compared in constant time
  for (int i = 0; i < 6; ++i) diff |= unsigned(want[i] ^ frame[n - 6 + std::size_t(i)]);
  return diff == 0;
}

}  // namespace egoflow::mavlink
