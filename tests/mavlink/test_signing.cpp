// MAVLink 2 signing (key files, signatures, what a keyed link drops and counts) and who may talk
// on a link (the autopilot's HEARTBEAT first, then only its ids from its address). The case tagged
// [.signing-node] runs in ctest's mavlink_node_signing on a stream node-mavlink signed.
#include <netinet/in.h>
#include <sys/stat.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <fstream>
#include <iterator>
#include <map>
#include <vector>

#include "egoflow/clock.hpp"
#include "egoflow/mavlink/connection.hpp"
#include "egoflow/mavlink/protocol.hpp"
#include "egoflow/mavlink/signing.hpp"
#include "egoflow/mavlink/sink.hpp"
#include "egoflow/runtime/source.hpp"
#include "support/recording_writer.hpp"

using namespace egoflow;
using namespace egoflow::mavlink;

namespace {

std::string write_key(const std::string& name, const std::string& text, mode_t mode = 0600) {
  const std::string path = testing::make_temp_dir("signing_key") + "/" + name;
  std::ofstream(path, std::ios::binary) << text;
  ::chmod(path.c_str(), mode);
  return path;
}

std::string hex(const SigningKey& k) {
  std::string s;
  char b[3];
  for (std::uint8_t x : k.bytes) {
    std::snprintf(b, sizeof b, "%02x", x);
    s += b;
  }
  return s;
}

Address address(int i) {  // 127.0.0.1:(1000 + i)
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(std::uint16_t(1000 + i));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  Address r;
  r.size = sizeof a;
  std::memcpy(r.bytes.data(), &a, sizeof a);
  return r;
}

// Datagrams in memory, each from one of a few addresses; what egoflow sends is kept.
struct Wire {
  std::deque<std::pair<int, std::vector<std::uint8_t>>> in;
  std::vector<std::uint8_t> out;
  int pinned = -1;
};
class DatagramLink final : public Link {
 public:
  explicit DatagramLink(std::shared_ptr<Wire> w) : w_(std::move(w)) {}
  bool send(const std::uint8_t* p, std::size_t n) override {
    w_->out.insert(w_->out.end(), p, p + n);
    return true;
  }
  std::size_t receive(std::uint8_t* p, std::size_t n, Address& from) override {
    if (w_->in.empty()) return 0;
    auto [src, bytes] = w_->in.front();
    w_->in.pop_front();
    from = address(src);
    const std::size_t k = std::min(n, bytes.size());
    std::memcpy(p, bytes.data(), k);
    return k;
  }
  void send_only_to(const Address& to) override {
    for (int i = 0; i < 8; ++i)
      if (address(i) == to) w_->pinned = i;
  }

 private:
  std::shared_ptr<Wire> w_;
};

// An autopilot's frames: signed with `signer` at `timestamp` (none: unsigned).
struct Autopilot {
  std::uint8_t seq = 0, sysid = 1, compid = 1;
  std::vector<std::uint8_t> frame(std::uint32_t id, const Payload& p, Signer* signer = nullptr, std::uint64_t ts = 0,
                                  std::uint8_t link_id = 0) {
    std::vector<std::uint8_t> f(kMaxFrame);
    f.resize(signer ? encode_v2_signed(f.data(), seq++, sysid, compid, id, p, *signer, link_id, ts)
                    : encode_v2(f.data(), seq++, sysid, compid, id, p));
    return f;
  }
};

Payload attitude(std::uint32_t t_ms, float roll, float yaw) {
  Payload a;
  a.size = payload_length(msg::attitude);
  a.put<std::uint32_t>(0, t_ms);
  a.put<float>(4, roll);
  a.put<float>(12, yaw);
  return a;
}

}  // namespace

TEST_CASE("signing keys: a passphrase's SHA-256, or hex:, and never a file others can read", "[mavlink][signing]") {
  // SHA-256("abc"), FIPS 180-2's example: the key Mission Planner makes from the passphrase "abc".
  CHECK(hex(key_from_passphrase("abc")) == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  CHECK(hex(read_signing_key(write_key("pass", "abc\n"))) == hex(key_from_passphrase("abc")));  // one final newline dropped
  CHECK(hex(read_signing_key(write_key("pass2", "abc\n\n"))) == hex(key_from_passphrase("abc\n")));
  const std::string h = "00112233445566778899aabbccddeeff00112233445566778899AABBCCDDEEFF";
  CHECK(hex(read_signing_key(write_key("hex", "hex:" + h + "\n"))) ==
        "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff");
  const std::string open = write_key("open", "abc", 0644);
  CHECK_THROWS_WITH(read_signing_key(open), Catch::Contains(open) && Catch::Contains("mode 644") && Catch::Contains("chmod 600"));
  CHECK_THROWS_WITH(read_signing_key(write_key("group", "abc", 0640)), Catch::Contains("mode 640"));
  CHECK_THROWS_WITH(read_signing_key(write_key("short", "hex:" + h.substr(2))), Catch::Contains("found 62 digits"));
  CHECK_THROWS_WITH(read_signing_key(write_key("bad", "hex:0g" + h.substr(2))),
                    Catch::Contains("byte 5: expected a hex digit") && Catch::Contains("'g'"));
  CHECK_THROWS_WITH(read_signing_key(write_key("empty", "\n")), Catch::Contains("empty"));
  CHECK_THROWS_WITH(read_signing_key("/nonexistent/egoflow.key"), Catch::Contains("/nonexistent/egoflow.key: cannot read"));
}

TEST_CASE("a signed frame: the flag under the CRC, link id and timestamp after it, checked under its key only",
          "[mavlink][signing]") {
  Signer good(key_from_passphrase("the autopilot's")), other(key_from_passphrase("someone else's"));
  Autopilot ap;
  const std::uint64_t ts = 0x123456789ABCull;
  const std::vector<std::uint8_t> f = ap.frame(msg::attitude, attitude(100, 0.1f, 1.0f), &good, ts, 7);
  CHECK(f[2] == 0x01);                    // MAVLINK_IFLAG_SIGNED
  REQUIRE(f.size() == 10 + 16 + 2 + 13);  // ATTITUDE's payload truncated after yaw (offset 12 + 4)
  CHECK(f[28] == 7);
  CHECK(f[29] == 0xBC);  // the timestamp, little-endian
  CHECK(f[34] == 0x12);
  const auto parse_with = [](Signer* s, const std::vector<std::uint8_t>& bytes) {
    Parser p;
    p.verify_with(s);
    std::vector<Packet> out;
    p.feed(bytes.data(), bytes.size(), [&](const Packet& k) { out.push_back(k); });
    return std::make_pair(out, p.stats());
  };
  auto [ok, st] = parse_with(&good, f);
  REQUIRE(ok.size() == 1);
  CHECK(ok[0].signature == Packet::Signature::good);
  CHECK(ok[0].link_id == 7);
  CHECK(ok[0].sign_timestamp == ts);
  CHECK(st.signed_frames == 1);
  CHECK(parse_with(&other, f).first.at(0).signature == Packet::Signature::bad);
  CHECK(parse_with(nullptr, f).first.at(0).signature == Packet::Signature::unchecked);
  for (std::size_t byte : {std::size_t(28), std::size_t(30), f.size() - 1}) {  // link id, timestamp, signature
    std::vector<std::uint8_t> g = f;
    g[byte] ^= 0x01;
    INFO("byte " << byte);
    CHECK(parse_with(&good, g).first.at(0).signature == Packet::Signature::bad);
  }
  std::vector<std::uint8_t> u(kMaxFrame);
  u.resize(encode_v2(u.data(), 0, 1, 1, msg::attitude, attitude(100, 0.1f, 1.0f)));
  CHECK(parse_with(&good, u).first.at(0).signature == Packet::Signature::none);
}

TEST_CASE("a keyed link takes only good, fresh signatures and counts the rest by reason", "[mavlink][signing]") {
  const SigningKey key = key_from_passphrase("correct horse battery staple");
  Signer signer(key), forger(key_from_passphrase("guess"));
  auto wire = std::make_shared<Wire>();
  ConnectionOptions co;
  co.signing_key = key;
  co.signing_link_id = 3;
  Connection conn(std::make_unique<DatagramLink>(wire), co);
  std::vector<AttitudeSample> att;
  conn.on_attitude([&](const AttitudeSample& s) { att.push_back(s); });
  Autopilot ap;
  std::uint64_t ts = signing_clock_now();
  const auto say = [&](std::vector<std::uint8_t> f, int from = 0) {
    wire->in.emplace_back(from, std::move(f));
    conn.poll();
  };
  say(ap.frame(msg::heartbeat, pack_heartbeat(2, 12), &signer, ++ts));
  REQUIRE(conn.health().autopilot_sysid == 1);
  const std::vector<std::uint8_t> genuine = ap.frame(msg::attitude, attitude(100, 0.02f, 1.0f), &signer, ++ts);
  say(genuine);
  say(genuine);                                                                // replayed
  say(ap.frame(msg::attitude, attitude(120, 0.30f, -2.0f)));                   // forged, unsigned
  say(ap.frame(msg::attitude, attitude(140, 0.30f, -2.0f), &forger, ++ts));    // forged, a wrong key
  say(ap.frame(msg::attitude, attitude(160, 0.30f, -2.0f), &signer, ts - 5));  // older than the stream's last
  say(ap.frame(msg::attitude, attitude(180, 0.30f, -2.0f), &signer, ts + 2 * 60 * kSigningTicksPerS));  // 2 min ahead
  say(ap.frame(msg::attitude, attitude(200, 0.30f, -2.0f), &signer, ts - 2 * 60 * kSigningTicksPerS,
               9));                                                            // a new stream, 2 min old
  say(ap.frame(msg::attitude, attitude(220, 0.02f, 1.0f), &signer, ++ts, 9));  // a new stream (link 9), fresh: taken
  const LinkHealth h = conn.health();
  CHECK(att.size() == 2);
  for (const AttitudeSample& a : att) CHECK(std::abs(a.pitch_rad) == Approx(0.02).margin(1e-6));
  CHECK(h.unsigned_packets == 1);
  CHECK(h.bad_signatures == 1);
  CHECK(h.replayed == 3);  // the copy, the older one, the new stream a minute behind
  CHECK(h.too_far_ahead == 1);
  CHECK_THAT(describe(h, conn.now_s()), Catch::Contains("dropped 1 unsigned, 1 bad signatures, 3 replayed, 1 too far ahead"));
  CHECK_THAT(short_status(h), Catch::StartsWith("signed dropped 1 unsigned 1 bad-signature 3 replayed 1 ahead"));
  // What egoflow sends is signed under the key, link id 3, each timestamp above the last it took.
  conn.send(msg::heartbeat, pack_heartbeat());
  conn.send(msg::heartbeat, pack_heartbeat());
  Parser p;
  p.verify_with(&signer);
  std::vector<Packet> sent;
  p.feed(wire->out.data(), wire->out.size(), [&](const Packet& k) { sent.push_back(k); });
  REQUIRE(sent.size() == 3);  // its TIMESYNC request (once the autopilot was heard), the two HEARTBEATs
  std::uint64_t last = 0;
  for (const Packet& k : sent) {
    CHECK(k.signature == Packet::Signature::good);
    CHECK(k.link_id == 3);
    CHECK(k.sign_timestamp > last);
    last = k.sign_timestamp;
  }
  CHECK(sent[1].sign_timestamp > ts);  // sent after it took the newest: above it
}

TEST_CASE("the signing timestamp survives a restart: never at or below what was signed before", "[mavlink][signing]") {
  const std::string dir = testing::make_temp_dir("signing_ts");
  const std::string key_file = write_key("k", "restart test");
  ConnectionOptions co;
  set_signing_key_file(co, key_file, dir + "/ts");
  Signer signer(*co.signing_key);
  const auto first_sent = [&](const ConnectionOptions& o) {
    auto wire = std::make_shared<Wire>();
    Connection c(std::make_unique<DatagramLink>(wire), o);
    c.send(msg::heartbeat, pack_heartbeat());
    Parser p;
    p.verify_with(&signer);
    std::uint64_t ts = 0;
    p.feed(wire->out.data(), wire->out.size(), [&](const Packet& k) { ts = k.sign_timestamp; });
    CHECK(c.health().timestamp_warning.empty());
    return ts;
  };
  const std::uint64_t a = first_sent(co);
  CHECK(a >= signing_clock_now() - kSigningTicksPerS);  // from the wall clock
  // A previous run signed up to an hour ahead of this clock (a clock set back): the next run starts above it.
  const std::uint64_t ahead = signing_clock_now() + 3600 * kSigningTicksPerS;
  std::ofstream(dir + "/ts") << ahead << "\n";
  CHECK(first_sent(co) > ahead);
  // ... and leaves a lease above what it signed.
  std::ifstream f(dir + "/ts");
  std::uint64_t kept = 0;
  f >> kept;
  CHECK(kept > ahead);
  std::ofstream(dir + "/ts") << "garbage\n";
  auto wire = std::make_shared<Wire>();
  CHECK_THROWS_WITH(Connection(std::make_unique<DatagramLink>(wire), co),
                    Catch::Contains(dir + "/ts:1: expected the last MAVLink signing timestamp"));
  CHECK(co.signing_timestamp_path == dir + "/ts");
  ConnectionOptions d;
  set_signing_key_file(d, key_file);
  CHECK(d.signing_timestamp_path == key_file + ".timestamp");
}

TEST_CASE("one autopilot: its HEARTBEAT first, then only its ids from its address", "[mavlink][link]") {
  auto wire = std::make_shared<Wire>();
  ConnectionOptions co;
  Connection conn(std::make_unique<DatagramLink>(wire), co);
  std::vector<AttitudeSample> att;
  conn.on_attitude([&](const AttitudeSample& s) { att.push_back(s); });
  Autopilot ap, gcs, other;
  gcs.sysid = 255;
  gcs.compid = 190;
  other.sysid = 2;
  const auto say = [&](std::vector<std::uint8_t> f, int from = 0) {
    wire->in.emplace_back(from, std::move(f));
    conn.poll();
  };
  say(ap.frame(msg::attitude, attitude(10, 0.3f, 0)));        // before any HEARTBEAT
  say(gcs.frame(msg::heartbeat, pack_heartbeat(6, 8)), 2);    // a ground station's
  say(ap.frame(msg::heartbeat, pack_heartbeat(18, 8)), 3);    // a companion with id 1, component 1
  say(other.frame(msg::heartbeat, pack_heartbeat(2, 3)), 4);  // another vehicle's autopilot, first... (component 1)
  REQUIRE(conn.health().autopilot_sysid == 2);                // ... is the autopilot unless one is configured
  auto wire2 = std::make_shared<Wire>();
  co.autopilot_system_id = 1;
  Connection conn2(std::make_unique<DatagramLink>(wire2), co);
  conn2.on_attitude([&](const AttitudeSample& s) { att.push_back(s); });
  const auto say2 = [&](std::vector<std::uint8_t> f, int from = 0) {
    wire2->in.emplace_back(from, std::move(f));
    conn2.poll();
  };
  say2(ap.frame(msg::attitude, attitude(10, 0.3f, 0)));
  say2(other.frame(msg::heartbeat, pack_heartbeat(2, 3)), 4);  // not the configured system
  CHECK(conn2.health().autopilot_sysid == -1);
  say2(ap.frame(msg::heartbeat, pack_heartbeat(2, 12)), 1);  // the autopilot, from 127.0.0.1:1001
  CHECK(conn2.health().autopilot_sysid == 1);
  CHECK(conn2.health().autopilot_address == "127.0.0.1:1001");
  CHECK(wire2->pinned == 1);                                   // udpin answers it only, from now on
  say2(ap.frame(msg::attitude, attitude(20, 0.02f, 0)), 1);    // taken
  say2(ap.frame(msg::attitude, attitude(30, 0.3f, 0)), 5);     // its ids from elsewhere
  say2(ap.frame(msg::heartbeat, pack_heartbeat(2, 12)), 5);    // a second autopilot HEARTBEAT with its ids
  say2(other.frame(msg::attitude, attitude(40, 0.3f, 0)), 1);  // another system through the same router
  const LinkHealth h = conn2.health();
  REQUIRE(att.size() == 1);
  CHECK(std::abs(att[0].pitch_rad) == Approx(0.02).margin(1e-6));
  CHECK(h.before_heartbeat == 1);
  CHECK(h.other_address == 1);
  CHECK(h.impostor_heartbeats == 1);
  CHECK(h.other_systems == 2);  // the other autopilot's HEARTBEAT and ATTITUDE
  CHECK(h.autopilot_address == "127.0.0.1:1001");
  CHECK_THAT(describe(h, conn2.now_s()),
             Catch::Contains("1 HEARTBEATs as the autopilot (system 1) from 127.0.0.1:1005, not 127.0.0.1:1001: not followed") &&
                 Catch::Contains("ignored 1 before the autopilot's HEARTBEAT, 2 from other systems, 1 from another address"));
  CHECK_THAT(short_status(h), Catch::EndsWith("1 other-address IMPOSTOR"));
}

TEST_CASE("udpin on every interface is named", "[mavlink][link]") {
  CHECK(listens_on_all_interfaces("udpin:0.0.0.0:14550"));
  CHECK(listens_on_all_interfaces("udpin::14550"));
  CHECK(listens_on_all_interfaces("udpin:[::]:14550"));
  CHECK(!listens_on_all_interfaces("udpin:192.168.2.1:14550"));
  CHECK(!listens_on_all_interfaces("udp:0.0.0.0:14550"));
  CHECK(!listens_on_all_interfaces("serial:/dev/ttyAMA0:921600"));
}

TEST_CASE("node-mavlink's signed autopilot, attacks among its datagrams", "[.signing-node]") {
  // signed_autopilot.cjs made the datagrams (EGOFLOW_SIGNING_DIR) and checks what egoflow answers.
  const char* dir_env = std::getenv("EGOFLOW_SIGNING_DIR");
  const char* pass = std::getenv("EGOFLOW_SIGNING_PASSPHRASE");
  REQUIRE(dir_env);
  REQUIRE(pass);
  const std::string dir = dir_env;
  std::ifstream rec(dir + "/autopilot.rec", std::ios::binary);
  const std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(rec)), std::istreambuf_iterator<char>());
  struct Datagram {
    int frame, source;
    std::vector<std::uint8_t> bytes;
  };
  std::vector<Datagram> datagrams;
  for (std::size_t i = 0; i + 5 <= bytes.size();) {
    const int frame = bytes[i] | bytes[i + 1] << 8, source = bytes[i + 2];
    const std::size_t n = std::size_t(bytes[i + 3] | bytes[i + 4] << 8);
    REQUIRE(i + 5 + n <= bytes.size());
    datagrams.push_back({frame, source, {bytes.begin() + std::ptrdiff_t(i + 5), bytes.begin() + std::ptrdiff_t(i + 5 + n)}});
    i += 5 + n;
  }
  REQUIRE(datagrams.size() > 90);
  auto wire = std::make_shared<Wire>();
  ConnectionOptions co;
  co.signing_key = key_from_passphrase(pass);
  co.signing_link_id = 7;
  co.clock_origin_s = monotonic_s();
  auto conn = std::make_shared<Connection>(std::make_unique<DatagramLink>(wire), co);
  std::vector<AttitudeSample> att;
  conn->on_attitude([&](const AttitudeSample& s) { att.push_back(s); });
  SinkOptions so;
  so.profile = Profile::ardupilot;
  auto sink = mavlink_sink(conn, so);
  std::size_t next = 0;
  for (int k = 0; k < 90; ++k) {
    for (; next < datagrams.size() && datagrams[next].frame == k; ++next)
      wire->in.emplace_back(datagrams[next].source, datagrams[next].bytes);
    conn->poll();
    EgoMotionEstimate e;
    e.dt_s = 1.0 / 30;
    e.t_s = conn->now_s() + 0.5 * e.dt_s;  // the interval's middle: now, just after the ATTITUDE arrived
    e.valid = true;
    e.quality = 200;
    e.height_m = 1.0;
    e.velocity_mps = Eigen::Vector2d(0.5, -0.2);
    e.vz_mps = 0.05;
    sink->write(e);
  }
  std::ofstream(dir + "/egoflow.mav", std::ios::binary)
      .write(reinterpret_cast<const char*>(wire->out.data()), std::streamsize(wire->out.size()));
  const LinkHealth h = conn->health();
  INFO(describe(h, conn->now_s()));
  std::ifstream ex(dir + "/expected.txt");
  std::map<std::string, std::size_t> want;
  for (std::string name; ex >> name;) ex >> want[name];
  REQUIRE(want.size() == 7);
  CHECK(h.before_heartbeat == want["before_heartbeat"]);
  CHECK(h.unsigned_packets == want["unsigned"]);
  CHECK(h.bad_signatures == want["bad_signature"]);
  CHECK(h.replayed == want["replayed"]);
  CHECK(h.too_far_ahead == want["too_far_ahead"]);
  CHECK(h.impostor_heartbeats == want["impostor"]);
  CHECK(h.other_address == want["other_address"]);
  CHECK(h.autopilot_sysid == 1);
  CHECK(att.size() == 89);  // the genuine ATTITUDEs, one a frame from frame 1
  for (const AttitudeSample& a : att) CHECK(std::abs(a.pitch_rad) == Approx(0.02).margin(1e-6));
}
